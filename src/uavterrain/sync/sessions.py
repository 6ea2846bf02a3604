"""Synchronising every session's drone video: the stage's ``data/sync.yaml``."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from tqdm.auto import tqdm

from uavterrain.core import paths
from uavterrain.ingest.errors import IngestError
from uavterrain.ingest.motion import read_position
from uavterrain.sync.clock import (
    OffsetEstimate,
    RobotMotion,
    check_estimate,
    estimate_offset,
    yaw_from_gyro,
)
from uavterrain.sync.config import METHOD, SYNC_FILE, SyncConfig
from uavterrain.sync.errors import SyncError
from uavterrain.sync.registration import MarkerTrack, track_marker
from uavterrain.sync.video import read_drone_video


@dataclass
class SessionSync:
    """One session's synchronisation: the estimate, or why there is none."""

    session: str
    status: str                          # ok | failed
    reason: str | None = None
    frames_total: int = 0
    frames_tracked: int = 0
    seconds: float = 0.0
    fps: float | None = None
    estimate: OffsetEstimate | None = None
    track: MarkerTrack | None = field(default=None, repr=False)
    motion: RobotMotion | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The ``data/sync.yaml`` entry; a failed session has no offset, only its reason."""
        e = self.estimate if self.status == "ok" else None
        entry: dict[str, Any] = {
            "status": self.status,
            "offset_s": None if e is None else round(e.offset_s, 6),
            "stderr_s": None if e is None else round(e.stderr_s, 6),
            "residual_m": None if e is None or "track" not in e.channels
            else round(e.residual_m, 5),
            "residual_heading_deg": None if e is None or "heading" not in e.channels
            else round(math.degrees(e.channels["heading"].rms), 4),
            "frames_tracked": self.frames_tracked, "frames_total": self.frames_total,
            "frames_used": None if e is None else e.frames_used,
        }
        if e is not None:
            entry |= {
                "outliers": e.outliers,
                "track_scale": None if "track" not in e.channels
                else round(e.channels["track"].scale, 5),
                "ambiguity": round(e.ambiguity, 5),
                "channels": {c: {"offset_s": round(x, 6), "stderr_s": round(se, 6)}
                             for c, (x, se) in e.alone_s.items()},
                "channels_dropped": dict(e.dropped) or None,
            }
        # no wall-clock time here: it would give the same estimate a new DVC hash on every run
        # and re-run every stage downstream (``seconds`` stays on this object for the notebook)
        return entry | {"fps": self.fps, "method": METHOD, "reason": self.reason}


def read_robot_motion(interim_dir: Path, session: str) -> RobotMotion:
    """A session's track (RTK, NavSatFix or dead reckoning) and gyro heading from ingest."""
    imu_path = Path(interim_dir) / session / "imu.parquet"
    if not imu_path.is_file():
        raise SyncError(f"no imu table at {imu_path}; run the ingest stage")
    try:
        position = read_position(session, interim_dir)
    except IngestError as err:
        raise SyncError(str(err)) from err
    tables = {"position": position, "imu": pd.read_parquet(imu_path)}
    for name, columns in (("position", ["t", "x", "y"]), ("imu", ["t", "wz"])):
        table = tables[name][columns].dropna().sort_values("t")
        if len(table) < 2:
            raise SyncError(f"session {session}: {name} has fewer than two rows with finite "
                            f"{columns}")
        tables[name] = table
    track, imu = tables["position"], tables["imu"]
    return RobotMotion(track["t"].to_numpy(np.float64), track[["x", "y"]].to_numpy(np.float64),
                       imu["t"].to_numpy(np.float64),
                       yaw_from_gyro(imu["t"].to_numpy(), imu["wz"].to_numpy()))


def sync_session(session: str, session_dir: Path, interim_dir: Path, config: SyncConfig,
                 progress: bool = False) -> SessionSync:
    """Track, align and check one session; a failure is returned, not raised."""
    started = time.perf_counter()
    result = SessionSync(session, "failed")
    try:
        video = read_drone_video(session_dir)
        result.fps = video.fps
        result.motion = read_robot_motion(interim_dir, session)
        result.track = track_marker(video, config, progress)
        result.frames_total = result.track.frames_total
        result.frames_tracked = int(result.track.detected.sum())
        result.estimate = estimate_offset(result.track, result.motion, config)
        problems = check_estimate(result.estimate, config)
        result.status = "failed" if problems else "ok"
        if problems:
            result.reason = "; ".join(problems) + \
                f" (rejected offset {result.estimate.offset_s:.3f} s)"
    except SyncError as err:
        result.reason = str(err)
    result.seconds = time.perf_counter() - started
    return result


def write_sync_yaml(results: list[SessionSync], path: Path) -> Path:
    """``data/sync.yaml``: the convention, then one entry per session."""
    doc = {"convention": "t_robot = t_drone + offset_s (seconds)",
           "sessions": {r.session: r.to_dict() for r in results}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


def sync_sessions(section: Mapping[str, Any], robot: Mapping[str, Any], *,
                  raw_dir: Path | None = None,
                  interim_dir: Path | None = None, output: Path | None = None,
                  progress: bool = True) -> list[SessionSync]:
    """The sync stage's clock part: every ingested session's offset into ``data/sync.yaml``.

    ``section``: params ``sync``; ``robot``: params ``robot``."""
    from uavterrain.ingest.sessions import IngestError, discover_sessions

    config = SyncConfig.from_params(section, robot)
    raw_dir = Path(raw_dir) if raw_dir is not None else paths.raw_dir()
    interim_dir = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"
    try:
        sources = discover_sessions(raw_dir)
    except IngestError as err:
        raise SyncError(str(err)) from err
    ingested = [s for s in sources if (interim_dir / s.name).is_dir()]
    results = [sync_session(s.name, s.folder, interim_dir, config)
               for s in tqdm(ingested, desc="sync", unit="session", disable=not progress)]
    if not results:
        raise SyncError(f"no session of {raw_dir} has been ingested into {interim_dir}")
    write_sync_yaml(results, Path(output) if output is not None else paths.data_dir() / SYNC_FILE)
    return results


def read_clock_offset(session: str, path: Path | None = None) -> float:
    """The offset (s, ``t_robot = t_drone + offset``) of a session from ``data/sync.yaml``.

    Raises :class:`SyncError` for a session that is absent or whose synchronisation failed.
    """
    path = Path(path) if path is not None else paths.data_dir() / SYNC_FILE
    try:
        entry = yaml.safe_load(path.read_text(encoding="utf-8"))["sessions"][session]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise SyncError(f"{path}: no synchronisation for session {session!r}; run the sync "
                        "stage") from err
    if entry.get("status") != "ok" or entry.get("offset_s") is None:
        raise SyncError(f"session {session}: drone clock synchronisation failed: "
                        f"{entry.get('reason')}")
    return float(entry["offset_s"])
