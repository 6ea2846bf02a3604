"""The ``patches`` stage: POIs of every session into ``data/pois.parquet``, their ground and drone
patches into ``data/patches/`` (see :mod:`uavterrain.dataset.patches` for the layout).

Bad input policy. Errors (:class:`~uavterrain.dataset.patches.PatchError`, naming the session and
file): bad parameters; no session; a session without its ingested tables, attitude, ground-camera
frame index or camera_info; a calibration file without ``T_base_cam``; ground frames of another size
than camera_info says. Counted in ``summary.json`` and skipped: ground frames that do not decode
(the index's ``ok``) or fall outside the RTK or attitude span; drone frames outside the RTK span
or without the marker; views out of frame or on the robot's body; a session's drone video when
the clock synchronisation failed or there is no video (with the reason); a session's ground
camera when the bag had none (``skipped``, with the reason).
"""

from __future__ import annotations

import os
import tempfile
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
from uavterrain.dataset import uav as patches_uav
from uavterrain.dataset import ugv as patches_ugv
from uavterrain.dataset.patches import PatchError, PatchesConfig, PatchStore
from uavterrain.dataset.pois import PoiError, RobotTrack, make_pois, read_session_track
from uavterrain.ingest.bags import CameraFrames
from uavterrain.ingest.sessions import IngestError, SessionSource, discover_sessions
from uavterrain.sync import SyncError, read_clock_offset, read_drone_video
from uavterrain.sync.attitude import AttitudeError, read_attitude

POIS_FILE, PATCHES_DIR, CALIBRATION_FILE, SYNC_FILE = ("pois.parquet", "patches",
                                                       "calibration.yaml", "sync.yaml")


@dataclass
class StagePaths:
    """Where the stage reads and writes; each defaults to the project's."""

    raw_dir: Path
    interim_dir: Path
    attitude_dir: Path
    calibration: Path
    sync: Path
    pois: Path
    patches: Path

    @classmethod
    def default(cls, **overrides: Path | None) -> StagePaths:
        data = paths.data_dir()
        values = {"raw_dir": paths.raw_dir(), "interim_dir": data / "interim",
                  "attitude_dir": data / "attitude", "calibration": data / CALIBRATION_FILE,
                  "sync": data / SYNC_FILE, "pois": data / POIS_FILE,
                  "patches": data / PATCHES_DIR}
        values.update({k: Path(v) for k, v in overrides.items() if v is not None})
        return cls(**values)


@dataclass
class StageResult:
    pois: pd.DataFrame
    index: pd.DataFrame
    summary: dict[str, Any]
    #: wall-clock seconds per session; kept out of the written summary, whose hash DVC tracks
    seconds: dict[str, float] = field(default_factory=dict)


def read_extrinsics(path: Path) -> np.ndarray:
    """(4, 4) ``T_base_cam`` of ``data/calibration.yaml``."""
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        T = np.asarray(doc["T_base_cam"], dtype=np.float64)
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise PatchError(f"{path}: no camera extrinsics T_base_cam ({type(err).__name__}: {err}); "
                         "run the calibration stage") from err
    if T.shape != (4, 4) or not np.allclose(T[3], [0, 0, 0, 1]) \
            or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
        raise PatchError(f"{path}: T_base_cam is not a rigid (4, 4) transform")
    return T


def read_ground_camera(session: str, interim_dir: Path, T_base_cam: np.ndarray
                       ) -> tuple[patches_ugv.GroundCamera, pd.DataFrame]:
    """The session's camera (intrinsics from its camera_info) and its decodable frames' index."""
    info_path = Path(interim_dir) / session / "camera_info.parquet"
    index_path = Path(interim_dir) / session / "camera_frames.parquet"
    for p in (info_path, index_path):
        if not p.is_file():
            raise PatchError(f"session {session}: no {p.name} at {p}; run the ingest stage")
    info = pd.read_parquet(info_path)
    columns = ["fx", "fy", "cx", "cy", "width", "height"]
    if info.empty or any(c not in info.columns for c in columns):
        raise PatchError(f"session {session}: {info_path} lacks rows or columns {columns}")
    values = info[columns].astype(np.float64)
    if (values.max() - values.min()).abs().max() > 1e-6:
        raise PatchError(f"session {session}: camera_info changes during the session "
                         f"({info_path}); one intrinsics per session is supported")
    fx, fy, cx, cy, width, height = values.iloc[0]
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    frames = pd.read_parquet(index_path)
    odd = frames[(frames["width"] != width) | (frames["height"] != height)]
    if len(odd):
        row = odd.iloc[0]
        raise PatchError(f"session {session}: frame {row['stamp_ns']} ns of topic {row['topic']} "
                         f"is {row['width']} × {row['height']} px, camera_info says "
                         f"{int(width)} × {int(height)}")
    return patches_ugv.GroundCamera(K, int(width), int(height), T_base_cam), frames


def _session_ugv(source: SessionSource, stage: StagePaths, config: PatchesConfig,
                 track: RobotTrack, pois: pd.DataFrame, T_base_cam: np.ndarray | None,
                 store: PatchStore) -> dict[str, Any]:
    folder = stage.interim_dir / source.name
    if not any((folder / f).is_file() for f in ("camera_frames.parquet", "camera_info.parquet")):
        return {"skipped": "no ground camera: the bag has no ground_camera or camera_info topic",
                "views": 0}
    if T_base_cam is None:
        raise PatchError(f"session {source.name} has ground camera frames but there is no "
                         f"{stage.calibration}; run the calibration stage")
    camera, index = read_ground_camera(source.name, stage.interim_dir, T_base_cam)
    try:
        attitude = read_attitude(source.name, stage.attitude_dir)
    except AttitudeError as err:
        raise PatchError(str(err)) from err
    counts: dict[str, Any] = {"frames_total": len(index),
                              "frames_not_decodable": int((~index["ok"]).sum())}
    good = index[index["ok"]]
    if good["topic"].nunique() > 1:
        raise PatchError(f"session {source.name}: the frame index holds several topics "
                         f"{sorted(good['topic'].unique())}")
    if good.empty:
        counts["views"] = 0
        return counts
    stamps = dict(zip(good["stamp_ns"].astype(np.int64), good["t"].astype(np.float64)))
    before = store.count("ugv")
    try:
        with CameraFrames(source, str(good["topic"].iloc[0])) as frames:
            for cut, fields in patches_ugv.session_views(
                    frames.frames(list(stamps)), stamps, camera, track, attitude, pois,
                    config.patch, config.ugv, counts):
                store.add("ugv", cut, {"session": source.name, **fields})
    except IngestError as err:
        raise PatchError(str(err)) from err
    counts["views"] = store.count("ugv") - before
    return counts


def _session_uav(source: SessionSource, stage: StagePaths, config: PatchesConfig,
                 track: RobotTrack, pois: pd.DataFrame, store: PatchStore) -> dict[str, Any]:
    try:
        offset = read_clock_offset(source.name, stage.sync)
        video = read_drone_video(source.folder)
    except SyncError as err:
        return {"skipped": str(err), "views": 0}
    counts: dict[str, Any] = {"clock_offset_s": offset}
    before = store.count("uav")
    rows_before = len(store.rows)
    for cut, fields in patches_uav.session_views(video, offset, track, pois, config.patch,
                                                 config.uav, counts):
        store.add("uav", cut, {"session": source.name, **fields})
    counts["views"] = store.count("uav") - before
    new = pd.DataFrame(store.rows[rows_before:])
    if len(new):
        ratio = new["gsd_paper_m"] / new["gsd_m"]
        counts["paper_vs_corrected"] = {
            "gsd_ratio_median": float(ratio.median()),
            "centre_shift_m_median": float(new["paper_shift_m"].median()),
            "centre_shift_m_p95": float(new["paper_shift_m"].quantile(0.95)),
            "altitude_m_median": float(new["altitude_m"].median())}
    return counts


def extract_patches(section: Mapping[str, Any], marker: Mapping[str, Any],
                    robot: Mapping[str, Any], *, progress: bool = True,
                    **where: Path | None) -> StageResult:
    """The patches stage. ``section``: params ``patches``; ``marker``: params ``sync.marker``;
    ``robot``: params ``robot``.

    ``where`` overrides :class:`StagePaths` fields (``raw_dir``, ``interim_dir``, ...).
    Writes ``patches``, then ``pois``; returns what it wrote.
    """
    config = PatchesConfig.from_params(section, marker, robot)
    stage = StagePaths.default(**where)
    try:
        sources = [s for s in discover_sessions(stage.raw_dir)
                   if (stage.interim_dir / s.name).is_dir()]
    except IngestError as err:
        raise PatchError(str(err)) from err
    if not sources:
        raise PatchError(f"no session of {stage.raw_dir} is ingested into {stage.interim_dir}")
    # a campaign without a ground camera has no calibration to read
    T_base_cam = read_extrinsics(stage.calibration) if stage.calibration.is_file() else None
    tracks, tables = {}, []
    for source in sources:
        try:
            tracks[source.name] = read_session_track(source.name, stage.interim_dir, config.pois)
        except PoiError as err:
            raise PatchError(str(err)) from err
        tables.append(make_pois(source.name, str(source.meta["terrain"]), tracks[source.name],
                                config.pois))
    pois = pd.concat(tables, ignore_index=True)
    store = PatchStore(config.patch.size_px)
    summary: dict[str, Any] = {"sessions": {}}
    seconds: dict[str, float] = {}
    for source in tqdm(sources, desc="patches", unit="session", disable=not progress):
        started = time.perf_counter()
        own = pois[pois["session"] == source.name]
        entry: dict[str, Any] = {"terrain": str(source.meta["terrain"]), "pois": len(own),
                                 "straight_stretches": len(tracks[source.name].intervals)}
        entry["ugv"] = _session_ugv(source, stage, config, tracks[source.name], own, T_base_cam,
                                    store)
        entry["uav"] = _session_uav(source, stage, config, tracks[source.name], own, store)
        seconds[source.name] = round(time.perf_counter() - started, 2)
        summary["sessions"][source.name] = entry
    summary["views"] = {v: store.count(v) for v in ("ugv", "uav")}
    summary["patch"] = {"size_m": config.patch.size_m, "size_px": config.patch.size_px,
                        "uav_scale_method": config.uav.scale_method}
    store.write(stage.patches, summary)
    # written last: a failed run leaves no POI table that the patches do not match
    _write_parquet(pois, stage.pois)
    return StageResult(pois, store.index(), summary, seconds)


def _write_parquet(table: pd.DataFrame, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, scratch = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(handle)
    try:
        table.to_parquet(scratch, index=False)
        os.replace(scratch, path)
    except BaseException:
        Path(scratch).unlink(missing_ok=True)
        raise
