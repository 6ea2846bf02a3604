"""The seeds' rule: a verdict another draw of the simulated world does not reach is "not shown"."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml

from uavterrain.report.claims import FAILS, HOLDS, NOT_SHOWN, NOT_TESTABLE
from uavterrain.report.errors import ReportError
from uavterrain.report.seeds import (
    SEED_COLUMNS,
    apply_seed_agreement,
    params_fingerprint,
    read_seed_claims,
    seed_claims_rows,
)

ROOT = Path(__file__).resolve().parents[2]
PARAMS = {"sim": {"seed": 20240927, "scale": 4}, "train": {"epochs": 8}}


def _claims(**verdicts: str) -> pd.DataFrame:
    return pd.DataFrame({"key": list(verdicts), "kind": "direction",
                         "verdict": list(verdicts.values()), "reason": "measured",
                         "reproduced": 0.1})


def _seeds(rows: list[tuple[int, str, str]], params: dict = PARAMS) -> pd.DataFrame:
    return pd.DataFrame([{"seed": s, "params": params_fingerprint(params), "key": k,
                          "verdict": v, "reproduced": "0"} for s, k, v in rows],
                        columns=list(SEED_COLUMNS))


def test_a_seed_with_the_opposite_or_no_verdict_makes_it_not_shown() -> None:
    claims = _claims(opposite=HOLDS, inside=FAILS, agree=HOLDS, untested=HOLDS)
    seeds = _seeds([(1, "opposite", FAILS), (2, "opposite", HOLDS),
                    (1, "inside", FAILS), (2, "inside", NOT_SHOWN),
                    (1, "agree", HOLDS), (2, "agree", HOLDS),
                    (1, "untested", NOT_TESTABLE)])
    table, used = apply_seed_agreement(claims, seeds, seed=20240927, params=PARAMS)
    verdicts = dict(zip(table["key"], table["verdict"]))
    assert verdicts == {"opposite": NOT_SHOWN, "inside": NOT_SHOWN, "agree": HOLDS,
                        "untested": HOLDS}
    assert sorted(used["flipped"]) == ["inside", "opposite"] and used["seeds"] == [1, 2]
    reasons = dict(zip(table["key"], table["reason"]))
    assert "seed 1: does not hold" in reasons["opposite"] and "measured" in reasons["opposite"]
    assert "seed 2: not shown" in reasons["inside"]
    assert reasons["agree"].endswith("the same on seed 1: holds, seed 2: holds")
    assert reasons["untested"] == "measured"


def test_only_other_seeds_with_the_same_params_are_consulted() -> None:
    claims = _claims(a=HOLDS)
    other_params = {**PARAMS, "train": {"epochs": 9}}
    seeds = pd.concat([_seeds([(20240927, "a", FAILS)]),            # this run's own seed
                       _seeds([(3, "a", FAILS)], params=other_params)])
    table, used = apply_seed_agreement(claims, seeds, seed=20240927, params=PARAMS)
    assert table["verdict"].tolist() == [HOLDS]
    assert used == {"seeds": [], "other_params": [3], "flipped": []}


def test_not_shown_and_the_papers_own_checks_are_left_alone() -> None:
    claims = pd.concat([_claims(noisy=NOT_SHOWN), _claims(paper_x=FAILS).assign(
        kind="consistency")])
    seeds = _seeds([(1, "noisy", HOLDS), (1, "paper_x", HOLDS)])
    table, _ = apply_seed_agreement(claims, seeds, seed=20240927, params=PARAMS)
    assert table["verdict"].tolist() == [NOT_SHOWN, FAILS]


def test_the_fingerprint_ignores_only_the_seed_and_the_checks_presentation() -> None:
    base = params_fingerprint(PARAMS)
    assert params_fingerprint({**PARAMS, "sim": {"seed": 1, "scale": 4}}) == base
    assert params_fingerprint({**PARAMS, "paper_check": {"figures": ["x.png"]}}) == base
    assert params_fingerprint({**PARAMS, "sim": {"seed": 20240927, "scale": 2}}) != base


def test_rows_survive_the_csv_and_bad_files_are_named(tmp_path: Path) -> None:
    claims = pd.concat([_claims(a=HOLDS, b=NOT_SHOWN),
                        _claims(paper_y=HOLDS).assign(kind="consistency")])
    rows = seed_claims_rows(1, {**PARAMS, "sim": {"seed": 1, "scale": 4}}, claims)
    assert rows["key"].tolist() == ["a", "b"]          # the paper's own checks left out
    path = tmp_path / "seeds_claims.csv"
    rows.to_csv(path, index=False)
    table, used = apply_seed_agreement(_claims(a=FAILS), read_seed_claims(path),
                                       seed=20240927, params=PARAMS)
    assert table["verdict"].tolist() == [NOT_SHOWN] and used["seeds"] == [1]
    assert read_seed_claims(tmp_path / "absent.csv").empty
    rows.drop(columns="params").to_csv(path, index=False)
    with pytest.raises(ReportError, match=r"seeds_claims\.csv.*params"):
        read_seed_claims(path)
    rows.assign(verdict="probably").to_csv(path, index=False)
    with pytest.raises(ReportError, match="probably"):
        read_seed_claims(path)


def test_the_committed_verdicts_obey_the_committed_seed_runs() -> None:
    """results/claims.csv as committed with dvc.lock: no decisive verdict that a seed run of
    docs/seeds_claims.csv with the committed params contradicts or leaves not shown."""
    params = yaml.safe_load((ROOT / "params.yaml").read_text(encoding="utf-8"))
    seeds = read_seed_claims(ROOT / params["paper_check"]["seed_claims"])
    claims = pd.read_csv(ROOT / "results" / "claims.csv", keep_default_na=False)
    consulted = seeds[(seeds["params"] == params_fingerprint(params))
                      & (seeds["seed"] != params["sim"]["seed"])
                      & (seeds["verdict"] != NOT_TESTABLE)]
    decisive = claims[claims["verdict"].isin([HOLDS, FAILS]) & (claims["kind"] != "consistency")]
    merged = decisive.merge(consulted, on="key", suffixes=("", "_seed"))
    assert (merged["verdict"] == merged["verdict_seed"]).all(), merged[
        ["key", "verdict", "seed", "verdict_seed"]]
