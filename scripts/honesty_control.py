"""The honesty control of the simulated world: does the paint alone predict what the wheels feel?

Copies the project (tracked and untracked, not ignored files) to ``--workdir``, sets
``sim.world.relief: false`` there and runs ``dvc repro patches labels``: the same campaign, whose
proprioception is the full worlds' (so its labels are the full run's) while its cameras film each
world without relief, from the robot driving that world along the same path. Then, per view,
terrain and metric, it compares a ridge on the 12 patch statistics with a ridge on the patch's
material fractions (sim truth), on the spatial folds of ``train.crossval`` (docs/simulator.md
"Honesty controls"). Passes when every ratio is ≥ 0.98.

    .venv/bin/python scripts/honesty_control.py [--workdir /tmp/uavterrain-control] [--reuse]
        [--profile smoke] [-S sim.seed=1 ...] [--split spatial] [--json out.json]

``-S key=value`` sets further params in the copy (e.g. another seed, or the smoke profile's keys).
Takes the time of the data stages of one ``dvc repro`` (about 10 minutes on the reference CPU).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd
import yaml
from project_copy import copy_project, run_dvc

from uavterrain.core.paths import find_root
from uavterrain.learn.crossval import (
    CrossValConfig,
    make_folds,
    paired_pois,
    read_crossval_data,
)
from uavterrain.learn.probe import poi_statistics
from uavterrain.simcheck.control import control_comparison, control_verdict
from uavterrain.simcheck.oracle import read_patch_features


def prepare(root: Path, workdir: Path, assignments: list[str], profile: str | None = None,
            ) -> None:
    """A copy of the project at ``workdir`` with the control's params, its data stages run."""
    copy_project(root, workdir, [*assignments, "sim.world.relief=false"], profile)
    run_dvc(workdir, "patches", "labels")


def compare(workdir: Path, split: str = "spatial") -> tuple[pd.DataFrame, dict]:
    """The control table of the run at ``workdir`` on ``split``'s folds, and its verdict."""
    params = yaml.safe_load((workdir / "params.yaml").read_text(encoding="utf-8"))
    if params["sim"]["world"].get("relief", True):
        raise SystemExit(f"{workdir}/params.yaml is not a control run (sim.world.relief is true)")
    config = CrossValConfig.from_params(params["train"]["crossval"])
    data = read_crossval_data(workdir / "data")
    pois = paired_pois(data, config.ugv_max_distance_m)
    folds = make_folds(pois, split, config, data.patch_size_m)
    stats = poi_statistics(data.index, data.arrays, config.ugv_max_distance_m)
    features = read_patch_features(workdir / "data" / "sim_truth", pois).set_index("poi_id")
    materials = features[[c for c in features.columns if c.startswith("frac_")]]
    labels = data.labels.set_index("poi_id")
    table = control_comparison(stats, materials, labels, pois[["poi_id", "terrain"]], folds)
    return table, control_verdict(table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/uavterrain-control"))
    parser.add_argument("--reuse", action="store_true",
                        help="compare the control run already at --workdir")
    parser.add_argument("-S", dest="assignments", action="append", default=[],
                        metavar="KEY=VALUE", help="a further params.yaml setting for the copy")
    parser.add_argument("--profile", help="apply this profile to the copy first (e.g. smoke)")
    parser.add_argument("--split", default="spatial", choices=("spatial", "random"))
    parser.add_argument("--json", type=Path, help="also write the table and verdict here")
    args = parser.parse_args()
    root = find_root()
    if not args.reuse:
        prepare(root, args.workdir, args.assignments, args.profile)
    table, verdict = compare(args.workdir, args.split)
    full = root / "data" / "labels.parquet"
    seeds = [yaml.safe_load((r / "params.yaml").read_text(encoding="utf-8"))["sim"]["seed"]
             for r in (root, args.workdir)]
    if full.is_file() and seeds[0] == seeds[1]:
        # the control's wheels drive the full world: same seed, same labels, bit for bit
        same = pd.read_parquet(full).equals(pd.read_parquet(args.workdir / "data" /
                                                            "labels.parquet"))
        verdict["labels_equal_full_run"] = same
    with pd.option_context("display.width", 120, "display.max_rows", 200):
        print(table.round(4).to_string(index=False))
    print(json.dumps(verdict, indent=1))
    if args.json:
        args.json.write_text(json.dumps({"table": table.to_dict("records"), "verdict": verdict},
                                        indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
