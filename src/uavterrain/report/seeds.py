"""Claims across draws of the simulated world: a verdict that another seed does not reach is
"not shown".

The simulated world is one draw of ``sim.seed``. ``scripts/seeds.py`` runs the pipeline on other
seeds and writes every run's raw verdicts, one row per seed and claim (:data:`SEED_COLUMNS`), to
``docs/seeds_claims.csv`` beside ``docs/seeds.md``. The paper check reads that file: a claim this
run says holds (or does not hold) keeps its verdict only when every other seed run with the same
parameters that could test it reached the same verdict. One that ends "not shown" or the other way
on some seed moves with the world's draw, which is noise as much as a bootstrap interval's width.
Seed runs made with other parameters are not consulted, and the page says so.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from uavterrain.report.claims import FAILS, HOLDS, NOT_SHOWN, NOT_TESTABLE, VERDICTS
from uavterrain.report.errors import ReportError

__all__ = ["SEED_COLUMNS", "apply_seed_agreement", "params_fingerprint", "read_seed_claims",
           "seed_claims_rows", "short_verdict"]

SEED_COLUMNS = ("seed", "params", "key", "verdict", "reproduced")
#: params that do not change what a run reproduces: the seed itself, and the check's own
#: presentation (which figures its page shows)
_FINGERPRINT_EXCLUDES = (("sim", "seed"), ("paper_check",))


def params_fingerprint(params: Mapping[str, Any]) -> str:
    """A short hash of a run's params without ``sim.seed`` and ``paper_check``: two runs with
    the same fingerprint differ only in the world's draw.

    >>> a = {"sim": {"seed": 1, "scale": 4}, "train": {"epochs": 8}, "paper_check": {"split": "x"}}
    >>> b = {"sim": {"seed": 2, "scale": 4}, "train": {"epochs": 8}}
    >>> params_fingerprint(a) == params_fingerprint(b)
    True
    >>> params_fingerprint(a) == params_fingerprint({**b, "train": {"epochs": 9}})
    False
    """
    kept = json.loads(json.dumps(dict(params), default=str))
    for path in _FINGERPRINT_EXCLUDES:
        node = kept
        for part in path[:-1]:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(path[-1], None)
    text = json.dumps(kept, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def seed_claims_rows(seed: int, params: Mapping[str, Any], claims: pd.DataFrame) -> pd.DataFrame:
    """One run's rows of ``docs/seeds_claims.csv``: its claims' raw verdicts (before this
    module's rule) with the run's seed and :func:`params_fingerprint`. The paper's checks of
    itself do not depend on the world and are left out."""
    kept = claims[claims["kind"] != "consistency"]
    return pd.DataFrame({"seed": int(seed), "params": params_fingerprint(params),
                         "key": kept["key"].to_numpy(), "verdict": kept["verdict"].to_numpy(),
                         "reproduced": kept["reproduced"].astype(str).to_numpy()},
                        columns=list(SEED_COLUMNS))


def read_seed_claims(path: Path) -> pd.DataFrame:
    """``docs/seeds_claims.csv``; a missing file is an empty table (no seed run yet), a file
    without :data:`SEED_COLUMNS` or with an unknown verdict is an error naming it."""
    path = Path(path)
    if not path.is_file():
        return pd.DataFrame(columns=list(SEED_COLUMNS))
    try:
        table = pd.read_csv(path, dtype={"params": str, "key": str, "verdict": str,
                                         "reproduced": str}, keep_default_na=False)
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise ReportError(f"{path}: not a readable CSV: {err}") from err
    missing = [c for c in SEED_COLUMNS if c not in table.columns]
    if missing:
        raise ReportError(f"{path}: missing columns {missing} (expected {list(SEED_COLUMNS)})")
    unknown = sorted(set(table["verdict"]) - set(VERDICTS))
    if unknown:
        raise ReportError(f"{path}: unknown verdicts {unknown}")
    return table[list(SEED_COLUMNS)]


def short_verdict(verdict: str) -> str:
    """A verdict as a table cell names it: "not shown" for :data:`NOT_SHOWN`, "–" for
    :data:`NOT_TESTABLE`, the others as they are.

    >>> short_verdict("not shown (inside its noise)"), short_verdict("holds")
    ('not shown', 'holds')
    """
    return {NOT_SHOWN: "not shown", NOT_TESTABLE: "–"}.get(verdict, verdict)


def apply_seed_agreement(claims: pd.DataFrame, seed_claims: pd.DataFrame, seed: int,
                         params: Mapping[str, Any]) -> tuple[pd.DataFrame, dict[str, Any]]:
    """This run's claims with the seeds' rule applied, and what was consulted.

    Only rows of ``seed_claims`` with another seed and this run's :func:`params_fingerprint` are
    consulted. A "holds" or "does not hold" that some consulted seed does not reach (it says
    "not shown" or the opposite; "not testable here" is not counted) becomes "not shown", the
    seeds named in its reason; one that every consulted seed reaches says so. Returns the new
    table and ``{"seeds": [...], "other_params": [...], "flipped": [keys]}``.

    >>> claims = pd.DataFrame({"key": ["a", "b"], "kind": "direction",
    ...                        "verdict": ["holds", "holds"], "reason": ["x", "y"]})
    >>> seeds = pd.DataFrame({"seed": [1, 1], "params": params_fingerprint({}),
    ...                       "key": ["a", "b"], "verdict": ["holds", "does not hold"],
    ...                       "reproduced": ["0.1", "-0.2"]})
    >>> table, used = apply_seed_agreement(claims, seeds, seed=7, params={})
    >>> table["verdict"].tolist(), used["flipped"]
    (['holds', 'not shown (inside its noise)'], ['b'])
    """
    fingerprint = params_fingerprint(params)
    others = seed_claims[seed_claims["seed"].astype(int) != int(seed)]
    same = others[others["params"] == fingerprint]
    consulted = sorted({int(s) for s in same["seed"]})
    other_params = sorted({int(s) for s in others["seed"]} - set(consulted))
    table = claims.copy()
    flipped = []
    by_key = {key: group for key, group in same.groupby("key")}
    for index, row in table.iterrows():
        if row["verdict"] not in (HOLDS, FAILS) or row.get("kind") == "consistency":
            continue
        group = by_key.get(row["key"])
        if group is None:
            continue
        group = group[group["verdict"] != NOT_TESTABLE].sort_values("seed")
        if group.empty:
            continue
        seen = ", ".join(f"seed {int(s)}: {short_verdict(v)}" for s, v in zip(group["seed"],
                                                                        group["verdict"]))
        if (group["verdict"] == row["verdict"]).all():
            table.at[index, "reason"] = f"{row['reason']}; the same on {seen}"
        else:
            flipped.append(row["key"])
            table.at[index, "verdict"] = NOT_SHOWN
            table.at[index, "reason"] = (f"{short_verdict(row['verdict'])} on this seed but "
                                         f"{seen}: it moves with the world's draw; "
                                         f"{row['reason']}")
    return table, {"seeds": consulted, "other_params": other_params, "flipped": flipped}
