"""Names that cross stage boundaries (the data contracts of ``docs/design.md``), in one place.

A stage that writes a column and the stages that read it import the name from here, so renaming
a metric or adding a view cannot leave one of them behind.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

#: the terrain metrics of the paper (Sec. III-C): vibration, angular velocity, power; the label
#: columns of ``data/labels.parquet`` and the outputs of every predictor
METRICS = ("m_z", "m_omega", "m_p")
#: the two views of a POI: the ground robot's camera and the drone's
VIEWS = ("ugv", "uav")


def require_columns(table: Any, columns: Iterable[str], what: str,
                    error: type[Exception]) -> None:
    """Raise ``error`` naming the ``columns`` a table (a DataFrame) lacks; ``what`` names it.

    >>> import pandas as pd
    >>> require_columns(pd.DataFrame({"x": [1]}), ["x", "y"], "pois", KeyError)
    Traceback (most recent call last):
    KeyError: "pois lacks columns ['y'] (has ['x'])"
    """
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise error(f"{what} lacks columns {missing} (has {list(table.columns)})")


def present_metrics(columns: Iterable[str], what: str, error: type[Exception]
                    ) -> tuple[str, ...]:
    """The :data:`METRICS` a labels table's ``columns`` hold, in that order.

    The labels stage leaves out a metric whose input some session lacks (M_p without a battery
    table), so every consumer takes its list from here, never from :data:`METRICS`. A metric
    must come with its ``*_raw`` column where the table has raw columns at all; none is an
    ``error``.

    >>> present_metrics(["poi_id", "m_z", "m_omega", "m_z_raw", "m_omega_raw"], "labels", KeyError)
    ('m_z', 'm_omega')
    """
    columns = set(columns)
    metrics = tuple(m for m in METRICS if m in columns)
    has_raw = any(f"{m}_raw" in columns for m in METRICS)
    half = [m for m in METRICS if has_raw and ((m in columns) != (f"{m}_raw" in columns))]
    if half or not metrics:
        raise error(f"{what}: expected each of {list(METRICS)} with its *_raw column or neither, "
                    f"and at least one, got {sorted(columns)}")
    return metrics
