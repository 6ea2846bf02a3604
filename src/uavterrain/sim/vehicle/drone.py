"""The drone: a Mavic 3E-like quadrotor hovering above the robot, and its own clock.

The drone follows the robot with a lag (its position controller tracks a target that the pilot
updates), is pushed around by gusts, wobbles in altitude, and its gimbal holds a nadir view with a
small residual tilt. Its video is stamped in the drone's clock: ``t_robot = t_drone + offset``,
with the offset unknown to the pipeline (it is stored in sim truth only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavterrain.sim.errors import SimError
from uavterrain.sim.records import TrueMotion


class FlightError(SimError, ValueError):
    """A flight cannot be planned (bad parameters, or no robot motion to follow)."""


@dataclass(frozen=True)
class DroneConfig:
    altitude_m: float = 10.0           # above the take-off ground (~ the robot's ground level)
    lag_s: float = 1.5                 # time constant of following the robot
    gust_sigma_m: float = 0.25         # stationary std of the horizontal wind displacement
    gust_tau_s: float = 3.0            # correlation time of the gusts
    altitude_wobble_m: float = 0.15    # std of the barometric altitude hold
    gimbal_tilt_sigma_rad: float = np.deg2rad(0.4)
    yaw_drift_sigma_rad: float = np.deg2rad(1.0)
    lead_s: float = 4.0                # video starts this long before the robot's first stamp

    def __post_init__(self) -> None:
        if not self.altitude_m > 2.0:
            raise FlightError(f"drone altitude_m must be > 2 m, got {self.altitude_m}")
        if not self.lag_s > 0 or not self.gust_tau_s > 0:
            raise FlightError("drone lag_s and gust_tau_s must be > 0")


@dataclass
class DroneTrajectory:
    """Drone camera states at the video frames (robot clock ``t``; drone clock ``t_drone``)."""

    t: np.ndarray              # (N,) s, robot clock
    t_drone: np.ndarray        # (N,) s, drone clock (what the video's timing implies)
    position_m: np.ndarray     # (N, 3) ENU camera centre
    yaw_rad: np.ndarray        # (N,) heading of the image top, ENU CCW from east
    tilt_rad: np.ndarray       # (N, 2) residual gimbal roll/pitch about the image axes
    clock_offset_s: float      # t_robot = t_drone + offset (truth)


def _ou_process(n: int, dt: float, sigma: float, tau: float,
                rng: np.random.Generator) -> np.ndarray:
    """Stationary Ornstein-Uhlenbeck samples (n,) with std ``sigma`` and correlation time
    ``tau``."""
    phi = np.exp(-dt / tau)
    out = np.empty(n)
    out[0] = rng.normal(0.0, sigma)
    shocks = rng.normal(0.0, sigma * np.sqrt(1.0 - phi**2), n)
    for k in range(1, n):
        out[k] = phi * out[k - 1] + shocks[k]
    return out


def fly_drone(truth: TrueMotion, fps: float, config: DroneConfig, rng: np.random.Generator,
              drone_clock_start_s: float) -> DroneTrajectory:
    """Plan the drone's video frames above a robot that follows ``truth``.

    Frames start ``config.lead_s`` before the robot's first stamp and end with it. The drone clock
    reads ``drone_clock_start_s`` at the first frame.
    """
    if not fps > 0:
        raise FlightError(f"drone fps must be > 0, got {fps}")
    if len(truth.t) < 2:
        raise FlightError("the robot's motion has fewer than two samples; nothing to follow")
    dt = 1.0 / fps
    t = np.arange(truth.t[0] - config.lead_s, truth.t[-1], dt)
    n = len(t)
    x = np.interp(t, truth.t, truth.x_m)
    y = np.interp(t, truth.t, truth.y_m)
    ground = np.interp(t, truth.t, truth.z_m)
    # first-order lag of the hover point behind the robot (exact discretisation)
    alpha = 1.0 - np.exp(-dt / config.lag_s)
    hover = np.empty((n, 2))
    hover[0] = x[0], y[0]
    for k in range(1, n):
        hover[k] = hover[k - 1] + alpha * (np.array([x[k], y[k]]) - hover[k - 1])
    gust = np.stack([_ou_process(n, dt, config.gust_sigma_m, config.gust_tau_s, rng)
                     for _ in range(2)], axis=1)
    altitude = config.altitude_m + _ou_process(n, dt, config.altitude_wobble_m, 5.0, rng)
    position = np.column_stack([hover + gust, ground[0] + altitude])
    yaw0 = rng.uniform(-np.pi, np.pi)
    yaw = yaw0 + _ou_process(n, dt, config.yaw_drift_sigma_rad, 20.0, rng)
    tilt = np.stack([_ou_process(n, dt, config.gimbal_tilt_sigma_rad, 1.0, rng)
                     for _ in range(2)], axis=1)
    t_drone = drone_clock_start_s + np.arange(n) * dt
    offset = float(t[0] - drone_clock_start_s)
    return DroneTrajectory(t=t, t_drone=t_drone, position_m=position, yaw_rad=yaw,
                           tilt_rad=tilt, clock_offset_s=offset)
