"""The main job end to end: `dvc repro` of the whole pipeline on the smoke profile.

The project's pipeline files are copied into a scratch DVC repository, the smoke profile is
applied the documented way, and DVC runs every stage; this checks dvc.yaml's dependencies and
outputs as much as the notebooks.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import yaml

from uavterrain.core.profiles import apply_profile

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_dvc_repro_runs_every_stage_on_the_smoke_profile(
        dvc_project: tuple[Path, list[str]]) -> None:
    root, dvc = dvc_project
    apply_profile("smoke", root)
    run = subprocess.run(dvc + ["repro"], cwd=root, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    stages = yaml.safe_load((root / "dvc.yaml").read_text())["stages"]
    lock = yaml.safe_load((root / "dvc.lock").read_text())["stages"]
    assert set(lock) == set(stages)
    for name, stage in stages.items():
        for out in stage.get("outs", []) + stage.get("metrics", []):
            path = next(iter(out)) if isinstance(out, dict) else out
            assert (root / path).exists(), f"{name}: {path} missing"
    check = json.loads((root / "results" / "sim_check.json").read_text())
    assert check["status"] == "passed", check.get("failed")
    # the train stage scored every paired POI from both views, under both splits
    import pandas as pd

    predictions = pd.read_parquet(root / "results" / "cv" / "predictions.parquet")
    assert list(predictions.columns)[:9] == ["experiment", "split", "fold", "view", "metric",
                                             "poi_id", "terrain", "label", "prediction"]
    whole = predictions[(predictions["experiment"] == "whole") & (predictions["split"] == "random")]
    per_cell = whole.groupby(["view", "metric"])["poi_id"].nunique()
    assert per_cell.nunique() == 1 and per_cell.iloc[0] > 50
    cv = json.loads((root / "results" / "cv" / "metrics.json").read_text())
    assert set(cv["rmse"]) == {"random", "spatial"}
    assert {"ugv", "uav"} <= set(cv["rmse"]["spatial"]["whole"])
    assert len(check["findings"]["learned_vs_oracle"]) == 6
    # every forest session measured its relief shading against its texture when it was simulated
    contrast = pd.DataFrame(check["findings"]["appearance_contrast"])
    sites = yaml.safe_load((root / "params.yaml").read_text())["sim"]["sites"]
    assert set(contrast["session"]) == set(sites)
    assert contrast["shading_share"].between(0.0, 1.0).all()
    assert (root / "tables" / "table1.tex").read_text().count(r"\bottomrule") == 1
    # the campus map: every pair planned on each metric's map and around the marked obstacles,
    # the baseline never through a mark, the paths driven on the simulated campus
    paths = pd.read_csv(root / "results" / "campus" / "paths.csv")
    assert set(paths["path"]) == {"baseline", "m_z", "m_omega", "m_p"}
    pairs = len(yaml.safe_load((root / "params.yaml").read_text())["campus_map"]["pairs"])
    assert paths["pair"].nunique() == pairs
    assert (paths.loc[paths["path"] == "baseline", "marked_cells_crossed"] == 0).all()
    assert paths["m_z_mean"].notna().any() and (paths["pois"].fillna(0) >= 0).all()
    campus = json.loads((root / "results" / "campus_map.json").read_text())
    assert {row["metric"] for row in campus["landmarks"]} == {"m_z", "m_omega", "m_p"}
    # the committed seed runs are of the default profile: the smoke run consults none of them
    headline = json.loads((root / "results" / "paper_check.json").read_text())
    assert headline["seeds_consulted"] == "none" and headline["verdicts_moved_by_seeds"] == 0
    claims = pd.read_csv(root / "results" / "claims.csv", keep_default_na=False)
    assert not claims["reason"].str.contains("seed ").any()
    # a second repro has nothing to do: every stage's inputs are what the lock recorded
    again = subprocess.run(dvc + ["status"], cwd=root, capture_output=True, text=True, check=True)
    assert "changed" not in again.stdout, again.stdout
