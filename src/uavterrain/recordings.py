"""Reading a campaign's raw robot recordings into tidy tables: the ``ingest`` stage.

A session is a folder under ``data/raw/`` holding ``session.yaml`` and ``bag/`` (a ROS 2 bag
folder, or ROS 1 ``.bag`` files). :func:`ingest_sessions` finds them, reads each bag once through
rosbags' ``AnyReader`` (types from the bag's own definitions, else ROS 2 Humble / ROS 1 Noetic),
pulls the quantities the topic map of ``params.yaml`` names out of the messages
(:mod:`uavterrain.topicmap`, :mod:`uavterrain.role_tables`), and writes per session::

    data/interim/<session>/imu.parquet            t, t_receive, ax..az (m/s^2), wx..wz (rad/s), qx..qw
    data/interim/<session>/battery.parquet        t, t_receive, voltage_v, current_a (discharge > 0), power_w
    data/interim/<session>/wheel_odom.parquet     t, t_receive, v (m/s), omega (rad/s), x, y (m), yaw (rad)
    data/interim/<session>/rtk.parquet            t, t_receive, x, y, z (m, local ENU), sigma_x..sigma_z (m)
    data/interim/<session>/camera_info.parquet    t, t_receive, width, height, distortion_model, fx..cy, k, d, p
    data/interim/<session>/camera_frames.parquet  session, topic, stamp_ns, receive_ns, t, t_receive,
                                                  width, height, format, ok
    data/interim/<session>/ingest_report.json     per-topic counts, rates, gaps, disorder, NaNs, corrupt frames

Each session's folder is written as a hidden sibling and renamed into place when complete, so a
session folder that exists is whole. Images stay in the bag: :func:`read_camera_frame` and
:func:`iter_camera_frames` decode them by their key (session, topic, header stamp in ns).

Bad input policy. Errors (:class:`IngestError`, naming the session, topic and stamp): a malformed
``session.yaml``; a missing or empty required topic or one of another type than mapped; a bag that
cannot be read; a mapped field absent from the messages; a header stamp that steps back by more
than ``backwards_tolerance_s``; a zero header stamp; no motion (wheel speed never above
``min_speed_mps``). Counted and reported, data kept: stamps stepping back within the tolerance
(sorted), NaN values, gaps, frames that do not decode (``ok = False`` in the frame index).
Counted and dropped: messages repeating an earlier stamp of their topic (the first is kept, so
frame keys are unique).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from tqdm.auto import tqdm

from uavterrain import paths
from uavterrain.camera_frames import FrameError, decode_frame
from uavterrain.geodesy import GeodesyError, GeodeticPoint, as_geodetic_point
from uavterrain.ingest_report import (SessionReport, TopicReport, combine_reports,
                                      write_json_atomic)
from uavterrain.role_tables import RoleCollector, TableError
from uavterrain.topicmap import IMAGE_TYPES, TopicMap, parse_topic_map

NS_PER_S = 1_000_000_000
SESSION_FILE = "session.yaml"
SESSION_REQUIRED_KEYS = ("session", "terrain", "site", "robot")
#: folders of data/raw that hold captures of their own, not sessions
NON_SESSION_FOLDERS = frozenset({"calibration", "campus"})
PROPRIOCEPTION_ROLES = ("imu", "battery", "wheel_odom", "rtk")
#: role -> table file name (without .parquet)
TABLE_OF_ROLE = {"imu": "imu", "battery": "battery", "wheel_odom": "wheel_odom", "rtk": "rtk",
                 "camera_info": "camera_info", "ground_camera": "camera_frames"}
REPORT_FILE = "ingest_report.json"
#: types for bags that carry no message definitions
DEFAULT_STORES = {"rosbag1": Stores.ROS1_NOETIC, "rosbag2": Stores.ROS2_HUMBLE}


class IngestError(RuntimeError):
    """A session cannot be ingested; the message names the session, topic and stamp."""

    def __init__(self, message: str, *, session: str | None = None, topic: str | None = None,
                 stamp_ns: int | None = None, path: Path | str | None = None) -> None:
        self.session, self.topic, self.stamp_ns, self.path = session, topic, stamp_ns, path
        where = [f"session {session}" if session else "", f"topic {topic}" if topic else "",
                 f"t = {stamp_ns // NS_PER_S}.{stamp_ns % NS_PER_S:09d} s"
                 if stamp_ns is not None else "", f"{path}" if path else ""]
        prefix = ", ".join(w for w in where if w)
        super().__init__(f"{prefix}: {message}" if prefix else message)


@dataclass(frozen=True)
class IngestConfig:
    """The ``ingest`` section of params.yaml."""

    topics: TopicMap
    min_speed_mps: float = 0.2
    gap_factor: float = 3.0
    backwards_tolerance_s: float = 0.05

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> IngestConfig:
        known = {"topics", "min_speed_mps", "gap_factor", "backwards_tolerance_s"}
        unknown = sorted(set(section) - known)
        if unknown:
            raise IngestError(f"params ingest: unknown keys {unknown}; known: {sorted(known)}")
        numbers = {}
        for key in ("min_speed_mps", "gap_factor", "backwards_tolerance_s"):
            value = section.get(key, getattr(cls, key))
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
                raise IngestError(f"params ingest.{key}: expected a number >= 0, got {value!r}")
            numbers[key] = float(value)
        if "topics" not in section:
            raise IngestError("params ingest.topics is missing")
        topics = parse_topic_map(section["topics"], PROPRIOCEPTION_ROLES)
        optional = [r for r in PROPRIOCEPTION_ROLES if not topics[r].required]
        if optional:
            raise IngestError(f"params ingest.topics: roles {optional} cannot be optional")
        return cls(topics, **numbers)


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
    relative = meta.get("bag", {}).get("path", "bag") if isinstance(meta.get("bag"), dict) else "bag"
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


def _mapped_connections(reader: AnyReader, source: SessionSource,
                        topics: TopicMap) -> dict[str, list[Any]]:
    """role -> the bag's connections of its topic; checks presence and types."""
    in_bag: dict[str, set[str]] = {}
    for connection in reader.connections:
        in_bag.setdefault(connection.topic, set()).add(connection.msgtype)
    found: dict[str, list[Any]] = {}
    for role, spec in topics.items():
        types = in_bag.get(spec.topic)
        if not types:
            if spec.required:
                listing = ", ".join(f"{t} ({'/'.join(sorted(m))})" for t, m in sorted(in_bag.items()))
                raise IngestError(f"required topic of role {role} is not in the bag; it has: "
                                  f"{listing}", session=source.name, topic=spec.topic)
            continue
        if types != {spec.msgtype}:
            raise IngestError(f"role {role} is mapped as {spec.msgtype}, the bag has "
                              f"{sorted(types)}", session=source.name, topic=spec.topic)
        found[role] = [c for c in reader.connections if c.topic == spec.topic]
    return found


def read_session(source: SessionSource, config: IngestConfig
                 ) -> tuple[dict[str, pd.DataFrame], SessionReport]:
    """Read one session's bag into its tables (not written) and its report."""
    name, topics = source.name, config.topics
    with open_bag(source.bag_format, source.bag_paths, session=name) as reader:
        connections = _mapped_connections(reader, source, topics)
        collectors = {role: RoleCollector(topics[role], topics[role].msgtype,
                                          gap_factor=config.gap_factor,
                                          backwards_tolerance_s=config.backwards_tolerance_s)
                      for role in connections}
        by_connection = {id(c): collectors[role] for role, cs in connections.items() for c in cs}
        mapped_topics = {topics[role].topic for role in connections}
        unmapped = {c.topic: c.msgtype for c in reader.connections if c.topic not in mapped_topics}
        selected = [c for cs in connections.values() for c in cs]
        connection, receive_ns = None, None
        try:
            for connection, receive_ns, raw in reader.messages(connections=selected):
                by_connection[id(connection)].add(receive_ns,
                                                  reader.deserialize(raw, connection.msgtype))
        except TableError as err:
            raise IngestError(str(err), session=name, topic=connection.topic,
                              stamp_ns=err.stamp_ns if err.stamp_ns is not None else receive_ns
                              ) from err
        except Exception as err:
            where = "" if receive_ns is None else f" after receive time {receive_ns} ns"
            raise IngestError(f"bag unreadable{where}: {type(err).__name__}: {err}",
                              session=name, topic=getattr(connection, "topic", None),
                              path=source.bag_paths[0]) from err
    tables: dict[str, pd.DataFrame] = {}
    reports: list[TopicReport] = []
    origin = source.enu_origin
    for role, spec in topics.items():
        collector = collectors.get(role)
        if collector is None or len(collector) == 0:
            if spec.required:
                raise IngestError(f"required topic of role {role} has no messages",
                                  session=name, topic=spec.topic)
            reports.append(TopicReport(role, spec.topic, spec.msgtype, present=False))
            continue
        try:
            table, report, used_origin = collector.finish(session=name, enu_origin=origin)
        except TableError as err:
            raise IngestError(str(err), session=name, topic=spec.topic,
                              stamp_ns=err.stamp_ns) from err
        origin = used_origin or origin
        tables[TABLE_OF_ROLE[role]] = table
        reports.append(report)
    _check_motion(tables["wheel_odom"], name, topics["wheel_odom"].topic, config.min_speed_mps)
    bag_bytes = sum(f.stat().st_size for p in source.bag_paths
                    for f in ([p] if p.is_file() else p.rglob("*")) if f.is_file())
    meta = {k: (v if isinstance(v, (str, int, float, bool)) or v is None else str(v))
            for k, v in source.meta.items() if k in (*SESSION_REQUIRED_KEYS, "date", "notes")}
    report = SessionReport(
        session=name, meta=meta,
        bag=os.path.relpath(source.bag_paths[0], source.folder.parent),
        bag_format=source.bag_format, bag_bytes=bag_bytes,
        enu_origin=None if origin is None else {
            **origin._asdict(),
            "source": "session.yaml" if source.enu_origin is not None else "first fix"},
        topics=reports, unmapped_topics=unmapped,
        tables={k: len(v) for k, v in tables.items()})
    return tables, report


def _check_motion(wheel: pd.DataFrame, session: str, topic: str, min_speed_mps: float) -> None:
    speed = np.abs(wheel["v"].to_numpy())
    fastest = float(np.nanmax(speed)) if np.isfinite(speed).any() else float("nan")
    if not fastest > min_speed_mps:
        raise IngestError(f"no motion: wheel speed never above {min_speed_mps} m/s (max "
                          f"{fastest:.3f} m/s over {wheel['t'].iloc[-1] - wheel['t'].iloc[0]:.1f} s"
                          f" from t = {wheel['t'].iloc[0]:.3f} s)", session=session, topic=topic)


def write_session_tables(interim_dir: Path | str, tables: Mapping[str, pd.DataFrame],
                         report: SessionReport) -> Path:
    """Write ``<interim_dir>/<session>/`` whole: a hidden sibling renamed into place."""
    interim_dir = Path(interim_dir)
    interim_dir.mkdir(parents=True, exist_ok=True)
    target = interim_dir / report.session
    scratch = Path(tempfile.mkdtemp(prefix=f".{report.session}.", suffix=".partial",
                                    dir=interim_dir))
    try:
        for table_name, table in tables.items():
            table.to_parquet(scratch / f"{table_name}.parquet", index=False)
        write_json_atomic(scratch / REPORT_FILE, report.to_dict())
        if target.exists():
            old = scratch.with_name(scratch.name + ".old")
            target.rename(old)
            scratch.rename(target)
            shutil.rmtree(old)
        else:
            scratch.rename(target)
    except BaseException as err:
        shutil.rmtree(scratch, ignore_errors=True)
        if isinstance(err, Exception):
            raise IngestError(f"writing tables failed: {err}", session=report.session,
                              path=target) from err
        raise
    return target


def ingest_session(source: SessionSource, interim_dir: Path | str,
                   config: IngestConfig) -> SessionReport:
    """Read one session and write its tables and report; nothing is written on error."""
    tables, report = read_session(source, config)
    write_session_tables(interim_dir, tables, report)
    return report


def ingest_sessions(params: Mapping[str, Any], *, raw_dir: Path | None = None,
                    interim_dir: Path | None = None, report_path: Path | None = None,
                    progress: bool = True) -> list[SessionReport]:
    """The ingest stage: every session of ``data/raw`` into ``data/interim`` + the metric file.

    ``params`` is the ``ingest`` section. Paths default to the project's; the combined report
    (``results/ingest_report.json``) is written only when every session succeeded.
    """
    config = IngestConfig.from_params(params)
    raw_dir = Path(raw_dir) if raw_dir is not None else paths.raw_dir()
    interim_dir = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"
    report_path = (Path(report_path) if report_path is not None
                   else paths.results_dir() / REPORT_FILE)
    sources = discover_sessions(raw_dir)
    if not sources:
        raise IngestError("no session folders (with session.yaml)", path=raw_dir)
    reports = [ingest_session(s, interim_dir, config)
               for s in tqdm(sources, desc="ingest", unit="session", disable=not progress)]
    write_json_atomic(report_path, combine_reports(reports))
    return reports


def read_table(session: str, table: str, *, interim_dir: Path | None = None) -> pd.DataFrame:
    """One ingested table, e.g. ``read_table("quarry", "imu")``."""
    folder = Path(interim_dir) if interim_dir is not None else paths.data_dir() / "interim"
    path = folder / session / f"{table}.parquet"
    if not path.is_file():
        raise IngestError(f"no table {table!r} (known: {sorted(TABLE_OF_ROLE.values())}); "
                          "run the ingest stage", session=session, path=path)
    return pd.read_parquet(path)


def _bag_of(bag: Path | str | SessionSource) -> tuple[str, tuple[Path, ...], str | None]:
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


def iter_camera_frames(bag: Path | str | SessionSource, topic: str,
                       stamps_ns: Sequence[int] | None = None
                       ) -> Iterator[tuple[int, np.ndarray]]:
    """``(stamp_ns, (H, W, 3) RGB uint8)`` of a camera topic, in bag order, in one pass.

    ``bag``: a session folder, a bag path or a :class:`SessionSource`. Only the frames whose
    header stamps are in ``stamps_ns`` when given; frames that do not decode (``ok = False`` in
    the frame index) and repeated stamps are skipped, as the index has them.
    """
    bag_format, bag_paths, session = _bag_of(bag)
    wanted = None if stamps_ns is None else {int(s) for s in stamps_ns}
    seen: set[int] = set()
    with open_bag(bag_format, bag_paths, session=session) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections or connections[0].msgtype not in IMAGE_TYPES:
            raise IngestError("not an image topic of this bag", session=session, topic=topic)
        kind = IMAGE_TYPES[connections[0].msgtype]
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp
            stamp_ns = stamp.sec * NS_PER_S + stamp.nanosec
            if stamp_ns in seen or (wanted is not None and stamp_ns not in wanted):
                continue
            seen.add(stamp_ns)
            try:
                yield stamp_ns, decode_frame(message, kind)
            except FrameError:
                continue
            if wanted is not None and len(seen) == len(wanted):
                return


def read_camera_frame(bag: Path | str | SessionSource, topic: str, stamp_ns: int, *,
                      receive_ns: int | None = None) -> np.ndarray:
    """The frame keyed by ``(topic, stamp_ns)`` as ``(H, W, 3)`` RGB uint8.

    With ``receive_ns`` (the frame index's column) the bag is read at that one receive time;
    without, the topic is scanned. A frame that is absent or does not decode is an
    :class:`IngestError`.
    """
    bag_format, bag_paths, session = _bag_of(bag)
    with open_bag(bag_format, bag_paths, session=session) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections or connections[0].msgtype not in IMAGE_TYPES:
            raise IngestError("not an image topic of this bag", session=session, topic=topic)
        kind = IMAGE_TYPES[connections[0].msgtype]
        window = {} if receive_ns is None else {"start": int(receive_ns),
                                                "stop": int(receive_ns) + 1}
        for connection, _, raw in reader.messages(connections=connections, **window):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp
            if stamp.sec * NS_PER_S + stamp.nanosec == int(stamp_ns):
                try:
                    return decode_frame(message, kind)
                except FrameError as err:
                    raise IngestError(f"frame does not decode: {err}", session=session,
                                      topic=topic, stamp_ns=int(stamp_ns)) from err
    raise IngestError("no frame with this header stamp", session=session, topic=topic,
                      stamp_ns=int(stamp_ns))
