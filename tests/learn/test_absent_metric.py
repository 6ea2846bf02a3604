"""A labels file without M_p (a campaign with a session lacking its battery table) through every
consumer of the train stage: the patch dataset, cross-validation, scoring, probes, Table I, the
metrics document and the figures hold M_z and M_ω only, and the paper's M_p is kept but marked."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

from learn.test_crossval import CPU, config, make_campaign
from uavterrain.learn import crossval, probe, scoring
from uavterrain.learn.dataset import DataError, LabelScaler, label_metrics
from uavterrain.report import figures, metrics, paper, tables

matplotlib.use("Agg")
TWO = ("m_z", "m_omega")


def without_m_p(data: crossval.CrossValData) -> crossval.CrossValData:
    return replace(data, labels=data.labels.drop(columns="m_p"))


@pytest.fixture(scope="module")
def campaign() -> crossval.CrossValData:
    return without_m_p(make_campaign())


@pytest.fixture(scope="module")
def result(campaign: crossval.CrossValData) -> crossval.CrossValResult:
    # both splits, terrain rows in the random one: every table below has rows to lay out
    return crossval.run_crossval(campaign, config(), CPU, progress=False)


def test_the_metric_list_comes_from_the_labels(campaign) -> None:
    assert campaign.metrics == TWO == label_metrics(campaign.labels)
    assert config().networks_metrics(campaign.metrics) == [TWO]
    assert config(networks="per_metric").networks_metrics(campaign.metrics) == [("m_z",),
                                                                                ("m_omega",)]
    ids = campaign.labels["poi_id"].tolist()
    scaler = LabelScaler.fit(campaign.labels, ids)
    assert scaler.metrics == TWO
    # the scaler's range is the labels' own, recomputed independently
    assert scaler.high[1] == pytest.approx(campaign.labels["m_omega"].max())
    with pytest.raises(DataError, match="and at least one"):
        label_metrics(campaign.labels[["poi_id"]])


def test_read_crossval_data_takes_a_labels_file_without_m_p(tmp_path: Path) -> None:
    from learn.test_crossval_tables import data_dir

    root = data_dir(tmp_path / "data", {"patch": {"size_m": 1.5}})
    labels = pd.read_parquet(root / "labels.parquet").drop(columns="m_p")
    labels.to_parquet(root / "labels.parquet", index=False)
    assert crossval.read_crossval_data(root).metrics == TWO
    labels[["poi_id"]].to_parquet(root / "labels.parquet", index=False)
    with pytest.raises(crossval.CrossValError, match="labels.parquet"):
        crossval.read_crossval_data(root)


def test_predictions_and_scores_hold_the_two_metrics(result, campaign) -> None:
    predictions = result.predictions
    assert set(predictions["metric"]) == set(TWO)
    whole = predictions[(predictions["experiment"] == "whole")
                        & (predictions["split"] == "random")]
    # each prediction's label is the POI's own, min-max normalised within the fold's training
    # POIs; its order relative to the raw labels survives normalisation
    for metric in TWO:
        cell = whole[(whole["metric"] == metric) & (whole["view"] == "uav")]
        raw = campaign.labels.set_index("poi_id").loc[cell["poi_id"], metric].to_numpy()
        for _, fold in cell.assign(raw=raw).groupby("fold"):
            assert np.corrcoef(fold["label"], fold["raw"])[0, 1] == pytest.approx(1.0)
    summary = scoring.summarise_folds(scoring.score_folds(predictions))
    assert set(summary["metric"]) == set(TWO)
    blocks = scoring.spatial_blocks(campaign.pois, 2.5)
    intervals, skill = scoring.bootstrap_whole_row(predictions, blocks, ("random", "spatial"),
                                                   200, np.random.default_rng(0))
    assert intervals["metric"].tolist() == ["m_z", "m_omega"] * 2
    assert set(skill["metric"]) == set(TWO) and len(skill) == 2 * 2 * 2
    rows = scoring.bootstrap_terrain_rows(predictions, blocks, ("random",), 200,
                                          np.random.default_rng(1))
    assert set(rows["metric"]) == set(TWO) and len(rows) == 2 * 2  # two terrains


def table1_of(result: crossval.CrossValResult) -> pd.DataFrame:
    return tables.table1_cells(scoring.summarise_folds(scoring.score_folds(result.predictions)))


def test_table1_has_no_m_p_columns(result, tmp_path: Path) -> None:
    cells = table1_of(result)
    caption = tables.table1_caption(config(), 16, int(cells["pois"].max()), "fp32",
                                    metrics=TWO)
    assert "M_p not reproduced: no battery" in caption
    assert "one network with the two metrics as outputs" in caption
    tables.write_table1(cells, caption, tmp_path)
    md = (tmp_path / "table1.md").read_text(encoding="utf-8")
    header = md.splitlines()[0].strip("| ").split(" | ")
    assert header == ["terrain", "M_z UGV", "M_z UAV", "M_z const.", "M_ω UGV", "M_ω UAV",
                      "M_ω const."]
    body = [line for line in md.splitlines()[2:] if line.startswith("|")]
    assert body and all(line.count(" | ") == len(header) - 1 for line in body)
    tex = (tmp_path / "table1.tex").read_text(encoding="utf-8")
    head = tex.split(r"\midrule")[0]
    assert r"\begin{tabular}{@{}lcccccc@{}}" in head and head.count("multicolumn") == 2
    assert "$M_z$" in head and "M_p" not in head and "Power" not in tex
    csv = pd.read_csv(tmp_path / "table1.csv")
    assert set(csv["metric"]) == set(TWO)
    # the same cells with M_p present get its three columns back
    full = tables.format_markdown(tables.table1_cells(
        TestPaper.summary_with_m_p()), "c").splitlines()[0]
    assert "M_p UGV" in full


def test_metrics_document_and_figures_have_no_m_p(result, campaign, tmp_path: Path) -> None:
    predictions = result.predictions
    summary = scoring.summarise_folds(scoring.score_folds(predictions))
    blocks = scoring.spatial_blocks(campaign.pois, 2.5)
    splits = ("random", "spatial")
    intervals, skill = scoring.bootstrap_whole_row(predictions, blocks, splits, 200,
                                                   np.random.default_rng(0))
    rows = scoring.bootstrap_terrain_rows(predictions, blocks, splits, 200,
                                          np.random.default_rng(1))
    cv = config()
    pois = crossval.paired_pois(campaign, cv.ugv_max_distance_m)
    labels_by_poi = campaign.labels.set_index("poi_id")[list(campaign.metrics)]
    stats = probe.poi_statistics(campaign.index, campaign.arrays, cv.ugv_max_distance_m)
    draws = crossval.spatial_fold_draws(pois, cv, 2, campaign.patch_size_m)
    over_draws = probe.probe_fold_draws_by_view(stats, pois, labels_by_poi, draws)
    assert set(over_draws["metric"]) == set(TWO)
    draw_summary = probe.summarise_fold_draws(over_draws, by=("input", "metric", "view"))
    recognition = over_draws.dropna(subset=["accuracy"]).groupby("view")["accuracy"].agg(
        ["median", "min", "max"])
    block = metrics.fold_draw_metrics(
        len(draws), probe.share_all_below(over_draws), recognition, draw_summary,
        probe.share_beating(over_draws, probe.STATISTICS_AND_TERRAIN, "terrain (true)"))
    document = metrics.training_metrics(
        summary, scoring.view_improvement(summary), intervals, skill,
        scoring.whole_row_decomposition(predictions), block, {"precision": "fp32"}, rows)
    path = metrics.write_metrics(document, tmp_path / "cv" / "metrics.json")
    text = path.read_text(encoding="utf-8")
    assert "m_p" not in text
    # and the metrics that are there are all there: two metrics, both views, every split
    back = json.loads(text)
    assert set(back["rmse"]["random"]["whole"]["uav"]) == set(TWO)
    assert set(back["bootstrap"]) == {f"{s}/{m}" for s in splits for m in TWO}
    assert set(back["error_decomposition"]) == {f"{s}/{v}/{m}" for s in splits
                                                for v in ("ugv", "uav") for m in TWO}
    network = summary[(summary["experiment"] == "whole") & (summary["split"] == "spatial")]
    fig = figures.plot_fold_draws(over_draws, network)
    assert [ax.get_title() for ax in fig.axes] == ["$M_z$", "$M_\\omega$"]


class TestPaper:
    """The published M_p stays; it is marked where ours has none."""

    @staticmethod
    def summary_with_m_p() -> pd.DataFrame:
        published = paper.table1()
        return published.assign(split="random", rmse_mean=published["rmse"], rmse_std=np.nan,
                                constant_mean=0.2, folds=5, n=100)

    def test_published_m_p_is_kept_and_marked(self) -> None:
        marked = paper.mark_not_reproduced(paper.table1(), TWO)
        assert len(marked) == 36  # all of Table I, M_p included
        m_p = marked[marked["metric"] == "m_p"]
        assert len(m_p) == 12 and set(m_p["note"]) == {"not reproduced: no battery"}
        assert m_p["rmse"].max() == pytest.approx(0.1285)
        assert set(marked.loc[marked["metric"] != "m_p", "note"]) == {""}
        assert set(paper.mark_not_reproduced(paper.table1(), paper.table1()["metric"])["note"]) \
            == {""}

    def test_mean_improvement_on_the_metrics_ours_reproduces(self) -> None:
        published = paper.table1()
        whole = published[published["experiment"] == "whole"].pivot_table(
            index="metric", columns="view", values="rmse")
        by_hand = ((whole["ugv"] - whole["uav"]) / whole["ugv"]).loc[list(TWO)].mean()
        assert paper.mean_improvement(published, ("whole",), metrics=TWO) \
            == pytest.approx(by_hand)
        assert paper.mean_improvement(published, ("whole",)) == pytest.approx(0.2137, abs=1e-4)
