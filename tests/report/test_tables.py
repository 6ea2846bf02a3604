"""Table I rendering, checked on the paper's own numbers: laid out by this code they must show the
paper's markup (every UAV cell underlined, bold on the Whole row), and the abstract's percentages
must come out of the paper's table with the arithmetic docs/protocol.md describes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavterrain.report.paper import mean_improvement, table1
from uavterrain.report.tables import (
    TableError,
    format_latex,
    format_markdown,
    table1_cells,
    write_table1,
)


def paper_summary() -> pd.DataFrame:
    """The paper's Table I as a fold summary (no spread given; a fake constant predictor)."""
    paper = table1()
    return paper.assign(split="random", rmse_mean=paper["rmse"], rmse_std=np.nan,
                        constant_mean=0.2, folds=5, n=100)


def test_paper_numbers_give_the_abstracts_percentages() -> None:
    paper = table1()
    assert round(100 * mean_improvement(paper, ("whole",)), 2) == 21.37
    assert round(100 * mean_improvement(paper, ("vegetation",)), 2) == 37.35
    terrains = ("quarry", "trails", "mossy", "gravel", "vegetation")
    # docs/protocol.md: 24.12 % over the 15 terrain cells, 23.67 % over all 18
    assert round(100 * mean_improvement(paper, terrains), 2) == 24.12
    assert round(100 * mean_improvement(paper, terrains + ("whole",)), 2) == 23.67


def test_paper_table_laid_out_with_the_papers_markup() -> None:
    cells = table1_cells(paper_summary())
    assert (cells["better"] == "uav").all()
    tex = format_latex(cells, "Caption with 5% and a_b.")
    body = [line for line in tex.splitlines() if line.endswith(r"\\") and "$0." in line]
    assert [line.split(" & ")[0] for line in body] == [
        "Quarry", "Trails", "Mossy", "Gravel", "Vegetation", r"\textbf{Whole}"]
    for line in body[:-1]:
        assert len(re.findall(r"\\underline\{", line)) == 3 and r"\mathbf" not in line
    assert len(re.findall(r"\\mathbf\{", body[-1])) == 3
    assert r"\underline{0.0671}" in body[0] and r"\mathbf{0.0539}" in body[-1]
    for rule in (r"\toprule", r"\midrule", r"\bottomrule"):
        assert rule in tex
    assert r"5\% and a\_b." in tex
    md = format_markdown(cells, "caption")
    whole = next(line for line in md.splitlines() if line.startswith("| **Whole**"))
    assert whole.count("**") == 2 + 2 * 3 and "<u>" not in whole


def test_ugv_better_cell_and_spatial_rows() -> None:
    summary = paper_summary()
    swap = (summary["experiment"] == "mossy") & (summary["metric"] == "m_p") \
        & (summary["view"] == "ugv")
    summary.loc[swap, "rmse_mean"] = 0.0100  # now UGV is better in this one cell
    spatial = summary[summary["experiment"] == "whole"].assign(split="spatial")
    cells = table1_cells(pd.concat([summary, spatial]))
    mossy = cells[(cells["experiment"] == "mossy") & (cells["metric"] == "m_p")].iloc[0]
    assert mossy["better"] == "ugv" and mossy["improvement"] < 0
    tex = format_latex(cells, "c")
    assert r"\underline{0.0100}" in tex
    assert r"\textbf{Whole (spatial)}" in tex


def test_write_table1_files(tmp_path: Path) -> None:
    written = write_table1(table1_cells(paper_summary()), "c", tmp_path)
    assert sorted(p.name for p in written) == ["table1.csv", "table1.md", "table1.tex"]
    back = pd.read_csv(tmp_path / "table1.csv")
    assert len(back) == 18 and back["uav_rmse"].max() == pytest.approx(0.0831)


def test_one_view_only_is_refused() -> None:
    summary = paper_summary()
    with pytest.raises(TableError, match="both views"):
        table1_cells(summary[summary["view"] == "uav"])


def test_papers_whole_row_below_every_terrain_row_only_for_ugv_m_z() -> None:
    """The arithmetic that makes each row its own experiment: a pooled RMSE cannot fall below
    all its subsets', yet the paper's Whole does for UGV M_z (not for UGV M_ω: Mossy is lower)."""
    wide = table1().pivot_table(index=["metric", "view"], columns="experiment", values="rmse")
    terrains = [c for c in wide.columns if c != "whole"]
    below = wide["whole"] < wide[terrains].min(axis=1)
    assert below[below].index.tolist() == [("m_z", "ugv")]
    assert wide.loc[("m_omega", "ugv"), "mossy"] == 0.0490 < wide.loc[("m_omega", "ugv"), "whole"]
