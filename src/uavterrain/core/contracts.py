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
