"""Table I as the paper prints it, from :func:`uavterrain.learn.scoring.summarise_folds`:
CSV (tidy, one row per cell), Markdown and LaTeX (booktabs).

Per metric three columns: UGV, UAV (mean ± std over folds) and the constant predictor's RMSE
(the same for both views: one set of held-out POIs, one training mean). The metrics are those the
summary holds: a campaign without battery tables has no M_p columns. The better view of each
cell is underlined on the terrain rows and bold on the Whole row, as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from uavterrain.core.contracts import METRICS
from uavterrain.learn.dataset import ordered_metrics
from uavterrain.report.errors import ReportError
from uavterrain.report.paper import NOT_REPRODUCED

METRIC_TEX = {"m_z": r"Vibration ($M_z$)", "m_omega": r"Angular vel.\ ($M_\omega$)",
              "m_p": r"Power ($M_p$)"}
METRIC_MD = {"m_z": "M_z", "m_omega": "M_ω", "m_p": "M_p"}
#: the paper's row order; terrains it does not name follow alphabetically
PAPER_ROW_ORDER = ("quarry", "trails", "mossy", "gravel", "vegetation")


class TableError(ReportError, ValueError):
    """The summary cannot be laid out as Table I."""


def order_rows(experiments: list[str]) -> list[str]:
    terrains = [e for e in experiments if e != "whole"]
    ordered = [t for t in PAPER_ROW_ORDER if t in terrains]
    ordered += sorted(set(terrains) - set(ordered))
    return ordered + (["whole"] if "whole" in experiments else [])


def table1_cells(summary: pd.DataFrame) -> pd.DataFrame:
    """Tidy Table I: one row per (split, experiment, metric) with both views, the constant
    predictor and which view is better (``better``: ``uav``, ``ugv`` or ``tie``)."""
    needed = ["experiment", "split", "view", "metric", "rmse_mean", "rmse_std", "constant_mean",
              "folds", "n"]
    lacking = [c for c in needed if c not in summary.columns]
    if lacking:
        raise TableError(f"the summary lacks the columns {lacking}")
    wide = summary.pivot_table(index=["split", "experiment", "metric"], columns="view",
                               values=["rmse_mean", "rmse_std", "constant_mean", "n"], dropna=False)
    if not {"ugv", "uav"} <= set(wide.columns.get_level_values(1)):
        raise TableError("Table I needs both views")
    # dropna=False keeps all-NaN spreads, but also invents (split, row) pairs that were not run
    wide = wide[wide["rmse_mean"].notna().any(axis=1)]
    out = pd.DataFrame(index=wide.index)
    for view in ("ugv", "uav"):
        out[f"{view}_rmse"] = wide[("rmse_mean", view)]
        out[f"{view}_std"] = wide[("rmse_std", view)]
    # same held-out POIs and training mean for both views; the mean of the two is exact
    out["constant_rmse"] = (wide[("constant_mean", "ugv")] + wide[("constant_mean", "uav")]) / 2
    out["pois"] = wide[("n", "uav")].astype(int)
    out["better"] = "tie"
    out.loc[out["uav_rmse"] < out["ugv_rmse"], "better"] = "uav"
    out.loc[out["ugv_rmse"] < out["uav_rmse"], "better"] = "ugv"
    out["improvement"] = (out["ugv_rmse"] - out["uav_rmse"]) / out["ugv_rmse"]
    out = out.reset_index()
    rank = {e: i for i, e in enumerate(order_rows(out["experiment"].unique().tolist()))}
    out["_row"] = out["experiment"].map(rank)
    out["_metric"] = out["metric"].map(
        {m: i for i, m in enumerate(ordered_metrics(out["metric"]))})
    return out.sort_values(["split", "_row", "_metric"]).drop(columns=["_row", "_metric"]) \
        .reset_index(drop=True)


def _row_label(experiment: str, split: str, splits: list[str]) -> str:
    name = "Whole" if experiment == "whole" else experiment.capitalize()
    return name if len(splits) == 1 or split == "random" else f"{name} (spatial)"


def _value(mean: float, std: float) -> str:
    std_text = "n/a" if pd.isna(std) else f"{std:.4f}"
    return f"{mean:.4f} ± {std_text}"


def format_markdown(cells: pd.DataFrame, caption: str) -> str:
    """A Markdown grid: row, then UGV | UAV | const. per metric."""
    splits = sorted(cells["split"].unique(), key=lambda s: s != "random")
    metrics = ordered_metrics(cells["metric"])
    header = ["terrain"] + [f"{METRIC_MD.get(m, m)} {c}" for m in metrics
                            for c in ("UGV", "UAV", "const.")]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for (split, experiment), group in _rows(cells, splits):
        row = [_row_label(experiment, split, splits)]
        if experiment == "whole":
            row[0] = f"**{row[0]}**"
        for metric in metrics:
            cell = group[group["metric"] == metric].iloc[0]
            for view in ("ugv", "uav"):
                text = _value(cell[f"{view}_rmse"], cell[f"{view}_std"])
                if cell["better"] == view:
                    text = f"**{text}**" if experiment == "whole" else f"<u>{text}</u>"
                row.append(text)
            row.append(f"{cell['constant_rmse']:.4f}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + f"\n\n{caption}\n"


def _rows(cells: pd.DataFrame, splits: list[str]):
    order = order_rows(cells["experiment"].unique().tolist())
    for split in splits:
        for experiment in order:
            group = cells[(cells["split"] == split) & (cells["experiment"] == experiment)]
            if len(group):
                yield (split, experiment), group


def _tex_value(mean: float, std: float, style: str | None) -> str:
    number = f"{mean:.4f}"
    if style == "underline":
        number = rf"\underline{{{number}}}"
    elif style == "bold":
        number = rf"\mathbf{{{number}}}"
    std_text = "" if pd.isna(std) else rf"\,\pm\,{std:.4f}"
    return f"${number}{std_text}$"


def format_latex(cells: pd.DataFrame, caption: str, label: str = "tab:training_results") -> str:
    """A booktabs ``table`` environment (needs ``\\usepackage{booktabs}``)."""
    splits = sorted(cells["split"].unique(), key=lambda s: s != "random")
    metrics = ordered_metrics(cells["metric"])
    spec = "@{}l" + "ccc" * len(metrics) + "@{}"
    lines = [r"\begin{table*}[tbp]", r"\centering", r"\small", rf"\begin{{tabular}}{{{spec}}}",
             r"\toprule",
             " & " + " & ".join(rf"\multicolumn{{3}}{{c}}{{{METRIC_TEX.get(m, _tex_escape(m))}}}"
                                for m in metrics) + r" \\",
             " ".join(rf"\cmidrule(lr){{{2 + 3 * i}-{4 + 3 * i}}}" for i in range(len(metrics))),
             "Terrain & " + " & ".join(["UGV & UAV & const."] * len(metrics)) + r" \\",
             r"\midrule"]
    previous_whole = False
    for (split, experiment), group in _rows(cells, splits):
        is_whole = experiment == "whole"
        if is_whole and not previous_whole:
            lines.append(r"\midrule")
        name = _row_label(experiment, split, splits)
        row = [rf"\textbf{{{name}}}" if is_whole else name]
        for metric in metrics:
            cell = group[group["metric"] == metric].iloc[0]
            for view in ("ugv", "uav"):
                style = None
                if cell["better"] == view:
                    style = "bold" if is_whole else "underline"
                row.append(_tex_value(cell[f"{view}_rmse"], cell[f"{view}_std"], style))
            row.append(f"{cell['constant_rmse']:.4f}")
        lines.append(" & ".join(row) + r" \\")
        previous_whole = is_whole
    lines += [r"\bottomrule", r"\end{tabular}", rf"\caption{{{_tex_escape(caption)}}}",
              rf"\label{{{label}}}", r"\end{table*}"]
    return "\n".join(lines) + "\n"


def _tex_escape(text: str) -> str:
    for char, escaped in (("%", r"\%"), ("&", r"\&"), ("_", r"\_"), ("#", r"\#")):
        text = text.replace(char, escaped)
    return text


def write_table1(cells: pd.DataFrame, caption: str, out_dir: Path) -> list[Path]:
    """``table1.csv``, ``table1.md`` and ``table1.tex`` under ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in (("table1.md", format_markdown(cells, caption)),
                       ("table1.tex", format_latex(cells, caption))):
        path = out_dir / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    csv = out_dir / "table1.csv"
    cells.to_csv(csv, index=False, float_format="%.6f")
    return [csv, *written]


def _epochs(n: int) -> str:
    return f"{n} epoch{'s' * (n != 1)}"


def table1_caption(config: Any, size_px: int, pois: int, precision: str,
                   source: str = "the simulated campaign",
                   metrics: Sequence[str] = METRICS) -> str:
    """Table I's caption: what was run, and every way the profile departs from the paper's
    protocol (``config``: :class:`uavterrain.learn.crossval.CrossValConfig`; ``metrics``: those
    the labels hold, the paper's missing ones named as not reproduced)."""
    metrics = ordered_metrics(metrics)
    settings = [f"{METRIC_MD.get(m, m)} {NOT_REPRODUCED.get(m, 'not reproduced')}"
                for m in METRICS if m not in metrics]
    if "random" not in config.splits:
        settings.append("the spatial split only (the paper's random split runs in the paper and "
                        "volume profiles)")
    if config.spatial_rows == "whole" and "spatial" in config.splits:
        settings.append("the spatial split on the Whole row only")
    if config.networks == "joint":
        count = {1: "one", 2: "two", 3: "three"}.get(len(metrics), str(len(metrics)))
        settings.append(f"one network with the {count} metric{'s' * (len(metrics) != 1)} as "
                        "outputs per view")
    if config.head_init == "mean":
        settings.append("networks trained from scratch start as the constant predictor (output "
                        "layer: zero weights, bias at the training mean)")
    tuned = (f", then fine-tuned for {_epochs(config.subset_epochs)} at lr "
             f"{config.terrain_lr:g}" if config.subset_epochs else "")
    if config.subset_init == "recalibrate":
        settings.append("terrain rows: their fold's Whole network (never trained on their "
                        "held-out POIs) with each output recalibrated to the row's label units "
                        "(logit scale and shift, least squares on the row's training POIs)"
                        + tuned)
    elif config.subset_init == "whole":
        settings.append(f"terrain rows fine-tuned for {_epochs(config.subset_epochs)} at lr "
                        f"{config.terrain_lr:g} from their fold's Whole model (never trained on "
                        "their held-out POIs)")
    elif config.subset_epochs != config.epochs or config.terrain_lr != config.lr:
        settings.append(f"terrain rows trained for {_epochs(config.subset_epochs)} at lr "
                        f"{config.terrain_lr:g}")
    return (f"Prediction RMSE (normalised labels) from ground (UGV, within "
            f"{config.ugv_max_distance_m:g} m) and aerial (UAV) patches, {config.folds}-fold "
            f"cross-validation on {pois} paired POIs of {source}; mean ± std over folds; const.: "
            f"training-mean predictor. Settings: {size_px} px patches, "
            f"{_epochs(config.epochs)} (Whole), batch {config.batch_size}, lr {config.lr:g} "
            f"({config.schedule}), {precision}"
            + (f"; {'; '.join(settings)}" if settings else "") + ".")
