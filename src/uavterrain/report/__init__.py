"""The paper's published numbers, and the tables and metric files that set ours beside them.
"""

from uavterrain.report.errors import (
    ReportError,
)
from uavterrain.report.figures import (
    METRIC_LABELS,
    plot_fold_draws,
    plot_validation_curves,
)
from uavterrain.report.metrics import (
    TRAINING_METRICS_KEYS,
    fold_draw_metrics,
    rmse_cells,
    training_metrics,
    write_metrics,
)
from uavterrain.report.paper import (
    ABSTRACT_IMPROVEMENT,
    NOT_REPRODUCED,
    TABLE1_ROWS,
    improvement_per_cell,
    mark_not_reproduced,
    mean_improvement,
    table1,
)
from uavterrain.report.tables import (
    METRIC_MD,
    METRIC_TEX,
    PAPER_ROW_ORDER,
    TableError,
    format_latex,
    format_markdown,
    order_rows,
    table1_caption,
    table1_cells,
    write_table1,
)

__all__ = [
    "ABSTRACT_IMPROVEMENT",
    "METRIC_LABELS",
    "METRIC_MD",
    "METRIC_TEX",
    "NOT_REPRODUCED",
    "PAPER_ROW_ORDER",
    "ReportError",
    "TABLE1_ROWS",
    "TRAINING_METRICS_KEYS",
    "TableError",
    "fold_draw_metrics",
    "format_latex",
    "format_markdown",
    "improvement_per_cell",
    "mark_not_reproduced",
    "mean_improvement",
    "order_rows",
    "plot_fold_draws",
    "plot_validation_curves",
    "rmse_cells",
    "table1",
    "table1_caption",
    "table1_cells",
    "training_metrics",
    "write_metrics",
    "write_table1",
]
