# One stage per notebook; every stage runs `python -m uavterrain.notebooks <stage>` (see
# src/uavterrain/notebooks.py), which executes notebooks/<NN_name>.py with papermill into
# reports/, injecting exactly the params sections listed under `params:`.
stages:
  simulate:
    cmd: python -m uavterrain.notebooks simulate
    deps:
      - notebooks/00_simulate.py
      - src/uavterrain/sim
      - src/uavterrain/geodesy.py
    params:
      - sim
    outs:
      - data/raw
      - data/sim_truth
      - reports/00_simulate.ipynb
      - figures/sim_sites.png
      - figures/sim_sites.pdf
      - figures/sim_signals.png
      - figures/sim_signals.pdf
