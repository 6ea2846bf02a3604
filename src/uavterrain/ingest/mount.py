"""The IMU's mounting on the robot: rotating its table into base_link, and checking gravity.

An IMU bolted to the deck rotated (a Husky's UM7 reading gravity on +y, a board mounted upside
down) reports accelerations and rates in its own axes. Every later stage reads the ``imu`` table
as base_link (REP-103: x forward, y left, z up), so ingest rotates it once, by the mount that
``ingest.imu.mount_rpy_deg`` states or that the bag's ``/tf_static`` holds, and then checks the
result against the one direction every recording knows: gravity, which a robot at rest (or on
average, at low acceleration) measures as +9.81 m/s² along +z. A table whose gravity points more
than ``max_gravity_tilt_deg`` away from +z is refused, with the rotation that would bring it up;
a robot parked on a slope of up to that angle passes.

Conventions. ``R_base_imu`` maps IMU axes into base_link, ``v_base = R_base_imu @ v_imu``; roll,
pitch, yaw are the fixed-axis x-y-z angles of ROS (``R = Rz(yaw) Ry(pitch) Rx(roll)``).
The IMU's own attitude estimate (world <- IMU) becomes world <- base: ``q_wb = q_wi ⊗ q_ib``.

>>> R = rotation_from_rpy_deg((90.0, 0.0, 0.0))   # the IMU's y axis is base_link's z
>>> np.round(R @ [0.0, 9.81, 0.0], 6).tolist()
[0.0, 0.0, 9.81]
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from uavterrain.core.params import read_vector
from uavterrain.ingest.errors import IngestError

STANDARD_GRAVITY_MPS2 = 9.80665
#: samples count as resting when |‖a‖ − g| and ‖ω‖ stay below these
REST_ACCEL_TOLERANCE_MPS2 = 0.3
REST_GYRO_RADPS = 0.05
#: fewer resting samples than this: the whole recording's mean acceleration stands for gravity
MIN_REST_SAMPLES = 20
TF_STATIC_TOPIC = "/tf_static"
FROM_TF = "tf_static"


class MountError(IngestError, ValueError):
    """The IMU mount is malformed, absent from /tf_static, or leaves gravity off +z."""


@dataclass(frozen=True)
class MountConfig:
    """``ingest.imu``: the mount (RPY degrees or ``tf_static``) and the gravity check."""

    mount_rpy_deg: tuple[float, float, float] | None   # None: read /tf_static
    base_frame: str
    max_gravity_tilt_deg: float

    @classmethod
    def from_params(cls, section: Mapping[str, Any]) -> MountConfig:
        keys = ("mount_rpy_deg", "base_frame", "max_gravity_tilt_deg")
        unknown = sorted(set(section) - set(keys))
        missing = [k for k in keys if k not in section]
        if unknown or missing:
            raise MountError(f"params ingest.imu: unknown keys {unknown}, missing keys "
                             f"{missing}; expected {list(keys)}")
        rpy = None if section["mount_rpy_deg"] == FROM_TF else \
            read_vector(section, "mount_rpy_deg", f"ingest.imu (or {FROM_TF!r})", 3, MountError)
        tilt = section["max_gravity_tilt_deg"]
        if isinstance(tilt, bool) or not isinstance(tilt, (int, float)) or not 0 < tilt < 180:
            raise MountError(f"params ingest.imu.max_gravity_tilt_deg: degrees in (0, 180), "
                             f"got {tilt!r}")
        frame = section["base_frame"]
        if not (isinstance(frame, str) and frame.strip()):
            raise MountError(f"params ingest.imu.base_frame: a frame name, got {frame!r}")
        return cls(rpy, frame.strip(), float(tilt))


def rotation_from_rpy_deg(rpy_deg: Sequence[float]) -> np.ndarray:
    """``(3, 3)`` ``R_base_imu`` of fixed-axis roll, pitch, yaw (degrees, ROS order)."""
    return Rotation.from_euler("xyz", np.asarray(rpy_deg, float), degrees=True).as_matrix()


def rpy_deg_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """Fixed-axis roll, pitch, yaw (degrees) of a ``(3, 3)`` rotation."""
    roll, pitch, yaw = Rotation.from_matrix(np.asarray(R, float)).as_euler("xyz", degrees=True)
    return float(roll), float(pitch), float(yaw)


def rotate_imu_table(imu: pd.DataFrame, R_base_imu: np.ndarray) -> pd.DataFrame:
    """The ``imu`` table in base_link: accel and rates rotated, the attitude re-referenced.

    ``imu``: columns ax..az (m/s²), wx..wz (rad/s), optionally qx..qw (world <- IMU).
    The identity returns the table unchanged (same floats).
    """
    R = np.asarray(R_base_imu, float)
    if np.array_equal(R, np.eye(3)):
        return imu
    out = imu.copy()
    for cols in (["ax", "ay", "az"], ["wx", "wy", "wz"]):
        out[cols] = imu[cols].to_numpy(np.float64) @ R.T
    quat = ["qx", "qy", "qz", "qw"]
    if set(quat) <= set(imu.columns):
        q = imu[quat].to_numpy(np.float64)
        finite = np.isfinite(q).all(axis=1) & (np.linalg.norm(q, axis=1) > 0)
        if finite.any():
            q_wb = Rotation.from_quat(q[finite]) * Rotation.from_matrix(R).inv()
            values = np.full_like(q, np.nan)
            values[finite] = q_wb.as_quat()
            out[quat] = values
    return out


@dataclass(frozen=True)
class GravityCheck:
    """Where gravity points in the (rotated) IMU table, and from which samples."""

    direction: tuple[float, float, float]   # unit vector, base_link
    tilt_deg: float                          # angle to +z
    samples: int
    source: str                              # resting | mean

    def fix_rpy_deg(self, R_base_imu: np.ndarray, max_tilt_deg: float
                    ) -> tuple[float, float, float]:
        """The mount that would bring this gravity onto +z (yaw about gravity unseen).

        IMUs are bolted on square to the deck, so the nearest mount in right angles is offered
        when it brings gravity within ``max_tilt_deg``; else the exact rotation.
        """
        R = np.asarray(R_base_imu, float)
        align, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [self.direction])
        exact = align.as_matrix() @ R
        square = 90.0 * np.round(np.asarray(rpy_deg_from_rotation(exact)) / 90.0)
        in_imu = R.T @ np.asarray(self.direction)
        z = (rotation_from_rpy_deg(square) @ in_imu)[2]
        if np.degrees(np.arccos(np.clip(z, -1.0, 1.0))) <= max_tilt_deg:
            return tuple(float(v) + 0.0 for v in square)  # type: ignore[return-value]
        return rpy_deg_from_rotation(exact)


def measure_gravity(imu: pd.DataFrame) -> GravityCheck:
    """Gravity's direction in an ``imu`` table: the median of resting samples' acceleration.

    Resting: |‖a‖ − g| < 0.3 m/s² and ‖ω‖ < 0.05 rad/s. With fewer than 20 such samples the
    mean acceleration of the whole recording stands for it (driving averages out).
    """
    a = imu[["ax", "ay", "az"]].to_numpy(np.float64)
    w = imu[["wx", "wy", "wz"]].to_numpy(np.float64)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(w).all(axis=1)
    if ok.sum() == 0:
        raise MountError("the imu table has no finite acceleration to find gravity in")
    a, w = a[ok], w[ok]
    rest = (np.abs(np.linalg.norm(a, axis=1) - STANDARD_GRAVITY_MPS2) < REST_ACCEL_TOLERANCE_MPS2) \
        & (np.linalg.norm(w, axis=1) < REST_GYRO_RADPS)
    if rest.sum() >= MIN_REST_SAMPLES:
        g, used, source = np.median(a[rest], axis=0), int(rest.sum()), "resting"
    else:
        g, used, source = a.mean(axis=0), len(a), "mean"
    norm = float(np.linalg.norm(g))
    if not norm > 0:
        raise MountError("the imu table's mean acceleration is zero: no gravity to check")
    d = g / norm
    tilt = float(np.degrees(np.arccos(np.clip(d[2], -1.0, 1.0))))
    return GravityCheck((float(d[0]), float(d[1]), float(d[2])), tilt, used, source)


def check_gravity(imu: pd.DataFrame, R_base_imu: np.ndarray, max_tilt_deg: float, *,
                  session: str, topic: str, bag: str) -> GravityCheck:
    """:func:`measure_gravity` of the rotated table; more than ``max_tilt_deg`` off +z raises."""
    check = measure_gravity(imu)
    if check.tilt_deg > max_tilt_deg:
        d = ", ".join(f"{v:+.3f}" for v in check.direction)
        fix = ", ".join(f"{v:.1f}" for v in check.fix_rpy_deg(R_base_imu, max_tilt_deg))
        now = ", ".join(f"{v:.1f}" for v in rpy_deg_from_rotation(R_base_imu))
        raise MountError(
            f"bag {bag}: after the IMU mount [{now}] deg, gravity points along ({d}) in "
            f"base_link, {check.tilt_deg:.1f} deg off +z ({check.source} samples: "
            f"{check.samples}; allowed: ingest.imu.max_gravity_tilt_deg = {max_tilt_deg:g}). "
            f"The IMU is mounted rotated: set ingest.imu.mount_rpy_deg: [{fix}] (that brings "
            f"gravity onto +z; the yaw about gravity cannot be seen from it, so check the "
            f"heading's sign)", session=session, topic=topic)
    return check


def _transform_rotation(transform: Any) -> Rotation:
    q = transform.transform.rotation
    return Rotation.from_quat([q.x, q.y, q.z, q.w])


def rotation_from_tf(transforms: Iterable[Any], base_frame: str, imu_frame: str) -> np.ndarray:
    """``R_base_imu`` by chaining ``geometry_msgs/TransformStamped`` (parent -> child) edges.

    Each edge's rotation maps child axes into the parent's; the chain may run through any
    frames of the tree, in either direction.
    """
    edges: dict[str, list[tuple[str, Rotation]]] = {}
    for tf in transforms:
        parent, child = tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")
        r = _transform_rotation(tf)
        edges.setdefault(parent, []).append((child, r))
        edges.setdefault(child, []).append((parent, r.inv()))
    base, target = base_frame.lstrip("/"), imu_frame.lstrip("/")
    # breadth-first from base_link; R accumulates base <- frame
    reached: dict[str, Rotation] = {base: Rotation.identity()}
    queue = [base]
    while queue:
        frame = queue.pop(0)
        for other, r in edges.get(frame, ()):
            if other not in reached:
                reached[other] = reached[frame] * r
                queue.append(other)
    if target not in reached:
        raise MountError(f"{TF_STATIC_TOPIC} holds no chain from {base!r} to the IMU's frame "
                         f"{target!r} (frames: {sorted(edges)}); state ingest.imu.mount_rpy_deg")
    return reached[target].as_matrix()
