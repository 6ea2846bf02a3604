"""The honesty control: its comparison on constructed data whose answer is known, and the control
run's machinery end to end at smoke scale (scripts/honesty_control.py)."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavterrain.sim.record.truth import read_world
from uavterrain.sim.world.materials import MATERIAL_INDEX
from uavterrain.simcheck.control import ControlError, control_comparison, control_verdict

REPO = Path(__file__).resolve().parents[2]


def _constructed(n: int = 900, seed: int = 0):
    """Two terrains; labels = materials' effect + a hidden ruggedness + noise."""
    rng = np.random.default_rng(seed)
    ids = np.array([f"p{i}" for i in range(n)])
    terrain = np.where(np.arange(n) < n // 2, "gravel", "trails")
    fractions = rng.dirichlet([2.0, 2.0, 2.0], n)
    materials = pd.DataFrame(fractions, index=ids, columns=["frac_a", "frac_b", "frac_c"])
    hidden = rng.standard_normal(n)
    y = fractions @ np.array([1.0, 0.0, -1.0]) + 0.5 * hidden + 0.2 * rng.standard_normal(n)
    labels = pd.DataFrame({"m_z": y, "m_omega": y + 0.1 * rng.standard_normal(n)}, index=ids)
    pois = pd.DataFrame({"poi_id": ids, "terrain": terrain})
    folds = [list(ids[k::3]) for k in range(3)]
    return rng, ids, materials, hidden, labels, pois, folds


def test_paint_that_only_knows_the_materials_gains_nothing_over_them():
    """Statistics = a linear mix of the fractions + 9 features of noise: the ridge can do no
    better than on the fractions themselves (ratio ≥ 0.98 in every cell)."""
    rng, ids, materials, _, labels, pois, folds = _constructed()
    mix = materials.to_numpy() @ rng.standard_normal((3, 3))
    stats = {"uav": pd.DataFrame(np.column_stack([mix, rng.standard_normal((len(ids), 9))]),
                                 index=ids)}
    table = control_comparison(stats, materials, labels, pois, folds)
    assert len(table) == 2 * 2  # terrains × metrics, one view
    assert control_verdict(table)["passed"], table


def test_paint_that_leaks_the_ruggedness_is_caught():
    """One statistic carries the hidden ruggedness (as painted texture following w would): the
    ratio falls well below 0.98 and the verdict names the cells."""
    rng, ids, materials, hidden, labels, pois, folds = _constructed()
    stats = {"ugv": pd.DataFrame(np.column_stack([hidden, rng.standard_normal((len(ids), 11))]),
                                 index=ids)}
    table = control_comparison(stats, materials, labels, pois, folds)
    verdict = control_verdict(table)
    assert not verdict["passed"]
    assert len(verdict["failing"]) == 4 and verdict["lowest_ratio"] < 0.9


def test_a_terrain_in_one_fold_only_is_refused():
    _, ids, materials, _, labels, pois, _ = _constructed()
    folds = [list(ids[: len(ids) // 2]), list(ids[len(ids) // 2:])]  # a fold per terrain
    with pytest.raises(ControlError, match="fewer than two folds"):
        control_comparison({"uav": materials}, materials, labels, pois, folds)


def _script():
    spec = importlib.util.spec_from_file_location("honesty_control",
                                                  REPO / "scripts" / "honesty_control.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_the_control_run_films_worlds_without_relief_at_smoke_scale(tmp_path, monkeypatch):
    """The script's copy of the project, smoke profile on one site, data stages run by DVC: its
    sim truth is the control world and every (view, metric) cell gets a ratio."""
    monkeypatch.delenv("UAVTERRAIN_ROOT", raising=False)
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    monkeypatch.syspath_prepend(str(REPO / "scripts"))   # as when run: its folder is on the path
    script = _script()
    workdir = tmp_path / "control"
    script.prepare(REPO, workdir, ["sim.sites=[trails]"], profile="smoke")
    for session in ("trails",):
        world = read_world(workdir / "data" / "sim_truth", session)
        assert not np.isin(world.material, [MATERIAL_INDEX["rock"], MATERIAL_INDEX["wood"]]).any()
        assert not world.hidden_relief_m.any()
        assert set(world.objects["kind"]) <= {"trail"}
    table, verdict = script.compare(workdir, split="random")
    assert set(table["view"]) == {"uav", "ugv"} and set(table["terrain"]) == {"trails"}
    assert len(table) == 4 and np.isfinite(table["ratio"]).all() and (table["ratio"] > 0).all()
    assert verdict["cells"] == 4
