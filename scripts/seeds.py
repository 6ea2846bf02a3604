"""Full default runs on other seeds of the simulated world, and the table of docs/seeds.md.

    .venv/bin/python scripts/seeds.py run 1 2 [--workroot /tmp/uavterrain-seeds]
    .venv/bin/python scripts/seeds.py report . /tmp/uavterrain-seeds/seed-1 ... [--claims CSV]

``run`` copies the project once per seed to ``<workroot>/seed-<N>``, sets ``sim.seed`` there and
runs the whole pipeline (``dvc repro``: about 20 minutes each on the reference CPU). ``report``
reads each run's ``results/`` and prints, per seed, what the simulated world is judged by
(docs/simulator.md "Places, not luck"; issue criteria as written in the tables' headers): the
places measures of ``sim_check``, the spatial Whole row's skill over the constant and UAV over
UGV, the beyond-terrain probe, the Vegetation row's UAV against UGV, and what the geometry
predicts for rocks under the grass; then the paper's claims, each run's verdict as measured on it
alone. Those verdicts are written to ``docs/seeds_claims.csv`` (``--claims``), which the
``paper_check`` stage holds its own verdicts to. Every run given is reported; none is left out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import pandas as pd
import yaml
from project_copy import copy_project, run_dvc

from uavterrain.core.paths import find_root
from uavterrain.report.assemble import assemble_claims
from uavterrain.report.seeds import seed_claims_rows, short_verdict

SITES = ("gravel", "mossy", "quarry", "trails", "vegetation")


def _load(root: Path) -> dict[str, Any]:
    params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8"))
    check = json.loads((root / "results" / "sim_check.json").read_text(encoding="utf-8"))
    metrics = json.loads((root / "results" / "cv" / "metrics.json").read_text(encoding="utf-8"))
    labels = json.loads((root / "results" / "labels_summary.json").read_text(encoding="utf-8"))
    return {"seed": params["sim"]["seed"], "check": check, "metrics": metrics, "labels": labels}


def _percent(value: float) -> str:
    return f"{round(100 * value, 1) + 0.0:+.1f}"   # + 0.0: no "-0.0"


def _interval(cell: dict[str, float], key: str) -> str:
    return (f"{_percent(cell[key])} % [{_percent(cell['ci_low'])}, "
            f"{_percent(cell['ci_high'])}]")


def _places(run: dict[str, Any], metric: str, column: str) -> str:
    sites = run["check"]["findings"]["places"][metric]["sites"]
    return ", ".join(f"{sites[s][column]:.2f}" if sites.get(s, {}).get(column) is not None
                     else "–" for s in SITES)


def _beyond(run: dict[str, Any], view: str, metric: str) -> float:
    return run["metrics"]["fold_draws"]["share_beyond_terrain"][f"{view}/{metric}"]


def report(roots: list[Path]) -> str:
    runs = [_load(r) for r in roots]
    lines = ["| seed | " + " | ".join(str(r["seed"]) for r in runs) + " |",
             "|---|" + "---|" * len(runs)]

    def row(name: str, cells: list[str]) -> None:
        lines.append(f"| {name} | " + " | ".join(cells) + " |")

    for metric in ("m_z", "m_omega"):
        row(f"places: {metric} Spearman, pairs ≤ 1 m ({', '.join(SITES)}); ≥ 0.3 on 4 of 5",
            [_places(r, metric, "spearman") + " — " + (
                "pass" if r["check"]["findings"]["places"][metric]["places_agree"] else "fail")
             for r in runs])
        row(f"places: {metric} autocorrelation at 3 m; ≥ 0.15 on every site",
            [_places(r, metric, "pearson") + " — " + (
                "pass" if r["check"]["findings"]["places"][metric]["autocorrelated"] else "fail")
             for r in runs])
    row(f"M_z median per site ({', '.join(SITES)})",
        [", ".join(f"{r['labels']['medians'][s]['m_z']:.2f}" for s in SITES) for r in runs])
    for view in ("uav", "ugv"):
        for metric in ("m_z", "m_omega"):
            row(f"spatial Whole skill over the constant, {view} {metric} (95 % block bootstrap)",
                [_interval(r["metrics"]["skill_over_constant"][f"spatial/{view}/{metric}"],
                           "skill") for r in runs])
    for metric in ("m_z", "m_omega"):
        row(f"spatial Whole, UAV over UGV, {metric}",
            [_interval(r["metrics"]["bootstrap"][f"spatial/{metric}"], "improvement")
             for r in runs])
    for view in ("uav", "ugv"):
        row(f"fold draws: statistics + true terrain beat the true terrain, {view} M_z / M_ω "
            "(of the draws; ≥ 90 %)",
            [" / ".join(f"{100 * _beyond(r, view, m):.0f} %" for m in ("m_z", "m_omega"))
             for r in runs])
    for metric in ("m_z", "m_omega"):
        row(f"Vegetation row, spatial, UAV over UGV, {metric}",
            [_interval(r["metrics"]["bootstrap_rows"][f"spatial/vegetation/{metric}"],
                       "improvement") if f"spatial/vegetation/{metric}" in
             r["metrics"].get("bootstrap_rows", {}) else "–" for r in runs])

    def visibility(run: dict[str, Any]) -> str:
        rows = run["check"]["findings"].get("rocks_under_canopy", [])
        return "; ".join(
            f"{v['session']}: {v['rocks']} rocks, drone {v['drone']:.2f}, ground "
            + ", ".join(f"{float(d):g} m {p:.2f}" for d, p in v["ground"].items())
            for v in rows) or "–"

    row("rocks under canopy: Beer–Lambert gap probability to the top", [visibility(r)
                                                                        for r in runs])
    row("train stage (s)", [f"{r['metrics']['run']['seconds']:.0f}" for r in runs])
    return "\n".join(lines)


def run_claims(roots: list[Path]) -> pd.DataFrame:
    """Every run's raw verdicts, the rows of ``docs/seeds_claims.csv``."""
    rows = []
    for root in roots:
        params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8"))
        table = assemble_claims(root, params["paper_check"]["split"],
                                params["patches"]["pois"]["spacing_m"])
        rows.append(seed_claims_rows(params["sim"]["seed"], params, table))
    return pd.concat(rows, ignore_index=True)


def claims_report(seed_claims: pd.DataFrame) -> str:
    """The claims one seed at least could test, one column per seed (short verdicts)."""
    wide = seed_claims.assign(verdict=seed_claims["verdict"].map(short_verdict)).pivot(
        index="key", columns="seed", values="verdict")
    seeds = list(dict.fromkeys(seed_claims["seed"]))    # in the order the runs were given
    wide = wide[seeds][(wide[seeds] != "–").any(axis=1)]
    lines = ["| claim | " + " | ".join(map(str, seeds)) + " | agree |",
             "|---|" + "---|" * (len(seeds) + 1)]
    for key, verdicts in wide.iterrows():
        tested = {v for v in verdicts if v != "–"}
        lines.append(f"| `{key}` | " + " | ".join(verdicts) + " | "
                     + ("yes" if len(tested) == 1 else "no") + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="a full default run per seed, in scratch copies")
    run.add_argument("seeds", nargs="+", type=int)
    run.add_argument("--workroot", type=Path, default=Path("/tmp/uavterrain-seeds"))
    show = sub.add_parser("report", help="the markdown table of finished runs")
    show.add_argument("roots", nargs="+", type=Path)
    show.add_argument("--claims", type=Path, default=None,
                      help="where the runs' verdicts go (default: params paper_check.seed_claims)")
    args = parser.parse_args()
    if args.command == "run":
        root = find_root()
        workdirs = {seed: args.workroot / f"seed-{seed}" for seed in args.seeds}
        for seed, workdir in workdirs.items():   # every copy first: edits meanwhile stay out
            copy_project(root, workdir, [f"sim.seed={seed}"])
        for seed, workdir in workdirs.items():
            run_dvc(workdir)
            print(f"seed {seed}: {workdir}")
    else:
        print(report(args.roots))
        seed_claims = run_claims(args.roots)
        root = find_root()
        params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8"))
        target = args.claims or root / params["paper_check"]["seed_claims"]
        seed_claims.to_csv(target, index=False)
        print("\n" + claims_report(seed_claims))
        print(f"\n{len(seed_claims)} verdicts of {len(args.roots)} runs written to {target}")


if __name__ == "__main__":
    main()
