"""The drive of one session: planar kinematics of base_link at 1 kHz.

The robot waits (the drone is already recording), then criss-crosses its site in straight runs at
the commanded speed: accelerate, cruise, brake, pause, spot-turn to a new random heading, pause,
and again, until the requested straight-driving time is done, then waits again. During a run a
supervisor now and then nudges the course: a short yaw-rate doublet that shifts the line sideways
and leaves the heading as it was; those samples are labelled ``correction``, not ``straight``.
The cruise speed wanders by about 1.5 % (hidden from the pipeline, like on a real robot).

Every profile is continuous in speed and yaw rate (ramps, smooth pulses), so the accelerations the
IMU feels have no numerical spikes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import interpolate, ndimage

from uavterrain.sim.config import DriveConfig
from uavterrain.sim.errors import SimError
from uavterrain.sim.world.world import World

RATE_HZ = 1000.0
DT_S = 1.0 / RATE_HZ
SEGMENTS = ("idle", "accelerate", "straight", "brake", "turn", "correction")
IDLE, ACCELERATE, STRAIGHT, BRAKE, TURN, CORRECTION = range(len(SEGMENTS))

#: angular acceleration of spot turns, rad/s^2 (skid-steer motors ramp the yaw rate)
TURN_ACCEL_RADPS2 = 1.5
#: shortest cruise of a run worth driving, s
MIN_CRUISE_S = 2.0
#: runs are planned this far inside the margin, so speed wander and corrections cannot cross it
PLAN_BUFFER_M = 0.4
#: relative standard deviation and correlation time of the hidden cruise-speed wander
SPEED_WANDER_REL = 0.015
SPEED_WANDER_S = 0.7
#: supervisor corrections: yaw-rate amplitude (rad/s) and duration (s) ranges
CORRECTION_RATE_RADPS = (0.15, 0.35)
CORRECTION_DURATION_S = (1.0, 2.0)
#: pauses at rest around each spot turn, s
PAUSE_S = (0.3, 0.8)
CANDIDATE_HEADINGS = 24
MAX_RUN_ATTEMPTS = 60


class DriveError(SimError, ValueError):
    """A drive cannot be planned in this world (site too small for the margin, bad config)."""


@dataclass(frozen=True)
class PlannedPath:
    """Planar motion of base_link sampled at :data:`RATE_HZ` from t = 0."""

    t: np.ndarray         # (N,) s since the start of the session
    x: np.ndarray         # (N,) m, ENU east
    y: np.ndarray         # (N,) m, ENU north
    yaw: np.ndarray       # (N,) rad, ENU counter-clockwise from east, unwrapped
    speed: np.ndarray     # (N,) m/s forward
    yaw_rate: np.ndarray  # (N,) rad/s
    accel: np.ndarray     # (N,) m/s^2 forward, d(speed)/dt
    segment: np.ndarray   # (N,) str, one of SEGMENTS

    @property
    def rate_hz(self) -> float:
        return RATE_HZ

    def __len__(self) -> int:
        return len(self.t)


class _Planner:
    """Appends command pieces (speed, yaw rate, label) and integrates them as it goes."""

    def __init__(self, x: float, y: float, yaw: float) -> None:
        self.state = (x, y, yaw)
        self.pieces: list[tuple[np.ndarray, ...]] = []

    def integrate(self, speed: np.ndarray, yaw_rate: np.ndarray) -> tuple[np.ndarray, ...]:
        """Positions and headings at each sample of a piece starting from the current state."""
        x0, y0, yaw0 = self.state
        yaw = yaw0 + DT_S * np.concatenate([[0.0], np.cumsum(yaw_rate)])
        # midpoint heading over each step keeps arcs of corrections accurate at 1 kHz
        heading = 0.5 * (yaw[:-1] + yaw[1:])
        x = x0 + DT_S * np.concatenate([[0.0], np.cumsum(speed * np.cos(heading))])
        y = y0 + DT_S * np.concatenate([[0.0], np.cumsum(speed * np.sin(heading))])
        return x, y, yaw

    def append(self, speed: np.ndarray, yaw_rate: np.ndarray, code: np.ndarray,
               poses: tuple[np.ndarray, ...] | None = None) -> None:
        x, y, yaw = poses if poses is not None else self.integrate(speed, yaw_rate)
        self.pieces.append((x[:-1], y[:-1], yaw[:-1], speed, yaw_rate, code))
        self.state = (float(x[-1]), float(y[-1]), float(yaw[-1]))

    def rest(self, duration_s: float) -> None:
        n = int(round(duration_s * RATE_HZ))
        if n > 0:
            self.append(np.zeros(n), np.zeros(n), np.full(n, IDLE, np.int8))


def _ray_length_m(x: float, y: float, heading: float, box: tuple[float, ...]) -> float:
    """Distance from (x, y) along ``heading`` to the edge of box (x_min, x_max, y_min, y_max)."""
    x_min, x_max, y_min, y_max = box
    c, s = np.cos(heading), np.sin(heading)
    lengths = []
    if c > 1e-9:
        lengths.append((x_max - x) / c)
    elif c < -1e-9:
        lengths.append((x_min - x) / c)
    if s > 1e-9:
        lengths.append((y_max - y) / s)
    elif s < -1e-9:
        lengths.append((y_min - y) / s)
    return max(0.0, min(lengths))


def _turn_profile(delta_rad: float, rate_radps: float) -> np.ndarray:
    """Trapezoidal yaw-rate profile (rad/s) whose integral is exactly ``delta_rad``."""
    angle = abs(delta_rad)
    if angle < 1e-6:
        return np.zeros(0)
    peak = min(rate_radps, np.sqrt(angle * TURN_ACCEL_RADPS2))
    ramp_s = peak / TURN_ACCEL_RADPS2
    cruise_s = max(0.0, (angle - peak * ramp_s) / peak)
    t = np.arange(int(np.ceil((2 * ramp_s + cruise_s) * RATE_HZ)) + 1) * DT_S
    total = 2 * ramp_s + cruise_s
    profile = np.minimum.reduce([np.full_like(t, peak), t * TURN_ACCEL_RADPS2,
                                 np.maximum(total - t, 0.0) * TURN_ACCEL_RADPS2])
    return np.sign(delta_rad) * profile * angle / (profile.sum() * DT_S)


def _speed_ramp(speed_mps: float, accel_mps2: float) -> np.ndarray:
    n = max(1, int(np.ceil(speed_mps / accel_mps2 * RATE_HZ)))
    return np.minimum(np.arange(1, n + 1) * DT_S * accel_mps2, speed_mps)


def _cruise(duration_s: float, drive: DriveConfig, rng: np.random.Generator,
            corrections: list[tuple[float, float, float]]) -> tuple[np.ndarray, ...]:
    """Speed, yaw rate and labels of the cruise part of one run."""
    n = int(round(duration_s * RATE_HZ))
    t = np.arange(n) * DT_S
    # smooth noise drawn at 20 Hz and splined up: cheap, and its derivative (the IMU's a_x)
    # stays smooth
    coarse_t = np.arange(-2.0, duration_s + 2.0, 0.05)
    coarse = ndimage.gaussian_filter1d(rng.standard_normal(len(coarse_t)), SPEED_WANDER_S / 0.05)
    coarse /= max(float(np.std(coarse)), 1e-12)
    wander = interpolate.CubicSpline(coarse_t, coarse)(t)
    # the wander fades in and out so speed stays continuous with the ramps
    fade = np.clip(np.minimum(t, duration_s - t), 0.0, 1.0)
    speed = drive.speed_mps * (1.0 + SPEED_WANDER_REL * wander * fade)
    yaw_rate = np.zeros(n)
    code = np.full(n, STRAIGHT, np.int8)
    for start_s, length_s, rate in corrections:
        k = (t >= start_s) & (t < start_s + length_s)
        yaw_rate[k] = rate * np.sin(2 * np.pi * (t[k] - start_s) / length_s)
        code[k] = CORRECTION
    return speed, yaw_rate, code


def _draw_pulses(straight_s: float, drive: DriveConfig,
                 rng: np.random.Generator) -> list[tuple[float, float]]:
    """(duration s, signed peak yaw rate rad/s) of the corrections of one run."""
    count = rng.poisson(drive.corrections_per_min * straight_s / 60.0)
    durations = rng.uniform(*CORRECTION_DURATION_S, size=count)
    rates = rng.uniform(*CORRECTION_RATE_RADPS, size=count) * rng.choice([-1.0, 1.0], size=count)
    return [(float(d), float(r)) for d, r in zip(durations, rates)]


def _place_pulses(pulses: list[tuple[float, float]], straight_s: float,
                  rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """(start in the cruise s, duration s, peak rate) with straight driving between them."""
    # cut the straight time at random points (1 s clear of the ramps) and insert a pulse at each
    cuts = np.sort(rng.uniform(1.0, max(1.0, straight_s - 1.0), size=len(pulses)))
    out, elapsed = [], 0.0
    for cut, (length, rate) in zip(cuts, pulses):
        out.append((float(cut) + elapsed, length, rate))
        elapsed += length
    return out


def _choose_start(box: tuple[float, ...], min_run_m: float,
                  rng: np.random.Generator) -> tuple[float, float, float]:
    """A start pose (x m, y m, heading rad) whose first run fits, preferring long chords."""
    n = 256
    xs, ys = rng.uniform(box[0], box[1], n), rng.uniform(box[2], box[3], n)
    headings = rng.uniform(-np.pi, np.pi, n)
    lengths = np.array([_ray_length_m(x, y, h, box) for x, y, h in zip(xs, ys, headings)])
    if not np.any(lengths >= min_run_m):
        # a site barely big enough: only near-diagonal chords fit, so start in a corner
        corner = int(rng.integers(4))
        x = box[1] if corner % 2 else box[0]
        y = box[3] if corner // 2 else box[2]
        return x, y, float(np.arctan2((box[2] + box[3]) - 2 * y, (box[0] + box[1]) - 2 * x))
    weights = np.where(lengths >= min_run_m, lengths, 0.0) ** 2
    pick = rng.choice(n, p=weights / weights.sum())
    return float(xs[pick]), float(ys[pick]), float(headings[pick])


def plan_drive(world: World, drive: DriveConfig, rng: np.random.Generator) -> PlannedPath:
    """Plan one session's drive through ``world`` (see the module docstring).

    Raises :class:`DriveError` when the area inside ``drive.margin_m`` cannot hold a run.
    """
    x_min, x_max, y_min, y_max = world.extent_m
    inner = (x_min + drive.margin_m, x_max - drive.margin_m,
             y_min + drive.margin_m, y_max - drive.margin_m)
    box = (inner[0] + PLAN_BUFFER_M, inner[1] - PLAN_BUFFER_M,
           inner[2] + PLAN_BUFFER_M, inner[3] - PLAN_BUFFER_M)
    ramp = _speed_ramp(drive.speed_mps, drive.accel_mps2)
    ramp_m = float(ramp.sum() * DT_S)
    min_run_m = 2 * ramp_m + MIN_CRUISE_S * drive.speed_mps
    width, height = box[1] - box[0], box[3] - box[2]
    if min(width, height) <= 0 or np.hypot(width, height) < 1.25 * min_run_m:
        raise DriveError(
            f"{world.site}: site extent {tuple(round(v, 2) for v in world.extent_m)} m is too "
            f"small for margin_m={drive.margin_m}: a run needs {min_run_m:.1f} m (ramps at "
            f"accel_mps2={drive.accel_mps2} plus {MIN_CRUISE_S} s at speed_mps={drive.speed_mps})"
        )
    x0, y0, heading = _choose_start(box, min_run_m, rng)
    planner = _Planner(x0, y0, heading)
    remaining_s, first = drive.straight_s, True
    while remaining_s >= DT_S:
        remaining_s -= _plan_run(planner, box, inner, drive, ramp, min_run_m, remaining_s, first,
                                 rng)
        first = False
    planner.rest(drive.idle_end_s)
    # the opening wait is prepended once the first heading is known, so yaw never jumps
    first_pose = (tuple(piece[0] for piece in planner.pieces[0][:3]) if planner.pieces
                  else planner.state)
    n_idle = int(round(drive.idle_start_s * RATE_HZ))
    if n_idle:
        still = (np.zeros(n_idle), np.zeros(n_idle), np.full(n_idle, IDLE, np.int8))
        planner.pieces.insert(0, tuple(np.full(n_idle, v) for v in first_pose) + still)
    if not planner.pieces:
        raise DriveError("the drive is empty: straight_s, idle_start_s and idle_end_s are all 0")
    x, y, yaw, speed, yaw_rate, code = (np.concatenate(parts) for parts in zip(*planner.pieces))
    t = np.arange(len(x)) * DT_S
    accel = np.gradient(speed, DT_S) if len(speed) > 1 else np.zeros_like(speed)
    return PlannedPath(t=t, x=x, y=y, yaw=yaw, speed=speed, yaw_rate=yaw_rate, accel=accel,
                       segment=np.asarray(SEGMENTS)[code])


def _plan_run(planner: _Planner, box: tuple[float, ...], inner: tuple[float, ...],
              drive: DriveConfig, ramp: np.ndarray, min_run_m: float, remaining_s: float,
              first: bool, rng: np.random.Generator) -> float:
    """Turn to a random heading and drive one run; returns the straight time it added, s."""
    x, y, yaw = planner.state
    if first:
        headings = np.array([yaw])
    else:
        headings = rng.uniform(-np.pi, np.pi, CANDIDATE_HEADINGS)
    lengths = np.array([_ray_length_m(x, y, h, box) for h in headings])
    feasible = lengths >= min_run_m
    if not feasible.any():
        # from a corner of a slim site only a narrow fan of headings fits: sweep it finely
        headings = np.linspace(-np.pi, np.pi, 720, endpoint=False) + rng.uniform(0, np.pi / 360)
        lengths = np.array([_ray_length_m(x, y, h, box) for h in headings])
        feasible = lengths >= min_run_m
    if not feasible.any():
        raise DriveError(f"no heading from ({x:.2f}, {y:.2f}) m leaves room for a "
                         f"{min_run_m:.1f} m run inside the margin")
    # long runs are preferred: they cross the site instead of shuffling near one edge
    weights = np.where(feasible, lengths, 0.0) ** 2
    pick = rng.choice(len(headings), p=weights / weights.sum())
    heading, length_m = float(headings[pick]), float(lengths[pick])
    ramp_m = float(ramp.sum() * DT_S)
    available_s = (length_m - 2 * ramp_m) / drive.speed_mps
    straight_s = min(remaining_s, available_s)
    pulses = _draw_pulses(straight_s, drive, rng)
    # corrections take cruise time too: the run must still end inside the margin
    straight_s = min(remaining_s, available_s - sum(p[0] for p in pulses))
    if straight_s < 2.0:
        pulses, straight_s = [], min(remaining_s, available_s)
    if not first:
        planner.rest(rng.uniform(*PAUSE_S))
        delta = float(np.angle(np.exp(1j * (heading - yaw))))
        rate = _turn_profile(delta, drive.turn_rate_radps)
        planner.append(np.zeros(len(rate)), rate, np.full(len(rate), TURN, np.int8))
        planner.rest(rng.uniform(*PAUSE_S))
    corrections = _place_pulses(pulses, straight_s, rng)
    for attempt in range(MAX_RUN_ATTEMPTS):
        cruise_s = straight_s + sum(c[1] for c in corrections)
        speed_c, rate_c, code_c = _cruise(cruise_s, drive, rng, corrections)
        speed = np.concatenate([ramp, speed_c, ramp[::-1][1:], [0.0]])
        yaw_rate = np.concatenate([np.zeros(len(ramp)), rate_c, np.zeros(len(ramp))])
        code = np.concatenate([np.full(len(ramp), ACCELERATE, np.int8), code_c,
                               np.full(len(ramp), BRAKE, np.int8)])
        poses = planner.integrate(speed, yaw_rate)
        if _inside(poses[0], poses[1], inner):
            planner.append(speed, yaw_rate, code, poses)
            return float(np.count_nonzero(code == STRAIGHT) * DT_S)
        # a correction pushed the line over the margin: mirror them, then drop them
        corrections = ([(s, d, -r) for s, d, r in corrections] if attempt == 0 else [])
    raise DriveError(f"run from ({x:.2f}, {y:.2f}) m heading {heading:.2f} rad leaves the margin")


def _inside(x: np.ndarray, y: np.ndarray, box: tuple[float, ...]) -> bool:
    return bool(np.all((x >= box[0]) & (x <= box[1]) & (y >= box[2]) & (y <= box[3])))
