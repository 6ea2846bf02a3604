"""From the deserialised messages of one role to its tidy table (the ingest stage's inner loop).

A :class:`RoleCollector` takes a topic's messages in receive order, pulling only the mapped
fields out of each (``operator.attrgetter`` on the dotted paths of
:mod:`uavterrain.ingest.topicmap`), and then builds the role's table: header stamps sorted (a small
step back is sorted and counted, a larger one is an error), duplicate stamps dropped (the first
received is kept), units and conventions applied (discharge-positive current, yaw from the
quaternion, NavSatFix -> local ENU).

Every table starts with ``t`` (header stamp, float64 s, robot clock) and ``t_receive`` (the bag's
receive time, s). Errors are :class:`RoleTableError`, carrying the stamp they concern; the caller
adds the session and topic.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from numbers import Real
from operator import attrgetter
from typing import Any

import numpy as np
import pandas as pd

from uavterrain.core.geodesy import EnuFrame, GeodesyError, GeodeticPoint
from uavterrain.ingest.errors import IngestError
from uavterrain.ingest.frames import inspect_frame
from uavterrain.ingest.report import (
    MAX_LISTED_STAMPS,
    TopicReport,
    ns_to_s,
    order_stamps,
    topic_report,
)
from uavterrain.ingest.sessions import NS_PER_S
from uavterrain.ingest.topicmap import IMAGE_TYPES, RECEIVE_STAMP, RoleMap

#: covariance length -> indices of the position variances (row-major 6x6 pose, 3x3 ENU)
_VARIANCE_INDEX = {36: (0, 7, 14), 9: (0, 4, 8)}
#: value columns per role, after ``t`` and ``t_receive``
IMU_COLUMNS = ("ax", "ay", "az", "wx", "wy", "wz")
QUATERNION_COLUMNS = ("qx", "qy", "qz", "qw")


class RoleTableError(IngestError, ValueError):
    """A message lacks a mapped field, holds a non-number there, or stamps step back too far."""

    def __init__(self, message: str, stamp_ns: int | None = None) -> None:
        super().__init__(message)
        self.stamp_ns = stamp_ns


def _fields_of(message: Any) -> list[str]:
    if not dataclasses.is_dataclass(message):
        return []
    return [f.name for f in dataclasses.fields(message)]  # constants are ClassVars: not listed


def _missing_path(message: Any, path: str) -> str:
    """Describe where ``path`` stops resolving on ``message``."""
    node = message
    for depth, part in enumerate(path.split(".")):
        if not hasattr(node, part):
            done = ".".join(path.split(".")[:depth]) or type(message).__name__
            return f"{done!r} has no field {part!r} (it has {_fields_of(node)})"
        node = getattr(node, part)
    return "resolves"


def _getter(message: Any, msgtype: str, paths: Sequence[str]) -> Callable[[Any], tuple]:
    """A function returning the values at ``paths``; checked once on the first message."""
    for path in paths:
        try:
            attrgetter(path)(message)
        except AttributeError as err:
            raise RoleTableError(f"field {path!r} is not in {msgtype}: "
                             f"{_missing_path(message, path)}") from err
    if not paths:
        return lambda m: ()
    get = attrgetter(*paths)
    return (lambda m: (get(m),)) if len(paths) == 1 else get


def _check_numbers(values: tuple, paths: Sequence[str], msgtype: str) -> None:
    for path, value in zip(paths, values):
        if not isinstance(value, (Real, np.number)):
            raise RoleTableError(f"field {path!r} of {msgtype} is a {type(value).__name__}, "
                             "not a number")


class RoleCollector:
    """Collects one role's messages in receive order; :meth:`finish` builds its table."""

    def __init__(self, role: RoleMap, msgtype: str, *, gap_factor: float,
                 backwards_tolerance_s: float) -> None:
        self.role = role
        self.msgtype = msgtype
        self.gap_factor = gap_factor
        self.tolerance_ns = int(round(backwards_tolerance_s * NS_PER_S))
        self.stamp_ns: list[int] = []
        self.receive_ns: list[int] = []
        self.rows: list[Any] = []
        self._stamp: Callable[[Any], Any] | None = None
        self._row: Callable[[Any], Any] | None = None
        #: the first message's header.frame_id ("" without a header): where the IMU's mount is
        self.frame_id = ""

    # -- per message ---------------------------------------------------------------------------
    def _first(self, message: Any) -> None:
        role = self.role
        self.frame_id = str(getattr(getattr(message, "header", None), "frame_id", "") or "")
        if role.stamp != RECEIVE_STAMP:
            stamp_path = role.stamp
            try:
                stamp = attrgetter(stamp_path)(message)
                stamp.sec, stamp.nanosec  # noqa: B018 - a builtin Time, checked once
            except AttributeError as err:
                raise RoleTableError(f"stamp {stamp_path!r} of {self.msgtype} is not a "
                                 f"builtin Time: {_missing_path(message, stamp_path)}; map "
                                 f"'stamp: {RECEIVE_STAMP}' for header-less messages") from err
            self._stamp = attrgetter(stamp_path)
        self._row = self._row_function(message)

    def _row_function(self, message: Any) -> Callable[[Any], Any]:
        role, name = self.role, self.role.role
        if name == "ground_camera":
            kind = IMAGE_TYPES[self.msgtype]
            return lambda m: inspect_frame(m, kind)
        if name == "camera_info":
            # ROS 2 spells the matrices k, d, p; ROS 1 K, D, P
            matrices = ("k", "d", "p") if hasattr(message, "k") else ("K", "D", "P")
            get = _getter(message, self.msgtype, ("width", "height", "distortion_model",
                                                  *matrices))
            return lambda m: tuple(get(m))
        keys = {"imu": ("accel", "gyro", "orientation"), "battery": ("voltage", "current"),
                "wheel_odom": ("v", "omega", "position", "orientation"),
                "rtk": ("position", "geodetic")}[name]
        paths = role.paths(*keys)
        get = _getter(message, self.msgtype, paths)
        _check_numbers(get(message), paths, self.msgtype)
        if name != "rtk" or "covariance" not in role.fields:
            return get
        cov_path = role.fields["covariance"][0]
        cov = _getter(message, self.msgtype, (cov_path,))
        size = len(cov(message)[0])
        if size not in _VARIANCE_INDEX:
            raise RoleTableError(f"covariance {cov_path!r} of {self.msgtype} has {size} values; "
                             "expected 36 (pose 6x6) or 9 (ENU 3x3)")
        i, j, k = _VARIANCE_INDEX[size]

        def row(m: Any) -> tuple:
            c = cov(m)[0]
            return (*get(m), c[i], c[j], c[k])
        return row

    def add(self, receive_ns: int, message: Any) -> None:
        if self._row is None:
            self._first(message)
        if self._stamp is None:
            stamp_ns = receive_ns
        else:
            stamp = self._stamp(message)
            stamp_ns = stamp.sec * NS_PER_S + stamp.nanosec
            if stamp_ns <= 0:
                raise RoleTableError("header stamp is zero: the driver does not set it (map "
                                 f"'stamp: {RECEIVE_STAMP}' to use the receive time)",
                                 receive_ns)
        self.stamp_ns.append(stamp_ns)
        self.receive_ns.append(receive_ns)
        self.rows.append(self._row(message))  # type: ignore[misc]

    def __len__(self) -> int:
        return len(self.stamp_ns)

    # -- table -----------------------------------------------------------------------------------
    def finish(self, *, session: str, enu_origin: GeodeticPoint | None = None
               ) -> tuple[pd.DataFrame, TopicReport, GeodeticPoint | None]:
        """The role's table, its report, and (rtk from NavSatFix) the ENU origin used."""
        stamps = np.asarray(self.stamp_ns, dtype=np.int64)
        order = order_stamps(stamps)
        if order.largest_backstep_ns > self.tolerance_ns:
            raise RoleTableError(f"header stamps go back "
                                 f"{order.largest_backstep_ns / NS_PER_S:.6f} s "
                                 f"(tolerance {self.tolerance_ns / NS_PER_S} s)",
                                 order.backstep_at_ns)
        index = order.order[order.keep]
        stamp_ns = stamps[index]
        receive_ns = np.asarray(self.receive_ns, dtype=np.int64)[index]
        rows = [self.rows[i] for i in index]
        head = pd.DataFrame({"t": ns_to_s(stamp_ns), "t_receive": ns_to_s(receive_ns)})
        origin = None
        name = self.role.role
        if name == "ground_camera":
            table = _frames_table(session, self.role.topic, stamp_ns, receive_ns, head, rows)
            value_columns: Sequence[str] = ()
        elif name == "camera_info":
            table, value_columns = _camera_info_table(head, rows), ()
        else:
            values = np.asarray(rows, dtype=np.float64).reshape(len(rows), -1)
            if name == "rtk":
                table, origin = _rtk_table(head, values, self.role, enu_origin)
                value_columns = ("x", "y", "z")
            else:
                table, value_columns = {"imu": _imu_table, "battery": _battery_table,
                                        "wheel_odom": _wheel_table}[name](head, values, self.role)
        nan_rows = int(table[list(value_columns)].isna().any(axis=1).sum()) if value_columns else 0
        report = topic_report(name, self.role.topic, self.msgtype, stamp_ns, receive_ns, order,
                              nan_rows=nan_rows, gap_factor=self.gap_factor)
        if name == "ground_camera":
            bad = ~table["ok"].to_numpy()
            report.corrupt_frames = int(bad.sum())
            report.corrupt_stamps_ns = table.loc[bad, "stamp_ns"].astype(int).tolist()[
                :MAX_LISTED_STAMPS]
            report.corrupt_reasons = sorted({rows[i].reason for i in np.flatnonzero(bad)})
        return table, report, origin


def _imu_table(head: pd.DataFrame, values: np.ndarray,
               role: RoleMap) -> tuple[pd.DataFrame, Sequence[str]]:
    columns = IMU_COLUMNS + (QUATERNION_COLUMNS if "orientation" in role.fields else ())
    table = head.assign(**{c: values[:, i] for i, c in enumerate(columns)})
    return table, columns


def _battery_table(head: pd.DataFrame, values: np.ndarray,
                   role: RoleMap) -> tuple[pd.DataFrame, Sequence[str]]:
    voltage, current = values[:, 0], role.current_sign * values[:, 1]  # type: ignore[operator]
    table = head.assign(voltage_v=voltage, current_a=current, power_w=voltage * current)
    return table, ("voltage_v", "current_a")


def yaw_from_quaternion(q_xyzw: np.ndarray) -> np.ndarray:
    """Yaw (rad, counter-clockwise about z) of ``(N, 4)`` quaternions, ZYX convention.

    >>> float(yaw_from_quaternion(np.array([[0, 0, np.sin(0.5), np.cos(0.5)]]))[0])
    1.0
    """
    x, y, z, w = np.asarray(q_xyzw, dtype=np.float64).T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wheel_table(head: pd.DataFrame, values: np.ndarray,
                 role: RoleMap) -> tuple[pd.DataFrame, Sequence[str]]:
    n, col = len(values), 2
    nan = np.full(n, np.nan)
    x = y = yaw = nan
    if "position" in role.fields:
        x, y, col = values[:, col], values[:, col + 1], col + 2
    if "orientation" in role.fields:
        yaw = yaw_from_quaternion(values[:, col:col + 4])
    table = head.assign(v=values[:, 0], omega=values[:, 1], x=x, y=y, yaw=yaw)
    return table, ("v", "omega")


def _rtk_table(head: pd.DataFrame, values: np.ndarray, role: RoleMap,
               enu_origin: GeodeticPoint | None) -> tuple[pd.DataFrame, GeodeticPoint | None]:
    position = values[:, :3]
    origin = None
    if "geodetic" in role.fields:
        position, origin = _geodetic_to_enu(values[:, :3], enu_origin)
    if values.shape[1] >= 6:
        variance = values[:, 3:6]
        sigma = np.sqrt(np.where(variance > 0, variance, np.nan))  # 0: covariance unknown
    else:
        sigma = np.full((len(values), 3), np.nan)
    table = head.assign(x=position[:, 0], y=position[:, 1], z=position[:, 2],
                        sigma_x=sigma[:, 0], sigma_y=sigma[:, 1], sigma_z=sigma[:, 2])
    return table, origin


def _geodetic_to_enu(lla: np.ndarray, origin: GeodeticPoint | None
                     ) -> tuple[np.ndarray, GeodeticPoint | None]:
    """(N, 3) lat deg, lon deg, alt m -> ENU m about ``origin`` (default: the first valid fix)."""
    valid = np.isfinite(lla).all(axis=1) & (np.abs(lla[:, 0]) <= 90.0)
    enu = np.full(lla.shape, np.nan)
    if not valid.any():
        return enu, origin
    if origin is None:
        first = lla[np.flatnonzero(valid)[0]]
        origin = GeodeticPoint(float(first[0]), float(first[1]), float(first[2]))
    try:
        enu[valid] = EnuFrame(origin).from_geodetic(lla[valid, 0], lla[valid, 1], lla[valid, 2])
    except GeodesyError as err:
        raise RoleTableError(f"cannot convert the fixes to ENU: {err}") from err
    return enu, origin


def _frames_table(session: str, topic: str, stamp_ns: np.ndarray, receive_ns: np.ndarray,
                  head: pd.DataFrame, infos: list[Any]) -> pd.DataFrame:
    return pd.DataFrame({
        "session": pd.Series([session] * len(infos), dtype="string"),
        "topic": pd.Series([topic] * len(infos), dtype="string"),
        "stamp_ns": stamp_ns, "receive_ns": receive_ns,
        "t": head["t"], "t_receive": head["t_receive"],
        "width": np.array([f.width for f in infos], dtype=np.int32),
        "height": np.array([f.height for f in infos], dtype=np.int32),
        "format": pd.Series([f.format for f in infos], dtype="string"),
        "ok": np.array([f.ok for f in infos], dtype=bool),
    })


def _camera_info_table(head: pd.DataFrame, rows: list[tuple]) -> pd.DataFrame:
    k = np.array([np.asarray(r[3], dtype=np.float64) for r in rows]).reshape(len(rows), 9)
    return head.assign(
        width=np.array([r[0] for r in rows], dtype=np.int32),
        height=np.array([r[1] for r in rows], dtype=np.int32),
        distortion_model=pd.Series([str(r[2]) for r in rows], dtype="string"),
        fx=k[:, 0], fy=k[:, 4], cx=k[:, 2], cy=k[:, 5],
        k=[row.tolist() for row in k],
        d=[np.asarray(r[4], dtype=np.float64).tolist() for r in rows],
        p=[np.asarray(r[5], dtype=np.float64).tolist() for r in rows])
