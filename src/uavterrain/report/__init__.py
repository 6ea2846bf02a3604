"""The paper's published numbers, and the tables and metric files that set ours beside them.
"""

from uavterrain.report.paper import (
    TABLE1_ROWS,
    ABSTRACT_IMPROVEMENT,
    table1,
    improvement_per_cell,
    mean_improvement,
)
from uavterrain.report.tables import (
    METRIC_TEX,
    METRIC_MD,
    PAPER_ROW_ORDER,
    TableError,
    order_rows,
    table1_cells,
    format_markdown,
    format_latex,
    write_table1,
)

__all__ = [
    "ABSTRACT_IMPROVEMENT",
    "METRIC_MD",
    "METRIC_TEX",
    "PAPER_ROW_ORDER",
    "TABLE1_ROWS",
    "TableError",
    "format_latex",
    "format_markdown",
    "improvement_per_cell",
    "mean_improvement",
    "order_rows",
    "table1",
    "table1_cells",
    "write_table1",
]
