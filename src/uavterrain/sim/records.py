"""What the simulated sensors measured, as plain arrays, before they become ROS messages.

The vehicle model (``uavterrain.sim.vehicle.warthog`` / ``proprioception``) produces these; the
recorder (``uavterrain.sim.record.bag``) turns them into messages. All times are float64 seconds in
the robot clock (what the header stamps will carry); all frames follow REP 103/105 (see
docs/design.md).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from uavterrain.sim.errors import SimError


class RecordError(SimError, ValueError):
    """Arrays of one series disagree in length, or stamps are not increasing."""


@dataclass
class _Series:
    t: np.ndarray  # (N,) float64 s, robot clock, strictly increasing

    def __post_init__(self) -> None:
        n = len(self.t)
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray) and len(value) != n:
                raise RecordError(f"{type(self).__name__}.{f.name} has {len(value)} rows, "
                                  f"t has {n}")
        if n > 1 and not np.all(np.diff(self.t) > 0):
            raise RecordError(f"{type(self).__name__}.t is not strictly increasing")

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class ImuSeries(_Series):
    """sensor_msgs/Imu in the IMU frame (aligned with base_link)."""

    linear_acceleration: np.ndarray  # (N, 3) m/s^2, specific force: +9.81 on z when level
    angular_velocity: np.ndarray     # (N, 3) rad/s
    orientation_xyzw: np.ndarray     # (N, 4) the sensor's own attitude estimate (with its drift)


@dataclass
class BatterySeries(_Series):
    """sensor_msgs/BatteryState: current is negative while discharging (message convention)."""

    voltage_v: np.ndarray  # (N,)
    current_a: np.ndarray  # (N,)


@dataclass
class OdometrySeries(_Series):
    """nav_msgs/Odometry. ``position``/``orientation`` in the parent frame, twist in the child."""

    position_m: np.ndarray        # (N, 3)
    orientation_xyzw: np.ndarray  # (N, 4)
    linear_velocity: np.ndarray   # (N, 3) m/s in the child (body) frame
    angular_velocity: np.ndarray  # (N, 3) rad/s in the child (body) frame
    position_sigma_m: np.ndarray  # (N,) horizontal 1-sigma per axis (vertical is larger for RTK)


@dataclass
class TrueMotion(_Series):
    """The true state of base_link (simulator truth, never in a bag)."""

    x_m: np.ndarray          # (N,) ENU east
    y_m: np.ndarray          # (N,) ENU north
    z_m: np.ndarray          # (N,) height of base_link (ground level under the robot at rest)
    roll_rad: np.ndarray     # (N,)
    pitch_rad: np.ndarray    # (N,)
    yaw_rad: np.ndarray      # (N,) ENU, counter-clockwise from east
    speed_mps: np.ndarray    # (N,) forward speed
    yaw_rate_radps: np.ndarray  # (N,)
    segment: np.ndarray      # (N,) str: idle | accelerate | straight | brake | turn | correction
    power_w: np.ndarray      # (N,) true electrical power drawn from the battery


@dataclass
class Proprioception:
    """Everything one session's proprioceptive sensors recorded, plus the truth behind it."""

    imu: ImuSeries                 # /mti30/data, 100 Hz
    battery: BatterySeries         # /battery_logs, 10 Hz
    wheel_odometry: OdometrySeries  # /warthog_velocity_controller/odom, 20 Hz (odom -> base_link)
    rtk: OdometrySeries            # /reachrs/tessellate/odom, 5 Hz (local ENU -> base_link xy;
                                   # the antenna is mounted above base_link, no lever arm)
    truth: TrueMotion              # at the IMU rate or finer
