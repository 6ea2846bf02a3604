"""Where a campaign's raw robot recordings are: session folders, their metadata, their bags.

A session is a folder under ``data/raw/`` holding ``session.yaml`` (keys at least ``session``,
``terrain``, ``site``, ``robot``; optionally ``enu_origin``, the WGS84 origin of the site's local
ENU frame) and ``bag/``: a ROS 2 bag folder or ROS 1 ``.bag`` files. ``data/raw/calibration/``
and ``data/raw/campus/`` hold captures of their own, and hidden folders (``.x.partial``, a
recorder still writing) are skipped. Bags open through rosbags' ``AnyReader`` with the types the
bag defines, else those of ROS 2 Humble or ROS 1 Noetic.

This module knows nothing of the simulator: the pipeline knows only ``data/raw/``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from uavterrain.core.geodesy import GeodesyError, GeodeticPoint, as_geodetic_point
from uavterrain.ingest.errors import IngestError

NS_PER_S = 1_000_000_000
SESSION_FILE = "session.yaml"
SESSION_REQUIRED_KEYS = ("session", "terrain", "site", "robot")
#: folders of data/raw that hold captures of their own, not sessions
NON_SESSION_FOLDERS = frozenset({"calibration", "campus"})
#: types for bags that carry no message definitions
DEFAULT_STORES = {"rosbag1": Stores.ROS1_NOETIC, "rosbag2": Stores.ROS2_HUMBLE}



@dataclass(frozen=True)
class SessionSource:
    """A session folder of data/raw, its validated metadata and its bag."""

    name: str
    folder: Path
    meta: dict[str, Any]
    bag_format: str              # rosbag1 | rosbag2
    bag_paths: tuple[Path, ...]  # one rosbag2 folder, or rosbag1 files in order
    enu_origin: GeodeticPoint | None


def read_session_yaml(path: Path) -> dict[str, Any]:
    """Load and validate a ``session.yaml``: a mapping with non-empty session/terrain/site/robot."""
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as err:
        raise IngestError(f"cannot read session metadata: {err}", path=path) from err
    if not isinstance(meta, dict):
        raise IngestError("session metadata must be a mapping", path=path)
    bad = [k for k in SESSION_REQUIRED_KEYS
           if not (isinstance(meta.get(k), str) and meta[k].strip())]
    if bad:
        raise IngestError(f"session metadata lacks keys {bad} (non-empty strings; required: "
                          f"{list(SESSION_REQUIRED_KEYS)})", path=path)
    name = meta["session"]
    if name.startswith(".") or "/" in name or "\\" in name:
        raise IngestError(f"session name {name!r} is not a folder name", path=path)
    return meta


def find_bag(folder: Path, meta: Mapping[str, Any]) -> tuple[str, tuple[Path, ...]]:
    """(format, paths) of a session's bag: ``bag/`` (or session.yaml's ``bag.path``)."""
    folder = Path(folder).resolve()
    bag_meta = meta.get("bag")
    relative = bag_meta.get("path", "bag") if isinstance(bag_meta, dict) else "bag"
    bag = (folder / str(relative)).resolve()
    if folder not in bag.parents:
        raise IngestError(f"bag path {relative!r} leaves the session folder", path=folder)
    if bag.is_file() and bag.suffix == ".bag":
        return "rosbag1", (bag,)
    if (bag / "metadata.yaml").is_file():
        return "rosbag2", (bag,)
    ros1 = tuple(sorted(bag.glob("*.bag"))) if bag.is_dir() else ()
    if ros1:
        return "rosbag1", ros1
    raise IngestError("no bag: expected a ROS 2 bag folder (metadata.yaml) or ROS 1 .bag files",
                      path=bag)


def session_source(folder: Path) -> SessionSource:
    """The :class:`SessionSource` of one session folder."""
    folder = Path(folder).resolve()
    meta = read_session_yaml(folder / SESSION_FILE)
    bag_format, bag_paths = find_bag(folder, meta)
    origin = None
    if meta.get("enu_origin") is not None:
        try:
            o = meta["enu_origin"]
            origin = as_geodetic_point(
                [o.get(k) for k in GeodeticPoint._fields] if isinstance(o, Mapping) else o)
        except GeodesyError as err:
            raise IngestError(f"enu_origin: {err}", path=folder / SESSION_FILE) from err
    return SessionSource(meta["session"], folder, meta, bag_format, bag_paths, origin)


def discover_sessions(raw_dir: Path | str) -> list[SessionSource]:
    """Every session folder under ``raw_dir``, by name; skips hidden, calibration and campus."""
    raw_dir = Path(raw_dir)
    if not raw_dir.is_dir():
        raise IngestError("raw data folder does not exist", path=raw_dir)
    sources = [session_source(f) for f in sorted(raw_dir.iterdir())
               if f.is_dir() and not f.name.startswith(".") and f.name not in NON_SESSION_FOLDERS
               and (f / SESSION_FILE).is_file()]
    names = [s.name for s in sources]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise IngestError(f"several folders declare sessions {repeated}", path=raw_dir)
    return sources


@contextmanager
def open_bag(bag_format: str, bag_paths: Sequence[Path], *,
             session: str | None = None) -> Iterator[AnyReader]:
    """An open ``AnyReader``; a bag that cannot be opened is an :class:`IngestError`."""
    try:
        reader = AnyReader(list(bag_paths),
                           default_typestore=get_typestore(DEFAULT_STORES[bag_format]))
        reader.open()
    except Exception as err:
        raise IngestError(f"cannot read bag: {err}", session=session,
                          path=bag_paths[0]) from err
    try:
        yield reader
    finally:
        reader.close()


def locate_bag(bag: Path | str | SessionSource) -> tuple[str, tuple[Path, ...], str | None]:
    """(format, paths, session or None) of a session folder, a bag path or a source."""
    if isinstance(bag, SessionSource):
        return bag.bag_format, bag.bag_paths, bag.name
    bag = Path(bag)
    if (bag / SESSION_FILE).is_file():
        source = session_source(bag)
        return source.bag_format, source.bag_paths, source.name
    if bag.is_file() and bag.suffix == ".bag":
        return "rosbag1", (bag,), None
    if (bag / "metadata.yaml").is_file():
        return "rosbag2", (bag,), None
    raise IngestError("not a session folder, a ROS 2 bag folder or a ROS 1 .bag file", path=bag)
