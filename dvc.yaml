# One stage per notebook; every stage runs `python -m uavterrain.core.runner <stage>` (see
# src/uavterrain/core/runner.py), which executes notebooks/<NN_name>.py with papermill into
# reports/, injecting exactly the params sections listed under `params:`.
stages:
  simulate:
    cmd: python -m uavterrain.core.runner simulate
    deps:
      - notebooks/00_simulate.py
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/sim
    params:
      - sim
    outs:
      - data/raw
      - data/sim_truth
      - reports/00_simulate.ipynb
      - reports/00_simulate.html
      - figures/sim_sites.png
      - figures/sim_sites.pdf
      - figures/sim_signals.png
      - figures/sim_signals.pdf
      - figures/fig1_views.png
      - figures/fig1_views.pdf
      - figures/sim_visibility.png
      - figures/sim_visibility.pdf

  ingest:
    cmd: python -m uavterrain.core.runner ingest
    deps:
      - notebooks/01_ingest.py
      - ${data.raw_dir}
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/ingest
    params:
      - ingest
    outs:
      - data/interim
      - reports/01_ingest.ipynb
      - reports/01_ingest.html
      - figures/ingest_topics.png
      - figures/ingest_topics.pdf
      - results/ingest_report.json:            # detail; the headline is results/paper_check.json
          cache: false

  calibration:
    cmd: python -m uavterrain.core.runner calibration
    deps:
      - notebooks/02_calibration.py
      - ${data.raw_dir}/calibration
      - src/uavterrain/__init__.py
      - src/uavterrain/calib
      - src/uavterrain/core
    params:
      - calibration
    outs:
      - data/calibration.yaml
      - reports/02_calibration.ipynb
      - reports/02_calibration.html
      - figures/calibration.png
      - figures/calibration.pdf

  sync:
    cmd: python -m uavterrain.core.runner sync
    deps:
      - notebooks/03_sync.py
      - data/interim
      - ${data.raw_dir}
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/ingest
      - src/uavterrain/sync
    params:
      - sync
      - robot
    outs:
      - data/attitude
      - data/sync.yaml
      - reports/03_sync.ipynb
      - reports/03_sync.html
      - figures/attitude.png
      - figures/attitude.pdf
      - figures/sync.png
      - figures/sync.pdf


  patches:
    cmd: python -m uavterrain.core.runner patches
    deps:
      - notebooks/04_patch_extraction.py
      - ${data.raw_dir}
      - data/interim
      - data/attitude
      - data/calibration.yaml
      - data/sync.yaml
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/dataset
      - src/uavterrain/ingest
      - src/uavterrain/sync
    params:
      - patches
      - sync.marker
      - robot
    outs:
      - data/pois.parquet
      - data/patches
      - reports/04_patch_extraction.ipynb
      - reports/04_patch_extraction.html
      - figures/patch_gallery.png
      - figures/patch_gallery.pdf

  labels:
    cmd: python -m uavterrain.core.runner labels
    deps:
      - notebooks/05_labels.py
      - data/interim
      - data/pois.parquet
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/dataset
      - src/uavterrain/ingest
      - src/uavterrain/sync
    params:
      - labels
      - robot
    outs:
      - data/labels.parquet
      - reports/05_labels.ipynb
      - reports/05_labels.html
      - figures/labels_signals.png
      - figures/labels_signals.pdf
      - figures/labels_distributions.png
      - figures/labels_distributions.pdf
      - results/labels_summary.json:            # detail; the headline is results/paper_check.json
          cache: false

  train:
    cmd: python -m uavterrain.core.runner train
    deps:
      - notebooks/06_training.py
      - data/pois.parquet
      - data/labels.parquet
      - data/patches
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/learn
      - src/uavterrain/report
    params:
      - train
    outs:
      - results/cv/predictions.parquet
      - results/cv/history.csv
      - results/cv/timings.csv
      - results/cv/fold_scores.csv
      - results/cv/models
      - tables/table1.csv
      - tables/table1.md
      - tables/table1.tex
      - reports/06_training.ipynb
      - reports/06_training.html
      - figures/train_curves.png
      - figures/train_curves.pdf
      - figures/train_fold_draws.png
      - figures/train_fold_draws.pdf
      - results/cv/metrics.json:            # detail; the headline is results/paper_check.json
          cache: false
    plots:
      - results/cv/plots:
          x: epoch
          cache: false

  ablation_distance:
    cmd: python -m uavterrain.core.runner ablation_distance
    deps:
      - notebooks/07_ablation_distance.py
      - data/patches
      - data/labels.parquet
      - data/pois.parquet
      - data/calibration.yaml
      - results/cv/models
      - src/uavterrain/__init__.py
      - src/uavterrain/ablation
      - src/uavterrain/core
      - src/uavterrain/learn
    params:
      - ablation
      - train.crossval
    outs:
      - results/ablation_distance.csv
      - reports/07_ablation_distance.ipynb
      - reports/07_ablation_distance.html
      - figures/fig3_distance.png
      - figures/fig3_distance.pdf
      - results/ablation_distance.json:            # detail; the headline is results/paper_check.json
          cache: false

  ablation_blur:
    cmd: python -m uavterrain.core.runner ablation_blur
    deps:
      - notebooks/08_ablation_blur.py
      - data/patches
      - data/labels.parquet
      - data/pois.parquet
      - data/calibration.yaml
      - results/cv/models
      - results/ablation_distance.csv
      - src/uavterrain/__init__.py
      - src/uavterrain/ablation
      - src/uavterrain/core
      - src/uavterrain/learn
    params:
      - ablation
      - train.crossval
    outs:
      - results/ablation_blur.csv
      - reports/08_ablation_blur.ipynb
      - reports/08_ablation_blur.html
      - figures/fig4_blur.png
      - figures/fig4_blur.pdf
      - results/ablation_blur.json:            # detail; the headline is results/paper_check.json
          cache: false

  campus_map:
    cmd: python -m uavterrain.core.runner campus_map
    deps:
      - notebooks/09_campus_map.py
      - ${data.raw_dir}/campus
      - data/sim_truth/campus
      - results/cv/models
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/dataset
      - src/uavterrain/ingest
      - src/uavterrain/learn
      - src/uavterrain/mapping
      - src/uavterrain/planning
      - src/uavterrain/sim
      - src/uavterrain/simcheck
      - src/uavterrain/sync
    params:
      - campus_map
      - patches
      - train.crossval
      - ingest
      - labels
      - robot
      - sim
    outs:
      - results/campus
      - reports/09_campus_map.ipynb
      - reports/09_campus_map.html
      - figures/fig5_campus_map.png:  # committed: the README's figure on a clean clone
          cache: false
      - figures/fig5_campus_map.pdf
      - figures/campus_driven.png
      - figures/campus_driven.pdf
      - results/campus_map.json:            # detail; the headline is results/paper_check.json
          cache: false

  paper_check:
    cmd: python -m uavterrain.core.runner paper_check
    deps:
      - notebooks/10_paper_check.py
      - results/cv/metrics.json
      - results/ablation_distance.csv
      - results/ablation_distance.json
      - results/ablation_blur.csv
      - results/ablation_blur.json
      - results/campus_map.json
      - results/ingest_report.json
      - data/pois.parquet
      - data/patches
      - ${paper_check.seed_claims}
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/learn
      - src/uavterrain/report
    params:
      - paper_check
      - patches
    outs:
      - results/claims.csv:           # committed with dvc.lock: a clean clone has the verdicts
          cache: false
      - reports/paper_check.md:       # committed: the reviewer's page on a clean clone
          cache: false
      - reports/readme_results.md
      - reports/results.md
      - reports/10_paper_check.ipynb
      - reports/10_paper_check.html
    metrics:                          # the one metric file: the headline numbers, committed
      - results/paper_check.json:
          cache: false

  sim_check:
    cmd: python -m uavterrain.core.runner sim_check
    deps:
      - notebooks/99_sim_check.py
      - ${data.raw_dir}
      - data/sim_truth
      - data/calibration.yaml
      - data/attitude
      - data/sync.yaml
      - data/pois.parquet
      - data/patches
      - data/labels.parquet
      - results/cv/metrics.json
      - src/uavterrain/__init__.py
      - src/uavterrain/core
      - src/uavterrain/dataset
      - src/uavterrain/ingest
      - src/uavterrain/learn
      - src/uavterrain/sim
      - src/uavterrain/simcheck
      - src/uavterrain/sync
    params:
      - sim_check
      - sim.drone.altitude_m
    outs:
      - reports/99_sim_check.ipynb
      - reports/99_sim_check.html
      - results/sim_check.json:            # detail; the headline is results/paper_check.json
          cache: false

# `dvc plots show`: the paper's figures as images, beside train's learning curves
plots:
  - figures/fig1_views.png
  - figures/labels_signals.png
  - figures/fig3_distance.png
  - figures/fig4_blur.png
  - figures/fig5_campus_map.png
  - figures/campus_driven.png
