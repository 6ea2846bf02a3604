"""What the calibration stage writes: ``data/calibration.yaml``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uavterrain.calib.extrinsics import MOUNT_KEYS, CalibrationResult, mount_angles


def spread(result: CalibrationResult) -> dict[str, dict[str, float]]:
    """Mean, std, min and max over the used captures of each per-capture mount estimate."""
    table = np.array([[mount_angles(v.T_base_cam)[k] for k in MOUNT_KEYS] for v in result.views])
    return {k: {"mean": float(col.mean()), "std": float(col.std(ddof=1)) if len(col) > 1 else 0.0,
                "min": float(col.min()), "max": float(col.max())}
            for k, col in zip(MOUNT_KEYS, table.T)}


def _intrinsics_source(result: CalibrationResult, source: str) -> dict[str, Any]:
    fit, captures = result.intrinsic_fit, result.captures
    if fit is None:
        # relative to the capture folder: the document must not depend on where the project lives
        file = captures.intrinsics_file
        name = file.relative_to(captures.folder).as_posix() if file is not None else "?"
        return {"source": f"given: {source}/{name}"}
    return {"source": "calibrated: cv2.calibrateCamera over the captures with a board",
            "calibration": {"reprojection_rms_px": round(fit.rms_px, 6),
                            "per_view": [{"image": name, "rms_px": round(err, 6)}
                                         for name, err in zip(fit.images, fit.per_view_rms_px)]}}


def calibration_document(result: CalibrationResult, source: str) -> dict[str, Any]:
    """What ``data/calibration.yaml`` holds: extrinsics, intrinsics, errors, captures used."""
    intr, n = result.captures.intrinsics, len(result.views[0].corners_px)
    assert intr is not None  # calibrate() always ends with intrinsics
    squared = [v.rms_px ** 2 for v in result.views]
    r = lambda x: round(float(x), 6)  # noqa: E731 - one rounding rule for the whole document
    return {
        "source": source,
        # full precision: rounding would leave the rotation visibly non-orthonormal
        "T_base_cam": [[float(x) for x in row] for row in result.T_base_cam],
        "frames": {"parent": "base_link (REP 103, on the ground plane)",
                   "child": "camera optical frame (z forward, x right, y down)",
                   "meaning": "p_base = T_base_cam @ p_cam"},
        "mount": {k: r(v) for k, v in mount_angles(result.T_base_cam).items()},
        "mount_standard_error": {k: r(v) for k, v in result.standard_error.items()},
        "mount_tape_only": {k: r(v) for k, v in mount_angles(result.T_base_cam_tape).items()},
        "angles": "roll, pitch, yaw (deg, REP 103, pitch > 0 looks down) of the frame with x "
                  "along the optical axis and z up; height_m = camera centre above the ground",
        "intrinsics": {"camera_name": intr.name, "image_width": intr.width,
                       "image_height": intr.height,
                       "camera_matrix": [[float(x) for x in row] for row in intr.K],
                       "distortion_model": intr.distortion_model,
                       "distortion_coefficients": [r(x) for x in intr.D],
                       **_intrinsics_source(result, source)},
        "reprojection_rms_px": {"overall": r(np.sqrt(np.mean(squared))),
                                "pixel_sigma_px": r(result.pixel_sigma_px)},
        "per_capture": [{"image": v.capture.name,
                         "corners": n, "rms_px": r(v.rms_px), "board_rms_px": r(v.board_rms_px),
                         "tape_correction": dict(zip(("x_m", "y_m", "yaw_deg"),
                                                     (r(c) for c in v.correction))),
                         **{k: r(x) for k, x in mount_angles(v.T_base_cam).items()}}
                        for v in result.views],
        "spread": {k: {s: r(x) for s, x in d.items()} for k, d in spread(result).items()},
        "captures": {"listed": len(result.captures.captures), "used": len(result.views),
                     "skipped": len(result.skipped), "skipped_files": list(result.skipped)},
    }


def write_calibration(result: CalibrationResult, path: Path, source: str) -> Path:
    """Write :func:`calibration_document` as YAML to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(calibration_document(result, source), sort_keys=False,
                          default_flow_style=None, width=100)
    path.write_text(text, encoding="utf-8")
    return path
