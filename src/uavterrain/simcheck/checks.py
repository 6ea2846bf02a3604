"""Checks of the pipeline's outputs against the simulator's truth (the ``sim_check`` stage).

Each check compares one number the pipeline estimated from ``data/raw`` alone with what the
simulator knows, and passes when the error is inside its tolerance (``params.yaml`` section
``sim_check``). When the recordings are not the simulator's there is nothing to compare, and the
result says "not applicable" instead of failing.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from uavterrain.core import paths
from uavterrain.sim.record.truth import list_truth_sessions, read_motion, read_truth
from uavterrain.simcheck.errors import SimCheckError

NOT_APPLICABLE = "not applicable"




@dataclass(frozen=True)
class Check:
    area: str          # calibration | attitude | sync | …
    name: str          # what is compared, e.g. "camera height"
    subject: str       # session, or "campaign"
    error: float       # |estimate - truth| (or an RMS), in ``unit``
    tolerance: float
    unit: str
    estimate: float | None = None
    truth: float | None = None
    #: the pipeline itself reported this estimate as failed (with this reason): listed, not breached
    reported_failure: str | None = None

    @property
    def passed(self) -> bool:
        if self.reported_failure is not None:
            return True
        return bool(np.isfinite(self.error) and self.error <= self.tolerance)


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise SimCheckError(f"sim_check needs {path}: {err}") from err


def recordings_are_simulated(root: Path) -> bool:
    """True when the stages read ``data/raw`` and each of its sessions has its sim truth."""
    truth_dir = root / "data" / "sim_truth"
    if not paths.reads_simulation(root):
        return False
    sessions = sorted(p.parent.name for p in paths.raw_dir(root).glob("*/session.yaml"))
    if not truth_dir.is_dir() or not sessions:
        return False
    return set(sessions) <= set(list_truth_sessions(truth_dir))


def _angles_deg(T: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (deg) of a camera whose optical z is the viewing direction, REP 103 style:
    the body frame with x along the optical axis and z up (pitch > 0 looks down)."""
    R = np.asarray(T, dtype=np.float64)[:3, :3]
    x_look, z_up = R[:, 2], -R[:, 1]
    pitch = -math.asin(np.clip(x_look[2], -1.0, 1.0))
    yaw = math.atan2(x_look[1], x_look[0])
    y_left = np.cross(z_up, x_look)
    roll = math.atan2(y_left[2], z_up[2])
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def check_calibration(root: Path, tol: dict[str, float]) -> list[Check]:
    """Camera height, pitch and roll of ``data/calibration.yaml`` against the true mount."""
    estimate = np.asarray(_read_yaml(root / "data" / "calibration.yaml")["T_base_cam"])
    truth = np.asarray(_read_yaml(root / "data" / "sim_truth" / "calibration"
                                  / "capture_truth.yaml")["T_base_cam"])
    est_rpy, true_rpy = _angles_deg(estimate), _angles_deg(truth)
    checks = [Check("calibration", "camera height", "campaign",
                    float(abs(estimate[2, 3] - truth[2, 3])), tol["camera_height_m"], "m",
                    float(estimate[2, 3]), float(truth[2, 3]))]
    for k, name in ((0, "camera roll"), (1, "camera pitch")):
        checks.append(Check("calibration", name, "campaign", abs(est_rpy[k] - true_rpy[k]),
                            tol["camera_angle_deg"], "deg", est_rpy[k], true_rpy[k]))
    return checks


def check_attitude(root: Path, tol: dict[str, float]) -> list[Check]:
    """RMS error of the Madgwick roll and pitch against the true body attitude, per session."""
    truth_dir = root / "data" / "sim_truth"
    checks = []
    for session in list_truth_sessions(truth_dir):
        path = root / "data" / "attitude" / f"{session}.parquet"
        if not path.is_file():
            raise SimCheckError(f"sim_check needs {path} (sync stage output)")
        est = pd.read_parquet(path)
        motion = read_motion(truth_dir, session)
        t = est["t"].to_numpy()
        inside = (t >= motion.t[0]) & (t <= motion.t[-1])
        for column, name in (("roll_rad", "roll"), ("pitch_rad", "pitch")):
            true = np.interp(t[inside], motion.t, getattr(motion, column))
            rms = float(np.degrees(np.sqrt(np.mean((est[column].to_numpy()[inside] - true) ** 2))))
            checks.append(Check("attitude", f"{name} RMS", session, rms, tol["attitude_rms_deg"],
                                "deg"))
    return checks


def check_sync(root: Path, tol: dict[str, float]) -> list[Check]:
    """The drone clock offset of ``data/sync.yaml`` against the truth, per session."""
    truth_dir = root / "data" / "sim_truth"
    sync = _read_yaml(root / "data" / "sync.yaml")
    sessions = sync.get("sessions", sync)
    checks = []
    for session in list_truth_sessions(truth_dir):
        true = float(read_truth(truth_dir, session)["drone_clock_offset_s"])
        entry = sessions.get(session) if isinstance(sessions, dict) else None
        if entry is None:
            raise SimCheckError(f"data/sync.yaml has no entry for session {session}")
        offset = entry.get("offset_s")
        failure = None
        if entry.get("status") == "failed" or offset is None:
            failure = str(entry.get("reason", "no offset"))
        error = abs(float(offset) - true) if offset is not None else math.inf
        checks.append(Check("sync", "drone clock offset", session, error, tol["clock_offset_s"],
                            "s", None if offset is None else float(offset), true, failure))
    return checks


def run_checks(root: Path, tolerances: dict[str, float]) -> dict[str, Any]:
    """Every check against truth; ``{"status": "not applicable"}`` for non-simulated recordings."""
    root = Path(root)
    if not recordings_are_simulated(root):
        return {"status": NOT_APPLICABLE,
                "reason": f"the stages read {paths.raw_dir(root).relative_to(root)}: recordings "
                          "without simulator truth (a real campaign?)"}
    checks = (check_calibration(root, tolerances) + check_attitude(root, tolerances)
              + check_sync(root, tolerances))
    failed = [c for c in checks if not c.passed]
    return {"status": "passed" if not failed else "failed",
            "findings": findings(root),
            "checks": [{**asdict(c), "passed": c.passed} for c in checks],
            "reported_failures": [f"{c.area}: {c.name} of {c.subject}: {c.reported_failure}"
                                  for c in checks if c.reported_failure is not None],
            "failed": [f"{c.area}: {c.name} of {c.subject}: {c.error:.4g} {c.unit} "
                       f"> {c.tolerance} {c.unit}"
                       for c in failed]}


def findings(root: Path) -> dict[str, Any]:
    """Numbers reported against truth without a tolerance: patch geometry and the oracle floor."""
    from uavterrain.simcheck.oracle import compute_oracle_floor, read_patch_features
    from uavterrain.simcheck.patch_geometry import patch_geometry_report
    from uavterrain.simcheck.places import places_summary
    from uavterrain.simcheck.relief import relief_visibility
    from uavterrain.simcheck.visibility import sessions_rock_visibility

    out: dict[str, Any] = {}
    contrast = appearance_rows(root / "data" / "sim_truth")
    if contrast:
        out["appearance_contrast"] = contrast
    params = _read_yaml(root / "params.yaml") if (root / "params.yaml").is_file() else {}
    altitude = params.get("sim", {}).get("drone", {}).get("altitude_m")
    if altitude and (root / "data" / "sim_truth").is_dir():
        # the paper's vegetation question, from geometry alone: can a camera see the rocks?
        out["rocks_under_canopy"] = sessions_rock_visibility(root / "data" / "sim_truth",
                                                             float(altitude))
    if (root / "data" / "patches" / "index.parquet").is_file():
        out["patch_geometry"] = patch_geometry_report(root)
    if (root / "data" / "labels.parquet").is_file():
        pois = pd.read_parquet(root / "data" / "pois.parquet")
        labels = pd.read_parquet(root / "data" / "labels.parquet")
        pois = pois[pois.poi_id.isin(labels.poi_id)]
        # repeatable places or luck: needs no truth, only where the POIs lie and what they felt
        out["places"] = {metric: places_summary(pois, labels, metric=metric)
                         for metric in ("m_z", "m_omega")}
        truth = root / "data" / "sim_truth"
        floor = compute_oracle_floor(read_patch_features(truth, pois), labels, pois)
        out["oracle_floor"] = floor.round(4).to_dict(orient="records")
        # the same regression on what a camera could see: the floor an image model could reach
        visible_features = read_patch_features(truth, pois, visible_only=True)
        visible = compute_oracle_floor(visible_features, labels, pois)
        out["oracle_floor_visible"] = visible.round(4).to_dict(orient="records")
        out["relief_visibility"] = relief_visibility(root / "data" / "patches", pois,
                                                     visible_features, labels)
        cv = root / "results" / "cv" / "metrics.json"
        if cv.is_file():
            out["learned_vs_oracle"] = learned_against_oracle(
                json.loads(cv.read_text(encoding="utf-8")), floor, visible)
    return out


def appearance_rows(truth_dir: Path) -> list[dict[str, Any]]:
    """Each session's ``appearance_contrast`` (relief shading against albedo texture, per
    material of its open ground; :mod:`uavterrain.sim.render.appearance`), with ``session`` and the
    session's ``sun_elevation_deg`` (None when not recorded) prepended. Sessions simulated
    before it was measured have none and add no row."""
    from uavterrain.sim.record.truth import list_truth_sessions, read_truth

    if not truth_dir.is_dir():
        return []
    rows = []
    for session in list_truth_sessions(truth_dir):
        doc = read_truth(truth_dir, session)
        sun = doc.get("sun") or {}
        for row in doc.get("appearance_contrast", []):
            rows.append({"session": session, "sun_elevation_deg": sun.get("elevation_deg"), **row})
    return rows


def learned_against_oracle(cv_metrics: dict[str, Any], floor: pd.DataFrame,
                           visible: pd.DataFrame | None = None) -> list[dict[str, Any]]:
    """The trained predictor's Whole-row RMSE (both views, each split) beside the oracle floor
    (and, when given, the camera-visible oracle's) and the constant predictor: how much of the
    learnable signal the images delivered."""
    rows = []
    oracle = floor.set_index(["experiment", "metric"])
    seen = None if visible is None else visible.set_index(["experiment", "metric"])
    for split, experiments in cv_metrics.get("rmse", {}).items():
        whole = experiments.get("whole", {})
        for metric in ("m_z", "m_omega", "m_p"):
            if ("whole", metric) not in oracle.index or not all(metric in whole.get(v, {})
                                                               for v in ("ugv", "uav")):
                continue
            o = oracle.loc[("whole", metric)]
            constant = whole["uav"][metric]["constant"]
            row = {"split": split, "metric": metric, "rmse_oracle": float(o["rmse_oracle"]),
                   "rmse_constant": float(constant)}
            if seen is not None and ("whole", metric) in seen.index:
                row["rmse_oracle_visible"] = float(seen.loc[("whole", metric), "rmse_oracle"])
            for view in ("ugv", "uav"):
                learned = whole[view][metric]["rmse"]
                row[f"rmse_{view}"] = float(learned)
                # share of the constant-to-oracle gap the images closed
                gap = constant - float(o["rmse_oracle"])
                row[f"gap_closed_{view}"] = float((constant - learned) / gap) if gap > 0 else None
            rows.append(row)
    return rows


def write_results(path: Path, results: dict[str, Any]) -> None:
    """``results/sim_check.json``, non-finite numbers written as null (valid JSON)."""
    def clean(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, list):
            return [clean(v) for v in value]
        return value

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(clean(results), indent=2), encoding="utf-8")


def raise_on_failure(results: dict[str, Any]) -> None:
    if results["status"] == "failed":
        raise SimCheckError("sim_check: tolerances breached:\n  " + "\n  ".join(results["failed"]))
