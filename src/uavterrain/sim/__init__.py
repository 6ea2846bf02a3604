"""The simulated field campaign: a recording device that stands in for the real robot and drone.

It writes ``data/raw/`` exactly as a real campaign would (ROS 2 bags, drone video, calibration and
survey captures) and its ground truth to ``data/sim_truth/``. Pipeline stages 01-08 and 10 never
import this package; only tests, the ``simulate`` and ``sim_check`` stages, and the closed-loop part
of the campus demo do.
"""

__all__ = ["world", "render", "vehicle", "record"]

__all__ = ["world", "render", "vehicle", "record"]

__all__ = ["world", "render", "vehicle", "record"]

__all__ = ["world", "render", "vehicle", "record"]

__all__ = ["world", "render", "vehicle", "record"]

__all__ = ["world", "render", "vehicle", "record"]

__all__ = ["world", "render", "vehicle", "record"]
