"""Every claim of the paper against one run's outputs: what notebook 10 shows and what
``scripts/seeds.py`` computes for each seed's run, from the same files."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from uavterrain.report import claims as cl
from uavterrain.report import findings
from uavterrain.report.consistency import check_paper
from uavterrain.report.errors import ReportError
from uavterrain.report.published import published_table

__all__ = ["RUN_INPUTS", "assemble_claims", "campaign_scale"]

#: the files of a run the claims are read from, relative to its project root
RUN_INPUTS = ("results/cv/metrics.json", "results/ablation_distance.json",
              "results/ablation_distance.csv", "results/ablation_blur.json",
              "results/ablation_blur.csv", "results/campus_map.json",
              "results/ingest_report.json", "data/pois.parquet", "data/patches/index.parquet")

_PUBLISHED_SCALE = {"driving_min": "dataset_duration_min", "distance_km": "dataset_distance_km",
                    "patches": "dataset_patches", "ground_images": "dataset_ground_images",
                    "aerial_images": "dataset_aerial_images"}


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise ReportError(f"{path}: cannot read the run's result: {err}") from err


def campaign_scale(ingest: Mapping[str, Any], pois: pd.DataFrame, views: pd.DataFrame,
                   spacing_m: float) -> dict[str, float]:
    """The campaign's size as the paper counts it: minutes driven (IMU durations), km of straight
    POI track, patches (POIs), ground and aerial images (distinct frames that gave a patch)."""
    frames = views[["view", "session", "t_frame"]].drop_duplicates()
    return {"driving_min": sum(s["imu"]["duration_s"] for s in ingest["sessions"].values()) / 60,
            "distance_km": len(pois) * spacing_m / 1000,
            "patches": len(pois),
            "ground_images": int((frames["view"] == "ugv").sum()),
            "aerial_images": int((frames["view"] == "uav").sum())}


def assemble_claims(root: Path, split: str, spacing_m: float) -> pd.DataFrame:
    """The claims table of the run whose project root is ``root`` (:data:`RUN_INPUTS`), its
    verdicts as measured on that run alone: the paper against itself, Table I cell by cell under
    ``split`` (and the random split when it was run), the abstract's averages, the ablations,
    the campus, the campaign's scale. ``spacing_m`` is the POI spacing (``patches.pois``)."""
    root = Path(root)
    missing = [p for p in RUN_INPUTS if not (root / p).is_file()]
    if missing:
        raise ReportError(f"{root}: the run lacks {missing}; run its stages first (dvc repro)")
    results = root / "results"
    cv = _read_json(results / "cv" / "metrics.json")
    claims = cl.consistency_claims(check_paper())
    claims += cl.table1_claims(cv, split) + cl.abstract_claims(cv, split)
    if "random" in cv.get("rmse", {}) and split != "random":
        claims += cl.table1_claims(cv, "random")
    else:
        missing_random = findings.random_split_claim(cv)
        claims += [missing_random] if missing_random is not None else []
    claims += findings.distance_claims(_read_json(results / "ablation_distance.json"),
                                       pd.read_csv(results / "ablation_distance.csv"), split)
    claims.append(findings.blur_claim(_read_json(results / "ablation_blur.json"),
                                      pd.read_csv(results / "ablation_blur.csv"), split))
    claims += findings.campus_claims(_read_json(results / "campus_map.json"))
    reproduced = campaign_scale(_read_json(results / "ingest_report.json"),
                                pd.read_parquet(root / "data" / "pois.parquet"),
                                pd.read_parquet(root / "data" / "patches" / "index.parquet"),
                                spacing_m)
    published = published_table().set_index("key")["value"]
    claims += findings.scale_claims({k: published[v] for k, v in _PUBLISHED_SCALE.items()},
                                    reproduced)
    return cl.claims_table(claims)
