"""uavterrain: reproducible companion to *UAV-Assisted Self-Supervised Terrain Awareness for
Off-Road Navigation* (Fortin et al., 2024).

The package holds the tested core that the pipeline's notebooks call. ``uavterrain.sim`` is the
recording device that stands in for the real field campaign; the other modules only ever see what
it wrote to ``data/raw/``.
"""

__version__ = "0.1.0"
