"""The Warthog: its parameters, vertical dynamics on the wheel surface, and electrical power.

Body model (small angles, rotations about base_link on the ground plane): generalised coordinates
``q = (z, roll, pitch, warp)``. Each side's rocker pivots in pitch at mid-wheelbase; a differential
keeps the body pitch the mean of the two rocker pitches, so the left rocker pitches by
``pitch + warp`` and the right one by ``pitch - warp``; ``|warp|`` is held to the rocker end stops.
The bottom of wheel i (at body offset ``(x_i, y_i)``, side ``s_i = ±1``) sits at

    u_i = z + y_i·roll − x_i·pitch − s_i·x_i·warp      (wheel order LF, LR, RF, RR)

and each tyre is a unilateral spring-damper pressed by the rigid-wheel envelope of the ground
under it. With identical tyres the four modes decouple: heave ``sqrt(4k/M)``, roll
``sqrt(4k·b²/I_xx)``, pitch ``sqrt(4k·a²/I_yy)`` (a, b half wheelbase and half track).

Power follows docs/simulator.md: ``P = P_hotel + (F_x·v + μ_t·M·g·(L/2)·|ω_z|)/η`` with
``F_x = Crr·M·g·cos α + M·g·sin α + M·a_x + F_veg``; the drivetrain does not regenerate, so
the traction term is clipped at zero on descents and while braking.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from uavterrain.sim.errors import SimError
from uavterrain.sim.vehicle.drive import DT_S, PlannedPath
from uavterrain.sim.world.world import World

G_MPS2 = 9.81
WHEELS = ("left_front", "left_rear", "right_front", "right_rear")
#: arc-length step of the wheel-path resampling for the envelope, m
ENVELOPE_STEP_M = 0.01
#: the rigid-wheel envelope is averaged over this many lines across the tyre
TYRE_LINES = 5


class VehicleError(SimError, ValueError):
    """Vehicle parameters or inputs to the dynamics are inconsistent."""


@dataclass(frozen=True)
class Warthog:
    """Clearpath Warthog with payload (docs/simulator.md "Vehicle"). Lengths m, masses kg."""

    mass_kg: float = 350.0
    length_m: float = 1.52
    width_m: float = 1.38
    height_m: float = 0.83
    wheel_diameter_m: float = 0.61
    envelope_radius_m: float = 0.30        # rigid-wheel envelope of the ground
    tyre_width_m: float = 0.25
    wheelbase_m: float = 0.92
    track_m: float = 1.08
    rocker_limit_rad: float = 0.15
    tyre_stiffness_npm: float = 35e3       # N/m per tyre
    tyre_damping_nspm: float = 600.0       # N·s/m per tyre, before the world's damping_scale
    roll_inertia_kgm2: float = 75.0        # about x through base_link
    pitch_inertia_kgm2: float = 90.0       # about y through base_link
    warp_inertia_kgm2: float = 17.0        # both rockers with their wheels, about the pivots
    rocker_stop_nmprad: float = 5e5        # end-stop stiffness beyond ±rocker_limit_rad
    rocker_stop_damping: float = 2e3       # N·m·s/rad in the end stop
    cg_height_m: float = 0.40              # for the load transfer of a_x and a_y
    hotel_power_w: float = 200.0
    drivetrain_efficiency: float = 0.65
    turn_friction_range: tuple[float, float] = (0.3, 0.6)   # μ_t, drawn per session
    battery_voc_v: float = 51.0
    battery_resistance_ohm: float = 0.04
    #: vegetation drag per m² of swept leaf area (frontal width × pushed height × LAD): a
    #: stem-bending part (N/m²) and a part growing with v² (N·s²/m⁴); tall grass with
    #: LAI ≈ 3.5 then costs ≈ 170 N, i.e. ≈ 0.4 kW at 1.5 m/s (docs/simulator.md: 1.4–2.2 kW in all
    #: in tall grass)
    veg_drag_static_npm2: float = 25.0
    veg_drag_quadratic: float = 8.0
    imu_position_m: tuple[float, float, float] = (0.30, 0.0, 0.55)   # in base_link, on the deck

    @property
    def wheel_offsets_m(self) -> np.ndarray:
        """(4, 2) wheel contact offsets (x forward, y left) in base_link, order :data:`WHEELS`."""
        a, b = self.wheelbase_m / 2, self.track_m / 2
        return np.array([[a, b], [-a, b], [a, -b], [-a, -b]])

    @property
    def static_sag_m(self) -> float:
        """Tyre compression at rest on flat ground, Mg/(4k), m."""
        return self.mass_kg * G_MPS2 / (4 * self.tyre_stiffness_npm)

    @property
    def heave_frequency_hz(self) -> float:
        """Undamped natural frequency of body heave on the four tyres, sqrt(4k/M)/(2π), Hz."""
        return float(np.sqrt(4 * self.tyre_stiffness_npm / self.mass_kg) / (2 * np.pi))

    def contact_jacobian(self) -> np.ndarray:
        """(4, 4) map from q = (z, roll, pitch, warp) to the wheel-bottom heights u, m."""
        off = self.wheel_offsets_m
        side = np.array([1.0, 1.0, -1.0, -1.0])
        return np.column_stack([np.ones(4), off[:, 1], -off[:, 0], -side * off[:, 0]])


WARTHOG = Warthog()


@dataclass(frozen=True)
class BodyDynamics:
    """Body state at 1 kHz; ``q[0]`` is the wheel-bottom plane's heave (−sag at rest on z = 0)."""

    q: np.ndarray             # (4, N) z m, roll rad, pitch rad, warp rad
    q_rate: np.ndarray        # (4, N) m/s, rad/s
    tyre_force_n: np.ndarray  # (4, N) vertical tyre loads, order WHEELS


@dataclass(frozen=True)
class VehicleMotion:
    """The vehicle's true motion and power along a planned path, at the path's 1 kHz."""

    z_m: np.ndarray           # (N,) base_link height (ground level at rest), m
    roll_rad: np.ndarray      # (N,)
    pitch_rad: np.ndarray     # (N,) positive nose down (REP 103)
    roll_rate_radps: np.ndarray
    pitch_rate_radps: np.ndarray
    warp_rad: np.ndarray      # (N,) rocker warp
    envelope_m: np.ndarray    # (4, N) rigid-wheel envelope under each wheel
    tyre_force_n: np.ndarray  # (4, N)
    crr: np.ndarray           # (N,) mean rolling resistance of the four contacts
    veg_drag_n: np.ndarray    # (N,)
    power_w: np.ndarray       # (N,) electrical power drawn from the battery
    turn_friction: float      # μ_t of this session


@numba.njit(cache=True)
def _integrate(env, damping, torque_roll, torque_pitch, jac, inertia, k, c, mass, g, dt,
               q0, qd0, stop, k_stop, c_stop):  # pragma: no cover - compiled
    n = env.shape[1]
    q_out = np.empty((4, n))
    qd_out = np.empty((4, n))
    f_out = np.empty((4, n))
    q = q0.copy()
    qd = qd0.copy()
    for step in range(n):
        prev = step - 1 if step > 0 else 0
        gen = np.zeros(4)
        gen[0] = -mass * g
        gen[1] = torque_roll[step]
        gen[2] = torque_pitch[step]
        for w in range(4):
            u = 0.0
            ud = 0.0
            for j in range(4):
                u += jac[w, j] * q[j]
                ud += jac[w, j] * qd[j]
            press = env[w, step] - u
            force = 0.0
            if press > 0.0:
                press_rate = (env[w, step] - env[w, prev]) / dt - ud
                force = k * press + c * damping[w, step] * press_rate
                if force < 0.0:
                    force = 0.0  # a tyre can push, never pull
            f_out[w, step] = force
            for j in range(4):
                gen[j] += jac[w, j] * force
        if q[3] > stop:
            gen[3] -= k_stop * (q[3] - stop) + c_stop * qd[3]
        elif q[3] < -stop:
            gen[3] -= k_stop * (q[3] + stop) + c_stop * qd[3]
        for j in range(4):
            q_out[j, step] = q[j]
            qd_out[j, step] = qd[j]
        # semi-implicit Euler: velocities first, then positions with the new velocities
        for j in range(4):
            qd[j] += dt * gen[j] / inertia[j]
            q[j] += dt * qd[j]
    return q_out, qd_out, f_out


def equilibrium_state(envelope_m: np.ndarray, vehicle: Warthog = WARTHOG) -> np.ndarray:
    """q = (z, roll, pitch, warp) resting statically on four wheel-envelope heights (4,) m."""
    q = np.linalg.solve(vehicle.contact_jacobian(), np.asarray(envelope_m, dtype=np.float64))
    q[0] -= vehicle.static_sag_m
    q[3] = np.clip(q[3], -vehicle.rocker_limit_rad, vehicle.rocker_limit_rad)
    return q


def integrate_body_dynamics(envelope_m: np.ndarray, vehicle: Warthog = WARTHOG, *,
                            damping_scale: np.ndarray | None = None,
                            accel_x_mps2: np.ndarray | None = None,
                            accel_y_mps2: np.ndarray | None = None,
                            initial_q: np.ndarray | None = None,
                            initial_q_rate: np.ndarray | None = None,
                            dt_s: float = DT_S) -> BodyDynamics:
    """Integrate heave, roll, pitch and warp over (4, N) wheel-envelope heights (m).

    ``accel_*`` are the body's planar accelerations (forward, left; m/s²) whose inertia loads the
    tyres through the CG height. The state starts at rest in static equilibrium on the first
    envelope sample unless ``initial_q`` (and ``initial_q_rate``) are given.
    """
    env = np.ascontiguousarray(envelope_m, dtype=np.float64)
    if env.ndim != 2 or env.shape[0] != 4:
        raise VehicleError(f"envelope_m must be (4, N), got {env.shape}")
    n = env.shape[1]
    damping = (np.ones((4, n)) if damping_scale is None
               else np.ascontiguousarray(np.broadcast_to(damping_scale, (4, n)), dtype=np.float64))
    zeros = np.zeros(n)
    ax = zeros if accel_x_mps2 is None else np.asarray(accel_x_mps2, dtype=np.float64)
    ay = zeros if accel_y_mps2 is None else np.asarray(accel_y_mps2, dtype=np.float64)
    if ax.shape != (n,) or ay.shape != (n,):
        raise VehicleError(f"accelerations must be ({n},), got {ax.shape} and {ay.shape}")
    m, h = vehicle.mass_kg, vehicle.cg_height_m
    q0 = (equilibrium_state(env[:, 0], vehicle) if initial_q is None
          else np.asarray(initial_q, dtype=np.float64))
    qd0 = np.zeros(4) if initial_q_rate is None else np.asarray(initial_q_rate, float)
    inertia = np.array([m, vehicle.roll_inertia_kgm2, vehicle.pitch_inertia_kgm2,
                        vehicle.warp_inertia_kgm2])
    # d'Alembert: accelerating forward squats the nose up, turning left rolls the body right-up
    q, qd, force = _integrate(env, damping, m * h * ay, -m * h * ax, vehicle.contact_jacobian(),
                              inertia, vehicle.tyre_stiffness_npm, vehicle.tyre_damping_nspm, m,
                              G_MPS2, dt_s, q0.copy(), qd0.copy(), vehicle.rocker_limit_rad,
                              vehicle.rocker_stop_nmprad, vehicle.rocker_stop_damping)
    return BodyDynamics(q=q, q_rate=qd, tyre_force_n=force)


def wheel_paths_m(path: PlannedPath, vehicle: Warthog = WARTHOG) -> tuple[np.ndarray, np.ndarray]:
    """ENU positions (4, N) x and (4, N) y of the four wheel contacts along ``path``."""
    off = vehicle.wheel_offsets_m
    c, s = np.cos(path.yaw), np.sin(path.yaw)
    x = path.x + off[:, :1] * c - off[:, 1:] * s
    y = path.y + off[:, :1] * s + off[:, 1:] * c
    return x, y


def rigid_wheel_envelope(profile_m: np.ndarray, step_m: float, radius_m: float) -> np.ndarray:
    """Height (m) of the bottom of a rigid wheel of ``radius_m`` rolling over a profile.

    A grey dilation with the circular cap: the wheel rests on the highest point under it.
    """
    tau = np.arange(-int(radius_m / step_m), int(radius_m / step_m) + 1) * step_m
    cap = -(radius_m - np.sqrt(np.maximum(radius_m**2 - tau**2, 0.0)))
    return ndimage.grey_dilation(profile_m, structure=cap, mode="nearest")


def compute_wheel_envelopes(world: World, path: PlannedPath,
                            vehicle: Warthog = WARTHOG) -> np.ndarray:
    """(4, N) rigid-wheel envelope of the wheel surface under each wheel along its own path, m.

    Each wheel's path is resampled by arc length, the surface is averaged across the tyre width
    (across the body's heading), dilated by the wheel's circular profile, and mapped back in time.
    """
    wx, wy = wheel_paths_m(path, vehicle)
    lateral = np.linspace(-vehicle.tyre_width_m / 2, vehicle.tyre_width_m / 2, TYRE_LINES)
    # a round-shouldered tyre carries most of its load at the crown
    crown = np.cos(np.pi * lateral / (vehicle.tyre_width_m * 1.2)) ** 2
    crown /= crown.sum()
    out = np.empty_like(wx)
    for w in range(4):
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(wx[w]), np.diff(wy[w])))])
        moving = np.concatenate([[True], np.diff(arc) > 0])
        grid = np.arange(0.0, arc[-1] + ENVELOPE_STEP_M, ENVELOPE_STEP_M)
        gx = np.interp(grid, arc[moving], wx[w][moving])
        gy = np.interp(grid, arc[moving], wy[w][moving])
        gyaw = np.interp(grid, arc[moving], path.yaw[moving])
        px = gx - np.sin(gyaw) * lateral[:, None]
        py = gy + np.cos(gyaw) * lateral[:, None]
        profile = crown @ world.wheel_surface_at(px, py)
        envelope = rigid_wheel_envelope(profile, ENVELOPE_STEP_M, vehicle.envelope_radius_m)
        out[w] = np.interp(arc, grid, envelope)
    return out


def sample_along(world: World, layer: str, x: np.ndarray, y: np.ndarray,
                 every: int = 10) -> np.ndarray:
    """``world.<layer>`` at (..., N) points, read every ``every`` samples, interpolated between."""
    n = x.shape[-1]
    idx = np.unique(np.concatenate([np.arange(0, n, every), [n - 1]]))
    coarse = world.sample(layer, x[..., idx], y[..., idx])
    flat = coarse.reshape(-1, len(idx))
    return np.stack([np.interp(np.arange(n), idx, row) for row in flat]).reshape(x.shape)


def vegetation_drag_n(canopy_height_m: np.ndarray, leaf_area_density: np.ndarray,
                      speed_mps: np.ndarray, vehicle: Warthog = WARTHOG) -> np.ndarray:
    """Drag (N) of pushing through vegetation; inputs (..., N) sampled across the front edge.

    The body sweeps ``width × min(canopy, body height) × LAD`` m² of leaf area per metre; the
    stems resist mostly by bending (speed-independent once moving) plus a part growing with v².
    """
    swept = np.minimum(canopy_height_m, vehicle.height_m) * leaf_area_density
    swept = vehicle.width_m * (swept.mean(axis=0) if swept.ndim > 1 else swept)
    v = np.abs(speed_mps)
    return swept * (vehicle.veg_drag_static_npm2 * np.tanh(v / 0.05)
                    + vehicle.veg_drag_quadratic * v**2)


def compute_power_w(speed_mps: np.ndarray, yaw_rate_radps: np.ndarray, accel_mps2: np.ndarray,
                    crr: np.ndarray, slope_sin: np.ndarray, veg_drag_n: np.ndarray,
                    turn_friction: float, vehicle: Warthog = WARTHOG) -> np.ndarray:
    """Electrical power (W) drawn from the battery, docs/simulator.md's model (module docstring)."""
    mg = vehicle.mass_kg * G_MPS2
    cos_a = np.sqrt(np.clip(1.0 - slope_sin**2, 0.0, 1.0))
    fx = crr * mg * cos_a + mg * slope_sin + vehicle.mass_kg * accel_mps2 + veg_drag_n
    traction = np.maximum(fx * speed_mps, 0.0)
    turning = turn_friction * mg * (vehicle.wheelbase_m / 2) * np.abs(yaw_rate_radps)
    return vehicle.hotel_power_w + (traction + turning) / vehicle.drivetrain_efficiency


def battery_state(power_w: np.ndarray, vehicle: Warthog = WARTHOG) -> tuple[np.ndarray, np.ndarray]:
    """Terminal voltage (V) and discharge current (A, positive) delivering ``power_w``.

    Solves P = (V_oc − R·I)·I for the smaller root.
    """
    voc, r = vehicle.battery_voc_v, vehicle.battery_resistance_ohm
    disc = voc**2 - 4 * r * np.asarray(power_w, dtype=np.float64)
    if np.any(disc < 0):
        raise VehicleError(f"power {np.max(power_w):.0f} W exceeds what the battery can deliver "
                           f"({voc**2 / (4 * r):.0f} W)")
    current = (voc - np.sqrt(disc)) / (2 * r)
    return voc - r * current, current


def simulate_vehicle(world: World, path: PlannedPath, rng: np.random.Generator,
                     vehicle: Warthog = WARTHOG) -> VehicleMotion:
    """Drive ``vehicle`` along ``path`` in ``world``: vertical dynamics and power at 1 kHz."""
    envelope = compute_wheel_envelopes(world, path, vehicle)
    wx, wy = wheel_paths_m(path, vehicle)
    damping = sample_along(world, "damping_scale", wx, wy)
    lateral_accel = path.speed * path.yaw_rate
    body = integrate_body_dynamics(envelope, vehicle, damping_scale=damping,
                                   accel_x_mps2=path.accel, accel_y_mps2=lateral_accel)
    crr = sample_along(world, "crr", wx, wy).mean(axis=0)
    # vegetation is read across the front edge, where the body meets it
    c, s = np.cos(path.yaw), np.sin(path.yaw)
    across = np.linspace(-vehicle.width_m / 2, vehicle.width_m / 2, 5)[:, None]
    fx_ = path.x + vehicle.length_m / 2 * c - across * s
    fy_ = path.y + vehicle.length_m / 2 * s + across * c
    veg = vegetation_drag_n(sample_along(world, "canopy_height_m", fx_, fy_),
                            sample_along(world, "leaf_area_density", fx_, fy_), path.speed, vehicle)
    # climbing costs the potential energy of the mean wheel plane; half a second of averaging
    # keeps the bounce of rough ground from posing as slope
    slope = ((envelope[0] + envelope[2]) - (envelope[1] + envelope[3])) / (2 * vehicle.wheelbase_m)
    slope = ndimage.uniform_filter1d(slope, size=int(0.5 / DT_S), mode="nearest")
    mu_t = float(rng.uniform(*vehicle.turn_friction_range))
    power = compute_power_w(path.speed, path.yaw_rate, path.accel, crr, slope, veg, mu_t, vehicle)
    return VehicleMotion(
        z_m=body.q[0] + vehicle.static_sag_m, roll_rad=body.q[1], pitch_rad=body.q[2],
        roll_rate_radps=body.q_rate[1], pitch_rate_radps=body.q_rate[2], warp_rad=body.q[3],
        envelope_m=envelope, tyre_force_n=body.tyre_force_n, crr=crr, veg_drag_n=veg,
        power_w=power, turn_friction=mu_t)
