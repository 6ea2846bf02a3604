"""How much data does the network need to read the ground? Skill against campaign size.

    .venv/bin/python scripts/learning_curve.py . /tmp/uavterrain-seeds/seed-1 \
        /tmp/uavterrain-seeds/seed-2 [--json out.json]

Each root is a finished default run (``dvc repro``) of one seed of the simulated world: the same
five sites, drawn again. For k = 1 … K the first k campaigns are pooled (their sessions kept
apart: seed k's gravel is other ground than seed 1's) into a campaign k times the default's, and
the ``train`` stage's cross-validation runs on it unchanged but for its rows: the spatial split,
the Whole row only, the default's folds, epochs and precision. Per view and metric it prints the
network's skill over the constant predictor (1 − RMSE_net / RMSE_const) and over the
true-terrain-mean predictor, beside the two oracle floors of ``sim_check`` on the same pooled POIs
(a ridge on all true features under the patch; on the camera-visible ones only), with the number
of training POIs. About 3 + 6 + 9 minutes of training for K = 3 on the reference CPU.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from uavterrain.learn.crossval import (
    CrossValConfig,
    CrossValData,
    paired_pois,
    read_crossval_data,
    run_crossval,
)
from uavterrain.learn.model import select_device
from uavterrain.simcheck.oracle import compute_oracle_floor, read_patch_features

METRICS_SHOWN = ("m_z", "m_omega")


def pool(roots: list[Path]) -> tuple[CrossValData, pd.DataFrame, pd.DataFrame]:
    """The campaigns of ``roots`` as one: POI ids and sessions suffixed ``@k``, patch rows
    offset. Also the pooled oracle features (all, visible only), by POI id."""
    parts, features, visible = [], [], []
    offsets = {"ugv": 0, "uav": 0}
    for k, root in enumerate(roots, start=1):
        data = read_crossval_data(root / "data")
        tag = f"@{k}"
        index = data.index.assign(poi_id=data.index["poi_id"] + tag)
        index["row"] = index["row"] + index["view"].map(offsets)
        for view in offsets:
            offsets[view] += len(data.arrays[view])
        pois = data.pois.assign(poi_id=data.pois["poi_id"] + tag,
                                session=data.pois["session"] + tag)
        labels = data.labels.assign(poi_id=data.labels["poi_id"] + tag)
        parts.append((index, data.arrays, labels, pois, data.patch_size_m))
        labelled = data.pois[data.pois["poi_id"].isin(data.labels["poi_id"])]
        truth = root / "data" / "sim_truth"
        for out, only in ((features, False), (visible, True)):
            table = read_patch_features(truth, labelled, visible_only=only)
            out.append(table.assign(poi_id=table["poi_id"] + tag))
    sizes = {p[4] for p in parts}
    if len(sizes) != 1:
        raise SystemExit(f"the runs cut patches of different sizes: {sorted(sizes)} m")
    arrays = {view: np.concatenate([np.asarray(p[1][view]) for p in parts]) for view in offsets}
    data = CrossValData(pd.concat([p[0] for p in parts], ignore_index=True), arrays,
                        pd.concat([p[2] for p in parts], ignore_index=True),
                        pd.concat([p[3] for p in parts], ignore_index=True), sizes.pop())
    return data, pd.concat(features, ignore_index=True), pd.concat(visible, ignore_index=True)


def curve_point(data: CrossValData, features: pd.DataFrame, visible: pd.DataFrame,
                config: CrossValConfig) -> pd.DataFrame:
    """One campaign size: skills of the network, the terrain mean and both oracle floors."""
    result = run_crossval(data, config, select_device(), progress=False)
    whole = result.predictions[result.predictions["experiment"] == "whole"]
    pois = paired_pois(data, config.ugv_max_distance_m)
    floors = {name: compute_oracle_floor(table, data.labels, pois, folds=config.folds)
              .query("experiment == 'whole'").set_index("metric")["skill"]
              for name, table in (("oracle_all", features), ("oracle_visible", visible))}
    rows = []
    for (view, metric), cell in whole.groupby(["view", "metric"]):
        if metric not in METRICS_SHOWN:
            continue

        def rmse(column: str, cell: pd.DataFrame = cell) -> float:
            return float(np.sqrt(np.mean((cell[column] - cell["label"]) ** 2)))

        net, const, terrain = rmse("prediction"), rmse("constant"), rmse("terrain_mean")
        rows.append({"view": view, "metric": metric, "pois": len(pois),
                     "train_pois": int(round(len(pois) * (config.folds - 1) / config.folds
                                             * (1 - config.validation_fraction))),
                     "skill_over_constant": 1 - net / const,
                     "skill_over_terrain_mean": 1 - net / terrain,
                     "terrain_mean_skill": 1 - terrain / const,
                     "oracle_all_skill": float(floors["oracle_all"][metric]),
                     "oracle_visible_skill": float(floors["oracle_visible"][metric])})
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", nargs="+", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    params = yaml.safe_load((args.roots[0] / "params.yaml").read_text(encoding="utf-8"))
    config = replace(CrossValConfig.from_params(params["train"]["crossval"]),
                     splits=("spatial",), spatial_rows="whole", save_models="none")
    table = []
    for k in range(1, len(args.roots) + 1):
        data, features, visible = pool(args.roots[:k])
        point = curve_point(data, features, visible, config).assign(campaigns=k)
        table.append(point)
        print(point.round(4).to_string(index=False), flush=True)
    table = pd.concat(table, ignore_index=True)
    print(table.round(4).to_string(index=False))
    if args.json:
        args.json.write_text(json.dumps(table.to_dict("records"), indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
