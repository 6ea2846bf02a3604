"""The one error of ``uavterrain.ablation``."""

from __future__ import annotations


class AblationError(ValueError):
    """An ablation cannot run as configured: bad params, or a fold model or input missing."""
