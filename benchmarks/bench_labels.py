"""Benchmark: the three labels for a whole default-size dataset, against a bare Welch loop.

Times :func:`uavterrain.dataset.labels.compute_labels` (every check, all three metrics,
smoothing) on 5 sessions × ~500 POIs, and a bare ``scipy.signal.welch`` call per POI window over
the same IMU samples — the ratio is the overhead (or saving) of the stage's batched computation
over the least one could do for M_z alone. Medians over --repeat runs.

    .venv/bin/python benchmarks/bench_labels.py [--repeat 5] [--source synthetic|data]

``synthetic`` (default) builds 140 s of 100 Hz IMU and 10 Hz battery per session in memory;
``data`` reads ``data/interim`` and ``data/pois.parquet`` (or, without it, POIs every 0.30 m of
the RTK path where wheel odometry says the robot drives straight, as a stand-in).
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from scipy import signal

from uavterrain.core import paths
from uavterrain.core.params import load_params
from uavterrain.dataset.labels import LabelConfig, compute_labels

from timing import median_time

SESSIONS = ("quarry", "trails", "mossy", "gravel", "vegetation")
def synthetic_dataset(rng: np.random.Generator, pois_per_session: int = 500,
                      duration_s: float = 140.0):
    tables, pois = {}, []
    for k, session in enumerate(SESSIONS):
        t0 = 1.6934e9 + 3600.0 * k
        t = t0 + np.arange(int(duration_s * 100)) / 100.0
        imu = pd.DataFrame({"t": t, "az": 9.81 + rng.normal(0, 0.5 + 0.2 * k, len(t)),
                            "wx": rng.normal(0, 0.05, len(t)), "wy": rng.normal(0, 0.05, len(t))})
        tb = t0 + 0.1 + np.arange(int(duration_s * 10) - 1) / 10.0
        battery = pd.DataFrame({"t": tb, "voltage_v": 50.0 + rng.normal(0, 0.1, len(tb)),
                                "current_a": 15.0 + rng.normal(0, 1.0, len(tb))})
        tables[session] = {"imu": imu, "battery": battery}
        tp = t0 + 5.0 + np.arange(pois_per_session) * 0.2
        pois.append(pd.DataFrame({"poi_id": [f"{session}-{i:05d}" for i in range(len(tp))],
                                  "session": session, "terrain": session, "t": tp,
                                  "x": 1.5 * (tp - t0), "y": 0.0, "heading": 0.0}))
    return tables, pd.concat(pois, ignore_index=True)


def rtk_pois(session: str, spacing_m: float = 0.30) -> pd.DataFrame:
    """Stand-in POIs: every ``spacing_m`` along the RTK path, >0.6 s from any non-straight odom."""
    from uavterrain.ingest.bags import read_table

    rtk, wheel = read_table(session, "rtk"), read_table(session, "wheel_odom")
    xy = rtk[["x", "y"]].to_numpy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    t = np.interp(np.arange(spacing_m, s[-1], spacing_m), s, rtk["t"].to_numpy())
    bad = wheel["t"][(wheel["omega"].abs() > 0.05) | (wheel["v"] < 1.2)].to_numpy()
    t = t[np.min(np.abs(t[:, None] - bad[None]), axis=1) > 0.6]
    return pd.DataFrame({"poi_id": [f"{session}-{i:05d}" for i in range(len(t))],
                         "session": session, "terrain": session, "t": t,
                         "x": np.interp(t, rtk["t"], xy[:, 0]),
                         "y": np.interp(t, rtk["t"], xy[:, 1]), "heading": 0.0})


def data_dataset():
    from uavterrain.ingest.bags import read_table

    path = paths.data_dir() / "pois.parquet"
    pois = (pd.read_parquet(path) if path.is_file()
            else pd.concat([rtk_pois(s) for s in SESSIONS], ignore_index=True))
    tables = {s: {"imu": read_table(s, "imu"), "battery": read_table(s, "battery")}
              for s in pois["session"].unique()}
    return tables, pois


def bare_welch_loop(tables, pois: pd.DataFrame, config: LabelConfig) -> None:
    v, half = config.vibration, config.window_s / 2
    for session, group in pois.groupby("session"):
        t, az = tables[session]["imu"]["t"].to_numpy(), tables[session]["imu"]["az"].to_numpy()
        for centre in group["t"].to_numpy():
            lo, hi = np.searchsorted(t, centre - half), np.searchsorted(t, centre + half, "right")
            signal.welch(az[lo:hi], fs=100.0, window=v.window, nperseg=v.nperseg,
                         noverlap=v.noverlap, detrend=v.detrend)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--source", choices=("synthetic", "data"), default="synthetic")
    args = parser.parse_args()
    params = load_params()
    config = LabelConfig.from_params(params["labels"], params["robot"])
    tables, pois = (synthetic_dataset(np.random.default_rng(0)) if args.source == "synthetic"
                    else data_dataset())
    labels_s, _ = median_time(lambda: compute_labels(pois, config, lambda s, n: tables[s][n]),
                           args.repeat)
    welch_s, _ = median_time(lambda: bare_welch_loop(tables, pois, config), args.repeat)
    n = len(pois)
    print(f"{args.source}: {pois['session'].nunique()} sessions, {n} POIs, window "
          f"{config.window_s:.3f} s")
    print(f"compute_labels (3 metrics, checks, smoothing): {labels_s:.3f} s "
          f"({n / labels_s:,.0f} POIs/s)")
    print(f"bare scipy.signal.welch loop (M_z PSD only):   {welch_s:.3f} s "
          f"({n / welch_s:,.0f} POIs/s)")
    print(f"ratio compute_labels / bare loop: {labels_s / welch_s:.3f}")


if __name__ == "__main__":
    main()
