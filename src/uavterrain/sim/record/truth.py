"""The simulator's ground truth, ``data/sim_truth/``: what the recordings were made from.

Layout (one folder per session, plus a README that says the same for a person)::

    sim_truth/README.md
    sim_truth/<session>/world/          World.save: layers.npz, objects.parquet, world.json
    sim_truth/<session>/motion.parquet  TrueMotion columns; t in the robot clock (header stamps)
    sim_truth/<session>/truth.yaml      site and ENU origin, clock facts, items later stages add

Only tests, the ``sim_check`` stage and the closed-loop part of the campus demo read it; the
pipeline stages never do (docs/design.md "Boundaries"). A session folder is written into a hidden
sibling and renamed into place, so one that exists is complete. Items added afterwards (the
drone's true clock offset, true extrinsics, per-patch world features…) go through
:func:`add_truth_items`, which rewrites ``truth.yaml`` atomically.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from uavterrain.core.atomic import staged_folder
from uavterrain.sim.errors import SimError
from uavterrain.sim.records import TrueMotion
from uavterrain.sim.world.world import LAYERS, World

README = "README.md"
TRUTH_YAML = "truth.yaml"
MOTION_FILE = "motion.parquet"
WORLD_DIR = "world"
#: unit and meaning of each TrueMotion column (README and truth.yaml)
MOTION_COLUMNS: dict[str, str] = {
    "t": "s, robot clock (Unix epoch), the bag's header-stamp clock",
    "x_m": "m, ENU east of base_link in the site frame",
    "y_m": "m, ENU north of base_link in the site frame",
    "z_m": "m, height of base_link (ground level under the robot at rest)",
    "roll_rad": "rad, REP 103 body roll",
    "pitch_rad": "rad, REP 103 body pitch",
    "yaw_rad": "rad, ENU heading, counter-clockwise from east",
    "speed_mps": "m/s, forward speed",
    "yaw_rate_radps": "rad/s, yaw rate",
    "segment": "idle | accelerate | straight | brake | turn | correction",
    "power_w": "W, true electrical power drawn from the battery",
}
#: keys that write_site_truth owns; items added later must use other names
RESERVED_KEYS = ("session", "site", "enu_origin", "world", "motion", "clock")


class TruthError(SimError, ValueError):
    """Sim truth is missing, malformed, or would be overwritten."""


def _plain(value: Any, key: str) -> Any:
    """YAML-safe plain data: numpy arrays and scalars become lists and Python numbers."""
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), key)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value), key)
    if hasattr(value, "_asdict"):  # NamedTuple: keep the field names
        return _plain(value._asdict(), key)
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TruthError(f"truth item {key}: mapping keys must be strings")
        return {k: _plain(v, f"{key}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{key}[{i}]") for i, v in enumerate(value)]
    raise TruthError(f"truth item {key}: cannot store a {type(value).__name__} in YAML")


def _origin(origin: Any) -> dict[str, float] | None:
    if origin is None:
        return None
    names = ("latitude_deg", "longitude_deg", "altitude_m")
    try:
        values = ([getattr(origin, n) for n in names] if all(hasattr(origin, n) for n in names)
                  else list(origin))
        lat, lon, alt = (float(v) for v in values)
    except (TypeError, ValueError) as err:
        raise TruthError(f"origin must be (lat_deg, lon_deg, alt_m), got {origin!r}") from err
    return {"latitude_deg": lat, "longitude_deg": lon, "altitude_m": alt}


def _dump_yaml(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True), encoding="utf-8")
    os.replace(tmp, path)


def project_truth_dir(root: Path | None = None) -> Path:
    """``data/sim_truth`` of the project (only the simulator, tests and sim_check use it)."""
    from uavterrain.core import paths

    return paths.project_path("data", "sim_truth", root=root)


def write_truth_readme(truth_dir: Path | str) -> Path:
    """(Re)write ``truth_dir/README.md`` from the layer and column tables of the code."""
    truth_dir = Path(truth_dir)
    truth_dir.mkdir(parents=True, exist_ok=True)
    layers = "\n".join(f"| `{name}` | {dtype} | {unit} |" for name, (dtype, unit) in LAYERS.items())
    columns = "\n".join(f"| `{name}` | {unit} |" for name, unit in MOTION_COLUMNS.items())
    files = {
        "<session>/world/layers.npz": "the site's raster layers (below); cell `[i, j]` is centred "
                                      "at `x0 + j·res` east, `y0 + i·res` north",
        "<session>/world/objects.parquet": "discrete objects (rocks, roots, logs, holes…): "
                                           "`kind, x, y` in m ENU, plus sizes",
        "<session>/world/world.json": "site, resolution, raster origin `(x0, y0)`, seed, layer "
                                      "dtypes and units",
        "<session>/motion.parquet": "the true motion of base_link (columns below), at the IMU "
                                    "rate or finer",
        f"<session>/{TRUTH_YAML}": "site, the WGS84 origin of the site's ENU frame, clock facts, "
                                   "and items added by later simulation steps (true extrinsics, "
                                   "drone clock offset, the sun of the session, relief shading "
                                   "against albedo texture per material), each under its own key",
    }
    layout = "\n".join(f"| `{path}` | {what} |" for path, what in files.items())
    text = f"""# Simulator truth

What the simulated recordings in `data/raw/` were made from. Read only by tests, the `sim_check`
stage and the closed-loop path evaluation of the campus demo; pipeline stages 01-08 and 10 never
read it, so nothing here can leak into a result.

## Layout

| path | what |
|---|---|
{layout}

Times are float64 seconds in the robot clock, the clock of the bag's header stamps. Frames follow
REP 103/105: local ENU per site (x east, y north, metres), yaw counter-clockwise from east.

## World layers

| layer | dtype | unit / meaning |
|---|---|---|
{layers}

## Motion columns

| column | unit / meaning |
|---|---|
{columns}
"""
    path = truth_dir / README
    path.write_text(text, encoding="utf-8")
    return path


def write_site_truth(truth_dir: Path | str, session: str, world: World, truth_motion: TrueMotion,
                     extra: dict[str, Any] | None = None, *, origin: Any = None,
                     overwrite: bool = False) -> Path:
    """Write ``truth_dir/<session>/`` (world, motion, truth.yaml) all or nothing.

    ``origin`` is the WGS84 origin of the site's ENU frame (as the recorder's ``/emlid/fix``
    used it); ``extra`` holds further truth items, stored under their own keys in truth.yaml.
    """
    if not session or session.startswith(".") or Path(session).name != session:
        raise TruthError(f"session must be a plain folder name, got {session!r}")
    truth_dir = Path(truth_dir)
    folder = truth_dir / session
    extra = dict(extra or {})
    clash = sorted(set(extra) & set(RESERVED_KEYS))
    if clash:
        raise TruthError(f"truth items {clash} for {session} use reserved keys {RESERVED_KEYS}")
    if folder.exists() and not overwrite:
        raise TruthError(f"{folder} exists already (overwrite=True replaces it)")
    t = np.asarray(truth_motion.t, dtype=np.float64)
    doc: dict[str, Any] = {
        "session": session,
        "site": world.site,
        "enu_origin": _origin(origin),
        "world": {"path": WORLD_DIR, "resolution_m": float(world.resolution_m),
                  "origin_xy_m": [float(v) for v in world.origin_xy_m],
                  "shape": [int(v) for v in world.shape],
                  "extent_m": [float(v) for v in world.extent_m], "seed": int(world.seed)},
        "motion": {"path": MOTION_FILE, "rows": len(t), "columns": MOTION_COLUMNS},
        "clock": {"time_base": "robot clock: float64 s since the Unix epoch = bag header stamps",
                  "motion_start_s": float(t[0]) if len(t) else None,
                  "motion_end_s": float(t[-1]) if len(t) else None,
                  "motion_rate_hz": (round((len(t) - 1) / float(t[-1] - t[0]), 6)
                                     if len(t) > 1 else None)},
    }
    doc.update({key: _plain(value, key) for key, value in extra.items()})
    table = pd.DataFrame({f.name: getattr(truth_motion, f.name)
                          for f in dataclasses.fields(truth_motion)})
    try:
        with staged_folder(folder) as scratch:
            world.save(scratch / WORLD_DIR)
            table.to_parquet(scratch / MOTION_FILE, index=False)
            _dump_yaml(scratch / TRUTH_YAML, doc)
    except TruthError:
        raise
    except Exception as err:
        raise TruthError(f"writing sim truth {folder} failed: {err}") from err
    return folder


def _session_dir(truth_dir: Path | str, session: str) -> Path:
    folder = Path(truth_dir) / session
    if not (folder / TRUTH_YAML).is_file():
        raise TruthError(f"no sim truth for session {session!r} in {truth_dir} "
                         f"(sessions there: {list_truth_sessions(truth_dir)})")
    return folder


def list_truth_sessions(truth_dir: Path | str) -> list[str]:
    """Sessions with a complete truth folder, sorted."""
    truth_dir = Path(truth_dir)
    if not truth_dir.is_dir():
        return []
    return sorted(p.name for p in truth_dir.iterdir()
                  if not p.name.startswith(".") and (p / TRUTH_YAML).is_file())


def read_truth(truth_dir: Path | str, session: str) -> dict[str, Any]:
    """The session's truth.yaml as a mapping."""
    path = _session_dir(truth_dir, session) / TRUTH_YAML
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise TruthError(f"{path} is not valid YAML: {err}") from err
    if not isinstance(doc, dict):
        raise TruthError(f"{path} does not hold a mapping")
    return doc


def read_motion(truth_dir: Path | str, session: str) -> TrueMotion:
    """The session's true motion, as written."""
    path = _session_dir(truth_dir, session) / MOTION_FILE
    table = pd.read_parquet(path)
    names = [f.name for f in dataclasses.fields(TrueMotion)]
    missing = [n for n in names if n not in table.columns]
    if missing:
        raise TruthError(f"{path} lacks columns {missing}")
    columns = {n: table[n].to_numpy(dtype=object if n == "segment" else None) for n in names}
    return TrueMotion(**columns)


def read_world(truth_dir: Path | str, session: str) -> World:
    """The session's world (``World.load``)."""
    return World.load(_session_dir(truth_dir, session) / WORLD_DIR)


def add_truth_items(truth_dir: Path | str, session: str, items: dict[str, Any], *,
                    replace: bool = False) -> dict[str, Any]:
    """Add items (e.g. ``drone_clock_offset_s``) to a session's truth.yaml; returns the whole.

    An existing key is an error unless ``replace``; the keys write_site_truth owns never change.
    """
    clash = sorted(set(items) & set(RESERVED_KEYS))
    if clash:
        raise TruthError(f"truth items {clash} for {session} use reserved keys {RESERVED_KEYS}")
    doc = read_truth(truth_dir, session)
    present = sorted(set(items) & set(doc))
    if present and not replace:
        raise TruthError(f"truth for {session} already holds {present} (replace=True overwrites)")
    doc.update({key: _plain(value, key) for key, value in items.items()})
    _dump_yaml(_session_dir(truth_dir, session) / TRUTH_YAML, doc)
    return doc
