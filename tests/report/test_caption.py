"""Table I's caption: what ran (splits, rows, folds, POIs, the resolved precision) and the
profiles it names for what did not."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import yaml

from uavterrain.report.tables import table1_caption

RANDOM_ELSEWHERE = "the spatial split only (the paper's random split runs in the paper and " \
                   "volume profiles)"
WHOLE_ONLY = "the spatial split on the Whole row only"


def config(**changes: Any) -> SimpleNamespace:
    """The attributes of a ``CrossValConfig`` the caption reads (params.yaml's defaults)."""
    values: dict[str, Any] = {
        "splits": ("spatial",), "spatial_rows": "all", "networks": "joint",
        "head_init": "mean", "subset_init": "recalibrate", "epochs": 2, "subset_epochs": 0,
        "lr": 1e-3, "terrain_lr": 1e-4, "batch_size": 32, "schedule": "onecycle",
        "ugv_max_distance_m": 5.0, "folds": 3, "precision": "auto"}
    values.update(changes)
    return SimpleNamespace(**values)


def test_spatial_only_names_where_the_random_split_runs() -> None:
    caption = table1_caption(config(splits=("spatial",), spatial_rows="all"), 64, 120, "fp32")
    assert RANDOM_ELSEWHERE in caption
    assert WHOLE_ONLY not in caption


def test_spatial_only_on_the_whole_row_says_both() -> None:
    """Only the spatial Whole row runs (``plan_experiments``): the caption should say so."""
    caption = table1_caption(config(splits=("spatial",), spatial_rows="whole"), 64, 120, "fp32")
    assert RANDOM_ELSEWHERE in caption
    assert WHOLE_ONLY in caption


def test_profiles_named_for_the_random_split_run_it(repo_root: Path) -> None:
    """The caption's claim about the profiles is true of their files."""
    caption = table1_caption(config(splits=("spatial",)), 64, 120, "fp32")
    named = re.search(r"random split runs in the (\w+) and (\w+) profiles", caption)
    assert named is not None
    for profile in named.groups():
        text = (repo_root / "profiles" / f"{profile}.yaml").read_text(encoding="utf-8")
        assert "random" in yaml.safe_load(text)["train"]["crossval"]["splits"]


def test_both_splits_with_spatial_whole_row_only() -> None:
    caption = table1_caption(config(splits=("random", "spatial"), spatial_rows="whole"),
                             64, 120, "fp32")
    assert WHOLE_ONLY in caption
    assert "spatial split only" not in caption


@pytest.mark.parametrize("splits", [("random", "spatial"), ("random",)])
def test_all_rows_in_every_split_mode_say_nothing_of_splits(splits: tuple[str, ...]) -> None:
    caption = table1_caption(config(splits=splits, spatial_rows="all"), 64, 120, "fp32")
    assert WHOLE_ONLY not in caption and "spatial split only" not in caption


def test_random_only_with_spatial_whole_row_claims_no_spatial_run() -> None:
    caption = table1_caption(config(splits=("random",), spatial_rows="whole"), 64, 120, "fp32")
    assert "spatial split" not in caption


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_states_the_resolved_precision_never_auto(precision: str) -> None:
    caption = table1_caption(config(precision="auto"), 64, 120, precision)
    assert f"(onecycle), {precision}" in caption
    assert "auto" not in caption


def test_fold_and_poi_counts_and_settings() -> None:
    caption = table1_caption(config(folds=5, batch_size=256, epochs=40), 256, 1234, "bf16")
    assert "5-fold cross-validation on 1234 paired POIs" in caption
    assert "256 px patches" in caption and "40 epochs (Whole)" in caption
    assert "batch 256" in caption and "within 5 m" in caption
    assert caption.endswith(".")
    other = table1_caption(config(folds=3), 64, 99, "fp32")
    assert "3-fold cross-validation on 99 paired POIs" in other
