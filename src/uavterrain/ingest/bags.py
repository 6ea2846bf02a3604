"""Reading a campaign's raw robot recordings into tidy tables: the ``ingest`` stage.

A session is a folder under ``data/raw/`` holding ``session.yaml`` and ``bag/`` (a ROS 2 bag
folder, or ROS 1 ``.bag`` files; see :mod:`uavterrain.ingest.sessions`). :func:`ingest_sessions`
finds them, reads each bag once through rosbags' ``AnyReader`` (types from the bag's own
definitions, else ROS 2 Humble / ROS 1 Noetic), pulls the quantities that the topic map of
``params.yaml`` names out of the messages (:mod:`uavterrain.ingest.topicmap`,
:mod:`uavterrain.ingest.role_tables`), and writes to ``data/interim/<session>/`` (``t``: header
stamp, float64 s; ``t_receive``: receive time, s)::

    imu.parquet            t, t_receive, ax..az (m/s^2, with gravity), wx..wz (rad/s), qx..qw
    battery.parquet        t, t_receive, voltage_v, current_a (discharge positive), power_w
    wheel_odom.parquet     t, t_receive, v (m/s), omega (rad/s), x, y (m, odom), yaw (rad)
    rtk.parquet            t, t_receive, x, y, z (m, local ENU), sigma_x, sigma_y, sigma_z (m)
    camera_info.parquet    t, t_receive, width, height, distortion_model, fx, fy, cx, cy, k, d, p
    camera_frames.parquet  session, topic, stamp_ns, receive_ns, t, t_receive, width, height,
                           format, ok (decodable): the frame index
    ingest_report.json     per topic: counts, rate, gaps, disorder, duplicates, NaNs, corrupt frames

Each session's folder is written as a hidden sibling and renamed into place when complete, so a
session folder that exists is whole. Images stay in the bag: :class:`CameraFrames` (and
:func:`read_camera_frame`, :func:`iter_camera_frames`) decode them by their key (session, topic,
header stamp in ns).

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
from collections.abc import Iterator, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rosbags.highlevel import AnyReader
from tqdm.auto import tqdm

from uavterrain.core import paths
from uavterrain.core.atomic import staged_folder
from uavterrain.ingest.errors import IngestError
from uavterrain.ingest.frames import FrameError, decode_frame
from uavterrain.ingest.motion import motion_sources, track_odometry
from uavterrain.ingest.mount import (
    TF_STATIC_TOPIC,
    MountConfig,
    MountError,
    check_gravity,
    rotate_imu_table,
    rotation_from_rpy_deg,
    rotation_from_tf,
    rpy_deg_from_rotation,
)
from uavterrain.ingest.report import SessionReport, TopicReport, combine_reports, write_json_atomic
from uavterrain.ingest.role_tables import RoleCollector, RoleTableError
from uavterrain.ingest.sessions import (
    NS_PER_S,
    SESSION_REQUIRED_KEYS,
    SessionSource,
    discover_sessions,
    find_bag,
    locate_bag,
    open_bag,
    read_session_yaml,
    session_source,
)
from uavterrain.ingest.topicmap import (
    DEFAULT_STAMP,
    IMAGE_TYPES,
    RECEIVE_STAMP,
    TopicMap,
    parse_topic_map,
)

__all__ = ["CameraFrames", "IngestConfig", "IngestError", "SessionSource", "discover_sessions",
           "find_bag", "ingest_session", "ingest_sessions", "iter_camera_frames", "open_bag",
           "read_camera_frame", "read_session", "read_session_yaml", "read_table",
           "session_source", "write_session_tables"]

PROPRIOCEPTION_ROLES = ("imu", "battery", "wheel_odom", "rtk")
#: the one role every session must have; a source of position (rtk or wheel_odom) is the other
REQUIRED_ROLES = ("imu",)
#: role -> table file name (without .parquet)
TABLE_OF_ROLE = {"imu": "imu", "battery": "battery", "wheel_odom": "wheel_odom", "rtk": "rtk",
                 "camera_info": "camera_info", "ground_camera": "camera_frames"}
REPORT_FILE = "ingest_report.json"


@dataclass(frozen=True)
class IngestConfig:
    """The ``ingest`` section of params.yaml (every key required: params.yaml is the one source)."""

    topics: TopicMap
    min_speed_mps: float          # wheel speed a session must exceed somewhere, else "no motion"
    gap_factor: float             # a gap: a stamp interval > gap_factor x the median interval
    backwards_tolerance_s: float  # a header stamp stepping back more than this is an error
    imu: MountConfig              # the IMU's mount in base_link and the gravity check

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> IngestConfig:
        keys = ("topics", "imu", "min_speed_mps", "gap_factor", "backwards_tolerance_s")
        unknown = sorted(set(section) - set(keys))
        missing = [k for k in keys if k not in section]
        if unknown or missing:
            raise IngestError(f"params ingest: unknown keys {unknown}, missing keys {missing}; "
                              f"expected {list(keys)}")
        numbers = {}
        for key, low in (("min_speed_mps", 0.0), ("gap_factor", 1.0),
                         ("backwards_tolerance_s", 0.0)):
            value = section[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < low:
                raise IngestError(f"params ingest.{key}: expected a number >= {low}, "
                                  f"got {value!r}")
            numbers[key] = float(value)
        topics = parse_topic_map(section["topics"], REQUIRED_ROLES)
        if not topics["imu"].required:
            raise IngestError("params ingest.topics.imu: the IMU cannot be optional: every "
                              "label and the attitude come from it")
        if not {"rtk", "wheel_odom"} & set(topics):
            raise IngestError("params ingest.topics: map a source of position: rtk (RTK "
                              "odometry or NavSatFix) or wheel_odom (dead reckoning)")
        if not isinstance(section["imu"], Mapping):
            raise IngestError(f"params ingest.imu: expected a mapping, got {section['imu']!r}")
        return cls(topics, imu=MountConfig.from_params(section["imu"]), **numbers)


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
                listing = ", ".join(f"{t} ({'/'.join(sorted(m))})"
                                    for t, m in sorted(in_bag.items()))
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
        tf_static = [c for c in reader.connections if c.topic == TF_STATIC_TOPIC] \
            if config.imu.mount_rpy_deg is None else []
        unmapped = {c.topic: c.msgtype for c in reader.connections
                    if c.topic not in mapped_topics and c not in tf_static}
        selected = [c for cs in connections.values() for c in cs] + tf_static
        transforms: list[Any] = []
        connection, receive_ns = None, None
        try:
            for connection, receive_ns, raw in reader.messages(connections=selected):
                message = reader.deserialize(raw, connection.msgtype)
                if connection.topic == TF_STATIC_TOPIC:
                    transforms.extend(message.transforms)
                    continue
                by_connection[id(connection)].add(receive_ns, message)
        except RoleTableError as err:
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
        except RoleTableError as err:
            raise IngestError(str(err), session=name, topic=spec.topic,
                              stamp_ns=err.stamp_ns) from err
        origin = used_origin or origin
        tables[TABLE_OF_ROLE[role]] = table
        reports.append(report)
    mount = _mount_imu(tables, collectors["imu"].frame_id, transforms, source, config)
    try:
        sources = motion_sources(tables, next(iter(topics["rtk"].fields), None)
                                 if "rtk" in tables else None)
    except IngestError as err:
        raise IngestError(str(err), session=name, path=source.bag_paths[0]) from err
    if "wheel_odom" in tables:
        _check_motion(tables["wheel_odom"], name, topics["wheel_odom"].topic,
                      config.min_speed_mps)
    else:
        _check_motion(track_odometry(tables["rtk"], tables["imu"]), name, topics["rtk"].topic,
                      config.min_speed_mps)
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
        tables={k: len(v) for k, v in tables.items()}, imu_mount=mount,
        motion_sources=sources)
    return tables, report


def _mount_imu(tables: dict[str, pd.DataFrame], imu_frame: str, transforms: list[Any],
               source: SessionSource, config: IngestConfig) -> dict[str, Any]:
    """Rotate ``tables["imu"]`` into base_link and check gravity; the report's ``imu_mount``."""
    topic, bag = config.topics["imu"].topic, str(source.bag_paths[0])
    if config.imu.mount_rpy_deg is not None:
        R, origin = rotation_from_rpy_deg(config.imu.mount_rpy_deg), "params"
    else:
        if not imu_frame:
            raise MountError("ingest.imu.mount_rpy_deg is tf_static, but the IMU messages "
                             "carry no header.frame_id", session=source.name, topic=topic)
        try:
            R = rotation_from_tf(transforms, config.imu.base_frame, imu_frame)
        except MountError as err:
            raise MountError(str(err), session=source.name, topic=TF_STATIC_TOPIC,
                             path=bag) from err
        origin = TF_STATIC_TOPIC
    tables["imu"] = rotate_imu_table(tables["imu"], R)
    gravity = check_gravity(tables["imu"], R, config.imu.max_gravity_tilt_deg,
                            session=source.name, topic=topic, bag=bag)
    return {"rpy_deg": [round(v, 6) for v in rpy_deg_from_rotation(R)], "source": origin,
            "frame_id": imu_frame or None,
            "gravity": {"direction": [round(v, 6) for v in gravity.direction],
                        "tilt_deg": round(gravity.tilt_deg, 4), "samples": gravity.samples,
                        "from": gravity.source}}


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
    try:
        with staged_folder(target) as scratch:
            for table_name, table in tables.items():
                table.to_parquet(scratch / f"{table_name}.parquet", index=False)
            write_json_atomic(scratch / REPORT_FILE, report.to_dict())
    except Exception as err:
        raise IngestError(f"writing tables failed: {err}", session=report.session,
                          path=target) from err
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


class CameraFrames:
    """One camera topic of a bag, held open for reading frames by key or in sequence.

    ``bag``: a session folder, a bag path or a :class:`SessionSource`; ``stamp``: the stamp the
    frame index was keyed by (the topic map's, ``header.stamp`` by default). Use as a context
    manager; reading many frames this way opens the bag once::

        with CameraFrames(raw / "quarry", topic) as frames:
            for row in index.itertuples():
                rgb = frames.read(row.stamp_ns, receive_ns=row.receive_ns)
    """

    def __init__(self, bag: Path | str | SessionSource, topic: str, *,
                 stamp: str = DEFAULT_STAMP) -> None:
        self._bag_format, self._bag_paths, self.session = locate_bag(bag)
        self.topic = topic
        self._stamp = None if stamp == RECEIVE_STAMP else attrgetter(stamp)
        self._stack: ExitStack | None = None
        self._reader: AnyReader | None = None
        self._connections: list[Any] = []
        self._kind = ""

    def __enter__(self) -> CameraFrames:
        stack = ExitStack()
        reader = stack.enter_context(open_bag(self._bag_format, self._bag_paths,
                                              session=self.session))
        connections = [c for c in reader.connections if c.topic == self.topic]
        if not connections or connections[0].msgtype not in IMAGE_TYPES:
            stack.close()
            raise IngestError(f"not an image topic of this bag (types: {sorted(IMAGE_TYPES)})",
                              session=self.session, topic=self.topic)
        self._stack, self._reader, self._connections = stack, reader, connections
        self._kind = IMAGE_TYPES[connections[0].msgtype]
        return self

    def __exit__(self, *exc: object) -> None:
        if self._stack is not None:
            self._stack.close()
        self._stack = self._reader = None

    def _messages(self, **window: int) -> Iterator[tuple[int, Any]]:
        if self._reader is None:
            raise IngestError("CameraFrames is not open; use it in a with statement",
                              session=self.session, topic=self.topic)
        reader = self._reader
        for connection, receive_ns, raw in reader.messages(connections=self._connections,
                                                           **window):
            message = reader.deserialize(raw, connection.msgtype)
            if self._stamp is None:
                yield receive_ns, message
            else:
                stamp = self._stamp(message)
                yield stamp.sec * NS_PER_S + stamp.nanosec, message

    def read(self, stamp_ns: int, *, receive_ns: int | None = None) -> np.ndarray:
        """The frame keyed by ``stamp_ns`` as ``(H, W, 3)`` RGB uint8.

        With ``receive_ns`` (the frame index's column) only that receive time is read; without,
        the topic is scanned. A frame that is absent or does not decode is an IngestError.
        """
        window = {} if receive_ns is None else {"start": int(receive_ns),
                                                "stop": int(receive_ns) + 1}
        for key, message in self._messages(**window):
            if key == int(stamp_ns):
                try:
                    return decode_frame(message, self._kind)
                except FrameError as err:
                    raise IngestError(f"frame does not decode: {err}", session=self.session,
                                      topic=self.topic, stamp_ns=int(stamp_ns)) from err
        raise IngestError("no frame with this stamp", session=self.session, topic=self.topic,
                          stamp_ns=int(stamp_ns))

    def frames(self, stamps_ns: Sequence[int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """``(stamp_ns, (H, W, 3) RGB uint8)`` in bag order, in one pass.

        Only the frames keyed by ``stamps_ns`` when given. Frames that do not decode (``ok =
        False`` in the frame index) and repeated stamps are skipped, as the index has them.
        """
        wanted = None if stamps_ns is None else {int(s) for s in stamps_ns}
        seen: set[int] = set()
        for key, message in self._messages():
            if key in seen or (wanted is not None and key not in wanted):
                continue
            seen.add(key)
            try:
                yield key, decode_frame(message, self._kind)
            except FrameError:
                continue
            if wanted is not None and len(seen) == len(wanted):
                return


def iter_camera_frames(bag: Path | str | SessionSource, topic: str,
                       stamps_ns: Sequence[int] | None = None, *,
                       stamp: str = DEFAULT_STAMP) -> Iterator[tuple[int, np.ndarray]]:
    """:meth:`CameraFrames.frames` of a bag opened for this one pass."""
    with CameraFrames(bag, topic, stamp=stamp) as frames:
        yield from frames.frames(stamps_ns)


def read_camera_frame(bag: Path | str | SessionSource, topic: str, stamp_ns: int, *,
                      receive_ns: int | None = None, stamp: str = DEFAULT_STAMP) -> np.ndarray:
    """:meth:`CameraFrames.read` of a bag opened for this one frame (use CameraFrames for many)."""
    with CameraFrames(bag, topic, stamp=stamp) as frames:
        return frames.read(stamp_ns, receive_ns=receive_ns)
