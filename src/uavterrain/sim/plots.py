"""Figures of the simulated campaign: the sites from above and a window of raw signals."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from uavterrain.core.plotting import TERRAIN_COLORS
from uavterrain.sim.record.campaign import SessionRecord
from uavterrain.sim.world.world import World

#: sun direction used for the overview hillshade (ENU, from the south-west, 45° up)
SUN_ENU = np.array([-0.5, -0.5, 0.7071])
SEGMENT_COLORS = {"straight": "#1b6ca8", "correction": "#e7298a", "turn": "#d95f02",
                  "accelerate": "#999999", "brake": "#999999", "idle": "#999999"}


def overview_image(world: World, max_pixels: int = 700) -> np.ndarray:
    """(h, w, 3) sRGB float image of the world from above: albedo (and canopy) × hillshade."""
    step = max(1, int(np.ceil(max(world.shape) / max_pixels)))
    coarse = world.downsampled(step)
    shade = np.clip(coarse.normals() @ SUN_ENU, 0.0, 1.0) * 0.8 + 0.2
    canopy = coarse.canopy_height_m > 0.0
    colour = np.where(canopy[..., None], coarse.canopy_albedo, coarse.albedo)
    linear = np.clip(colour * shade[..., None] * 2.2, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


def _draw_path(ax, record: SessionRecord) -> None:
    truth = record.proprioception.truth
    points = np.column_stack([truth.x_m, truth.y_m])
    # one polyline per run of one segment kind, not one line per sample: a PDF viewer then draws
    # tens of paths rather than tens of thousands (each run ends on the next run's first point)
    kind = np.asarray(truth.segment[:-1])
    starts = np.flatnonzero(np.r_[True, kind[1:] != kind[:-1]])
    ends = np.r_[starts[1:], len(kind)]
    runs = [points[a:b + 1] for a, b in zip(starts, ends)]
    colours = [SEGMENT_COLORS.get(kind[a], "#999999") for a in starts]
    ax.add_collection(LineCollection(runs, colors=colours, linewidths=1.0))


def plot_sites(records: list[SessionRecord], campus: World | None = None) -> Figure:
    """One panel per site: appearance with hillshade, canopy outline, and the driven path."""
    worlds = [(r.site, r.world, r) for r in records]
    if campus is not None:
        worlds.append(("campus", campus, None))
    fig, axes = plt.subplots(2, len(worlds), figsize=(2.0 * len(worlds), 4.6), squeeze=False,
                             layout="constrained")
    for col, (name, world, record) in enumerate(worlds):
        x0, x1, y0, y1 = world.extent_m
        top, bottom = axes[0, col], axes[1, col]
        top.imshow(overview_image(world), origin="lower", extent=(x0, x1, y0, y1))
        if record is not None:
            _draw_path(top, record)
        top.set_title(name, color=TERRAIN_COLORS.get(name, "black"))
        step = max(1, int(np.ceil(max(world.shape) / 400)))
        relief = world.height_m[::step, ::step]
        im = bottom.imshow(relief - np.median(relief), origin="lower", extent=(x0, x1, y0, y1),
                           cmap="terrain")
        canopy = world.canopy_height_m[::step, ::step]
        if canopy.max() > 0:
            bottom.contour(canopy, levels=[0.3], colors="k", linewidths=0.4, origin="lower",
                           extent=(x0, x1, y0, y1))
        bar = fig.colorbar(im, ax=bottom, orientation="horizontal", shrink=0.8, pad=0.02)
        bar.set_label("relief (m)", fontsize=6)
        bar.ax.tick_params(labelsize=6)
        for ax in (top, bottom):
            ax.set_aspect("equal")
            ax.grid(False)
            ax.tick_params(labelsize=6)
    axes[0, 0].set_ylabel("north (m)")
    axes[1, 0].set_ylabel("north (m)")
    handles = [plt.Line2D([], [], color=c, label=s) for s, c in SEGMENT_COLORS.items()
               if s in ("straight", "correction", "turn")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3)
    fig.suptitle("Simulated sites: appearance from above with the driven path (top), "
                 "relief and canopy outline (bottom)", fontsize=8)
    return fig


def straight_window(record: SessionRecord, duration_s: float) -> tuple[float, float]:
    """Start and end (robot clock) of the longest straight stretch, cut to ``duration_s``."""
    truth = record.proprioception.truth
    straight = truth.segment == "straight"
    edges = np.flatnonzero(np.diff(np.r_[0, straight.astype(int), 0]))
    if len(edges) == 0:
        raise ValueError(f"{record.session}: the robot never drove straight")
    starts, stops = edges[::2], edges[1::2] - 1
    longest = int(np.argmax(truth.t[stops] - truth.t[starts]))
    start = float(truth.t[starts[longest]])
    return start, min(start + duration_s, float(truth.t[stops[longest]]))


def plot_signals(records: list[SessionRecord], duration_s: float = 6.0) -> Figure:
    """Raw a_z, roll/pitch-rate norm and battery power I·V over a straight stretch of each site."""
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 4.2), sharex=True)
    for record in records:
        start, stop = straight_window(record, duration_s)
        p = record.proprioception
        colour = TERRAIN_COLORS.get(record.site)
        imu = (p.imu.t >= start) & (p.imu.t <= stop)
        axes[0].plot(p.imu.t[imu] - start, p.imu.linear_acceleration[imu, 2], color=colour,
                     label=record.site, lw=0.7)
        axes[1].plot(p.imu.t[imu] - start, np.hypot(*p.imu.angular_velocity[imu, :2].T),
                     color=colour, lw=0.7)
        bat = (p.battery.t >= start) & (p.battery.t <= stop)
        power = -p.battery.voltage_v[bat] * p.battery.current_a[bat] / 1000.0
        axes[2].plot(p.battery.t[bat] - start, power, color=colour, marker=".", ms=3, lw=0.7)
    axes[0].set_ylabel("$a_z$ (m/s²)")
    axes[1].set_ylabel(r"$\|(\omega_x, \omega_y)\|$ (rad/s)")
    axes[2].set_ylabel("$I_b V_b$ (kW)")
    axes[2].set_xlabel("time into a straight run at 1.5 m/s (s)")
    axes[0].legend(ncol=len(records), loc="upper right")
    fig.suptitle("Raw proprioception as recorded (IMU 100 Hz, battery 10 Hz)", fontsize=8)
    return fig


def read_ground_frame(bag_dir, t_s: float) -> tuple[float, np.ndarray]:
    """The recorded ZED X frame nearest to robot time ``t_s``: (stamp s, (H, W, 3) RGB uint8)."""
    import cv2
    from rosbags.highlevel import AnyReader

    from uavterrain.sim.record.bag import GROUND_IMAGE_TOPIC

    best = None
    with AnyReader([bag_dir]) as reader:
        conns = [c for c in reader.connections if c.topic == GROUND_IMAGE_TOPIC]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if best is None or abs(stamp - t_s) < abs(best[0] - t_s):
                best = (stamp, bytes(msg.data))
    if best is None:
        raise ValueError(f"{bag_dir}: no {GROUND_IMAGE_TOPIC} frames")
    bgr = cv2.imdecode(np.frombuffer(best[1], np.uint8), cv2.IMREAD_COLOR)
    return best[0], cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_video_frame(video, index: int) -> np.ndarray:
    """Frame ``index`` of an MP4 as (H, W, 3) RGB uint8."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    try:
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, bgr = cap.read()
    finally:
        cap.release()
    if not ok:
        raise ValueError(f"{video}: cannot read frame {index}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def plot_two_views(raw_dir, records: list[SessionRecord]) -> Figure:
    """The paper's Fig. 1: the same moment seen from the drone and from the ground camera."""
    fig, axes = plt.subplots(len(records), 2, figsize=(7.0, 2.1 * len(records)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.78, 1.6]}, layout="constrained")
    for row, record in enumerate(records):
        start, stop = straight_window(record, 1e9)
        flight = record.flight
        k = int(np.argmin(np.abs(flight.t - 0.5 * (start + stop))))
        drone = read_video_frame(raw_dir / record.session / "drone" / "video.mp4", k)
        stamp, ground = read_ground_frame(raw_dir / record.session / "bag", float(flight.t[k]))
        axes[row, 0].imshow(drone)
        axes[row, 1].imshow(ground)
        axes[row, 0].set_ylabel(record.site, color=TERRAIN_COLORS.get(record.site, "black"))
        for ax in axes[row]:
            ax.set_xticks([])
            ax.set_yticks([])
            ax.grid(False)
        axes[row, 1].set_title(f"Δt = {1000 * (stamp - flight.t[k]):+.0f} ms", fontsize=6,
                               loc="right")
    axes[0, 0].set_title("drone (nadir, ~10 m)")
    axes[0, 1].set_title("ground camera (0.8 m)")
    return fig


def plot_visibility(curve, nadir: dict[str, float]) -> Figure:
    """Visible-ground fraction against distance for the ground camera, and the nadir view."""
    fig, ax = plt.subplots(figsize=(3.4, 2.4), layout="constrained")
    mid = 0.5 * (curve["distance_lo_m"] + curve["distance_hi_m"])
    ax.plot(mid, curve["visible_fraction"], "o-", color="#d95f02", label="ground camera, measured")
    ax.plot(mid, curve["beer_lambert"], "--", color="#d95f02", label="ground camera, Beer–Lambert")
    ax.axhline(nadir["visible_fraction"], color="#1b6ca8", label="drone nadir, measured")
    ax.axhline(nadir["beer_lambert"], color="#1b6ca8", ls="--", label="drone nadir, Beer–Lambert")
    ax.set_yscale("log")
    ax.set_ylim(1e-4, 1.0)
    ax.set_xlabel("horizontal distance to the ground point (m)")
    ax.set_ylabel("visible bare-ground fraction")
    ax.legend(fontsize=6)
    return fig
