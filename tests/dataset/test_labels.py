"""Terrain labels against analytic signals: integrate_band, energy, rate norms, gaps, smoothing."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from uavterrain.dataset.labels import (
    LABEL_COLUMNS,
    LabelConfig,
    LabelError,
    compute_bumpiness,
    compute_energy,
    compute_labels,
    compute_vibration,
    integrate_band,
    interim_reader,
    label_metrics,
    make_gaussian_kernel,
    median_by_terrain,
    smooth_runs,
    split_runs,
    write_labels,
)

from warthog import ROBOT

REPO = Path(__file__).resolve().parents[2]
#: the section proposed for params.yaml (kept here so the tests do not depend on the file)
PARAMS = {
    "speed_mps": 1.5, "max_gap_factor": 1.5, "omega_aggregation": "mean",
    "vibration": {"band_hz": [1.0, 30.0], "nperseg": 100, "noverlap": 50, "window": "hann",
                  "detrend": "linear", "integration": "trapezoid"},
    "smoothing": {"sigma_poi": 0.5, "truncate": 4.0, "max_step_m": 0.45, "max_step_s": 1.0},
}
CONFIG = LabelConfig.from_params(PARAMS, ROBOT)
T0 = 1_693_400_000.0
HALF = CONFIG.window_s / 2


def with_params(**changes) -> LabelConfig:
    params = copy.deepcopy(PARAMS)
    for dotted, value in changes.items():
        *parents, key = dotted.split("__")
        node = params
        for p in parents:
            node = node[p]
        node[key] = value
    return LabelConfig.from_params(params, ROBOT)


def streams(duration_s: float = 60.0, imu_hz: float = 100.0, az=None, wx=0.0, wy=0.0,
            power_w=800.0, voltage_v: float = 50.0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """IMU and battery tables as ingest writes them, starting at T0 (robot clock)."""
    t = T0 + np.arange(int(duration_s * imu_hz)) / imu_hz
    imu = pd.DataFrame({"t": t, "ax": 0.0, "ay": 0.0,
                        "az": 9.81 if az is None else az(t - T0),
                        "wx": wx, "wy": wy, "wz": 0.0})
    tb = T0 + 0.1 + np.arange(int(duration_s * 10) - 1) / 10.0
    power = np.broadcast_to(power_w(tb - T0) if callable(power_w) else power_w, tb.shape)
    battery = pd.DataFrame({"t": tb, "voltage_v": voltage_v, "current_a": power / voltage_v})
    return imu, battery


def straight_pois(times_s: np.ndarray, session: str = "s1", terrain: str = "trails",
                  speed_mps: float = 1.5) -> pd.DataFrame:
    times_s = np.asarray(times_s, dtype=float)
    return pd.DataFrame({"poi_id": [f"{session}-{i:04d}" for i in range(len(times_s))],
                         "session": session, "terrain": terrain, "t": T0 + times_s,
                         "x": speed_mps * times_s, "y": 0.0, "heading": 0.0})


def reader(tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]]):
    return lambda session, name: tables[session][0 if name == "imu" else 1]


def random_times(rng: np.random.Generator, n: int = 40, lo: float = 2.0, hi: float = 57.0):
    return np.sort(rng.uniform(lo, hi, n))


@pytest.mark.parametrize("f0_hz", [3.0, 10.0, 17.3, 25.0])
@pytest.mark.parametrize("rule", ["trapezoid", "rectangle"])
def test_in_band_sinusoid_gives_analytic_bandpower(f0_hz: float, rule: str) -> None:
    amplitude = 1.5  # m/s²: bandpower A²/2
    imu, _ = streams(az=lambda t: 9.81 + amplitude * np.sin(2 * np.pi * f0_hz * t + 0.4))
    t = T0 + random_times(np.random.default_rng(1))
    config = with_params(vibration__integration=rule).vibration
    b = np.expm1(compute_vibration(imu["t"].to_numpy(), imu["az"].to_numpy(), t - HALF,
                                   t + HALF, config))
    np.testing.assert_allclose(b, amplitude**2 / 2, rtol=0.05)


@pytest.mark.parametrize("f0_hz", [0.25, 40.0, 45.0])
def test_out_of_band_sinusoid_gives_almost_nothing(f0_hz: float) -> None:
    amplitude = 1.5
    imu, _ = streams(az=lambda t: 9.81 + amplitude * np.sin(2 * np.pi * f0_hz * t + 0.4))
    t = T0 + random_times(np.random.default_rng(2))
    b = np.expm1(compute_vibration(imu["t"].to_numpy(), imu["az"].to_numpy(), t - HALF,
                                   t + HALF, CONFIG.vibration))
    assert np.all(b < 0.01 * amplitude**2 / 2)


def test_bandpower_of_flat_psd_is_height_times_width() -> None:
    f = np.linspace(0.0, 50.0, 51)
    psd = np.full((2, len(f)), 0.2)
    for rule, width in (("trapezoid", 29.0), ("rectangle", 30.0)):  # 30 bins centred in band
        np.testing.assert_allclose(integrate_band(f, psd, (1.0, 30.0), rule), 0.2 * width)
    np.testing.assert_allclose(integrate_band(f, psd, (1.5, 29.5), "trapezoid"), 0.2 * 28.0)


@pytest.mark.parametrize("imu_hz", [50.0, 60.0])
def test_band_beyond_nyquist_is_a_clear_error(imu_hz: float) -> None:
    imu, _ = streams(imu_hz=imu_hz)
    t = np.array([T0 + 10.0])
    with pytest.raises(LabelError, match=r"Nyquist frequency .* sampled at"):
        compute_vibration(imu["t"].to_numpy(), imu["az"].to_numpy(), t - HALF, t + HALF,
                          CONFIG.vibration)


def test_window_shorter_than_a_welch_segment_is_a_clear_error() -> None:
    imu, _ = streams()
    t = np.array([T0 + 10.0])
    config = with_params(speed_mps=3.0).vibration  # 0.51 s windows: 50 samples < nperseg
    with pytest.raises(LabelError, match="nperseg"):
        compute_vibration(imu["t"].to_numpy(), imu["az"].to_numpy(), t - 0.25, t + 0.25, config)


def test_constant_power_gives_power_times_window_for_any_placement() -> None:
    _, battery = streams(power_w=812.5)
    t = T0 + 5.0 + np.random.default_rng(3).uniform(0, 0.1, 200)  # every sub-sample phase
    energy = compute_energy(battery["t"].to_numpy(),
                            (battery["current_a"] * battery["voltage_v"]).to_numpy(),
                            t - HALF, t + HALF)
    np.testing.assert_allclose(energy, 812.5 * CONFIG.window_s, rtol=0.01)
    assert np.ptp(energy) < 1e-6 * energy.mean()  # exact, not merely within 1 %


def test_linear_power_ramp_integrates_exactly() -> None:
    _, battery = streams(power_w=lambda t: 400.0 + 25.0 * t)
    t = T0 + np.random.default_rng(4).uniform(3, 50, 50)
    energy = compute_energy(battery["t"].to_numpy(),
                            (battery["current_a"] * battery["voltage_v"]).to_numpy(),
                            t - HALF, t + HALF)
    # rtol: stamps in epoch seconds carry ~1e-7 s of rounding
    np.testing.assert_allclose(energy, (400.0 + 25.0 * (t - T0)) * CONFIG.window_s, rtol=1e-6)


@pytest.mark.parametrize("aggregation", ["mean", "rms"])
def test_constant_roll_pitch_rates_give_their_norm(aggregation: str) -> None:
    imu, _ = streams(wx=0.03, wy=-0.04)
    t = T0 + random_times(np.random.default_rng(5))
    m = compute_bumpiness(imu["t"].to_numpy(), imu["wx"].to_numpy(), imu["wy"].to_numpy(),
                          t - HALF, t + HALF, aggregation)
    np.testing.assert_allclose(m, 0.05, rtol=1e-9)


def test_kernel_is_the_hand_computed_sampled_gaussian() -> None:
    # sigma = 0.5 POI steps: exp(-k²/(2·0.25)) = 1, e^-2, e^-8 at k = 0, 1, 2
    raw = np.array([np.exp(-8), np.exp(-2), 1.0, np.exp(-2), np.exp(-8)])
    np.testing.assert_allclose(make_gaussian_kernel(0.5, 4.0), raw / raw.sum())
    np.testing.assert_allclose(make_gaussian_kernel(0.5, 4.0)[1:4],
                               [0.106450, 0.786570, 0.106450], atol=1e-6)
    assert make_gaussian_kernel(0.0, 4.0).tolist() == [1.0]


def test_smoothing_conserves_a_constant_and_matches_the_kernel_inside_a_run() -> None:
    kernel = make_gaussian_kernel(0.5, 4.0)
    runs = np.repeat([0, 1], [12, 5])
    np.testing.assert_allclose(smooth_runs(np.full(17, 3.7), runs, kernel), 3.7)
    impulse = np.zeros(17)
    impulse[6] = 1.0
    out = smooth_runs(impulse, runs, kernel)
    np.testing.assert_allclose(out[4:9], kernel, rtol=1e-12)
    assert np.all(out[12:] == 0)  # nothing leaks into the next run
    edge = np.zeros(17)
    edge[11] = 1.0  # last POI of run 0: kernel renormalised over offsets -2..0
    np.testing.assert_allclose(smooth_runs(edge, runs, kernel)[11], kernel[2] / kernel[:3].sum())


def test_runs_break_at_turns_gaps_and_pauses() -> None:
    t = np.array([0.0, 0.2, 0.4, 0.6, 3.0, 3.2, 3.4, 3.8])
    x = np.array([0.0, 0.3, 0.6, 0.9, 0.9, 0.9, 0.9, 0.9])
    y = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.6, 0.9, 1.5])  # a spot turn, then a dropped POI
    np.testing.assert_array_equal(split_runs(t, x, y, 0.45, 1.0), [0, 0, 0, 0, 1, 1, 1, 2])


def test_every_poi_of_a_clean_recording_gets_finite_labels() -> None:
    rng = np.random.default_rng(6)
    imu, battery = streams(az=lambda t: 9.81 + rng.normal(0, 0.5, t.shape), wx=0.01, wy=0.02,
                           power_w=lambda t: 700 + 50 * np.sin(t))
    pois = straight_pois(np.arange(1.0, 58.8, 0.2))
    result = compute_labels(pois, CONFIG, reader({"s1": (imu, battery)}))
    assert list(result.labels.columns) == list(LABEL_COLUMNS)
    assert result.labels["poi_id"].tolist() == pois["poi_id"].tolist()
    assert np.isfinite(result.labels.drop(columns="poi_id").to_numpy()).all()
    assert len(result.dropped) == 0


def test_simulated_drive_labels_are_finite_and_physical() -> None:
    from uavterrain.sim.config import DriveConfig
    from uavterrain.sim.vehicle.proprioception import simulate_proprioception
    from uavterrain.sim.world.roughness import ISO8608_CLASSES, synthesize_iso8608
    from uavterrain.sim.world.world import flat_world

    world = flat_world(20.0, 0.02, crr=0.05)
    world.height_m[:] = synthesize_iso8608(world.shape, 0.02, ISO8608_CLASSES["D"],
                                           np.random.default_rng(7))
    drive = DriveConfig(speed_mps=1.5, straight_s=20.0, idle_start_s=2.0, idle_end_s=1.0,
                        turn_rate_radps=0.8, accel_mps2=1.0, corrections_per_min=0.0,
                        margin_m=3.0)
    rec = simulate_proprioception(world, drive, np.random.default_rng(8), t0_s=T0)
    imu = pd.DataFrame({"t": rec.imu.t, "az": rec.imu.linear_acceleration[:, 2],
                        "wx": rec.imu.angular_velocity[:, 0], "wy": rec.imu.angular_velocity[:, 1]})
    battery = pd.DataFrame({"t": rec.battery.t, "voltage_v": rec.battery.voltage_v,
                            "current_a": -rec.battery.current_a})
    straight = rec.truth.t[rec.truth.segment == "straight"]
    pois = straight_pois(np.arange(straight[0] + 1, straight[-1] - 1, 0.2) - T0)
    result = compute_labels(pois, CONFIG, reader({"s1": (imu, battery)}))
    labels = result.labels
    assert len(labels) == len(pois) and len(result.dropped) == 0
    assert np.isfinite(labels.drop(columns="poi_id").to_numpy()).all()
    # docs/simulator.md: class D ≈ 0.65 at 1.5 m/s
    assert 0.2 < labels["m_z"].median() < 2.0
    assert 0.015 < labels["m_omega"].median() < 0.3    # rad/s
    power = labels["m_p"] / CONFIG.window_s
    assert 300 < power.median() < 1500                 # W on crr 0.05


@pytest.mark.parametrize("where, reason", [("imu", "imu_gap"), ("battery", "battery_gap")])
def test_a_window_with_a_data_gap_is_dropped_and_counted(where: str, reason: str) -> None:
    imu, battery = streams()
    table = imu if where == "imu" else battery
    cut = (table["t"] > T0 + 20.0) & (table["t"] < T0 + 20.35)
    if where == "imu":
        imu = imu[~cut]
    else:
        battery = battery[~cut]
    pois = straight_pois(np.arange(15.0, 25.0, 0.2))
    result = compute_labels(pois, CONFIG, reader({"s1": (imu, battery)}))
    gone = pois.set_index("poi_id").loc[result.dropped["poi_id"], "t"] - T0
    first_kept, last_kept = table["t"][table["t"] <= T0 + 20.0].iloc[-1], \
        table["t"][table["t"] >= T0 + 20.35].iloc[0]
    expect = pois["t"][(pois["t"] + HALF > first_kept) & (pois["t"] - HALF < last_kept)]
    assert sorted(gone + T0) == pytest.approx(sorted(expect))
    assert set(result.dropped["reason"]) == {reason}
    assert result.drop_counts().to_dict("records") == [
        {"session": "s1", "reason": reason, "pois": len(expect)}]
    assert len(result.labels) + len(result.dropped) == len(pois)
    # the survivors on either side of the gap are not smoothed across it
    assert np.isfinite(result.labels.drop(columns="poi_id").to_numpy()).all()


def test_nan_samples_and_windows_off_the_recording_are_dropped_with_their_reason() -> None:
    imu, battery = streams(duration_s=30.0)
    imu.loc[1500, "az"] = np.nan
    battery.loc[100, "voltage_v"] = np.nan
    pois = straight_pois([0.2, 10.0, 14.99, 15.0, 20.0, 29.8])
    dropped = compute_labels(pois, CONFIG, reader({"s1": (imu, battery)})).dropped
    reasons = dict(zip(dropped["poi_id"], dropped["reason"], strict=True))
    assert reasons == {"s1-0000": "outside_recording", "s1-0002": "imu_nan",
                       "s1-0003": "imu_nan", "s1-0005": "outside_recording",
                       "s1-0001": "battery_nan"}


def test_several_sessions_keep_input_order_and_medians_per_terrain() -> None:
    quiet, q_bat = streams(power_w=500.0)
    rough, r_bat = streams(az=lambda t: 9.81 + np.sin(2 * np.pi * 8 * t), power_w=1500.0)
    pois = pd.concat([straight_pois([5, 6, 7], "b", "vegetation"),
                      straight_pois([5, 6, 7], "a", "trails")]).sample(frac=1, random_state=1)
    result = compute_labels(pois, CONFIG, reader({"a": (quiet, q_bat), "b": (rough, r_bat)}))
    assert result.labels["poi_id"].tolist() == pois["poi_id"].tolist()
    medians = median_by_terrain(result.labels, pois)
    assert medians.loc["vegetation", "m_p"] == pytest.approx(1500 * CONFIG.window_s)
    assert medians.loc["vegetation", "m_z"] == pytest.approx(np.log1p(0.5), rel=0.05)
    assert medians.loc["trails", "m_z"] < 1e-6 and medians["pois"].tolist() == [3, 3]


def test_labels_file_round_trips(tmp_path: Path) -> None:
    imu, battery = streams()
    pois = straight_pois([5.0, 5.2])
    labels = compute_labels(pois, CONFIG, reader({"s1": (imu, battery)})).labels
    path = write_labels(labels, tmp_path / "data" / "labels.parquet")
    back = pd.read_parquet(path)
    pd.testing.assert_frame_equal(back, labels)
    assert not list(path.parent.glob(".*"))


@pytest.mark.parametrize("change, match", [
    ({"vibration__integration": "simpson"}, "integration"),
    ({"vibration__band_hz": [30.0, 1.0]}, "band_hz"),
    ({"vibration__noverlap": 100}, "noverlap"),
    ({"vibration__window": "no-such-window"}, "window"),
    ({"speed_mps": 0}, "speed_mps"),
    ({"max_gap_factor": 0.5}, "max_gap_factor"),
    ({"omega_aggregation": "max"}, "omega_aggregation"),
])
def test_bad_params_name_the_key(change: dict, match: str) -> None:
    with pytest.raises(LabelError, match=match):
        with_params(**change)


def test_unknown_and_missing_keys_are_errors() -> None:
    with pytest.raises(LabelError, match=r"unknown keys \['speed'\]"):
        LabelConfig.from_params({**PARAMS, "speed": 1.0}, ROBOT)
    with pytest.raises(LabelError, match=r"missing keys \['smoothing'\]"):
        LabelConfig.from_params({k: v for k, v in PARAMS.items() if k != "smoothing"}, ROBOT)


def test_params_yaml_section_parses_when_present() -> None:
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    if "labels" not in params:
        pytest.skip("params.yaml has no labels section yet")
    assert (LabelConfig.from_params(params["labels"], params["robot"]).window_s
            == pytest.approx(1.52 / 1.5))


def test_missing_columns_name_the_table() -> None:
    imu, battery = streams()
    with pytest.raises(LabelError, match="battery table lacks columns"):
        compute_labels(straight_pois([5.0]), CONFIG,
                       reader({"s1": (imu, battery.drop(columns="voltage_v"))}))


# --- absent inputs, and the M_z settings that follow the IMU rate ---------------------------------


def test_a_session_without_a_battery_leaves_m_p_out_of_the_whole_campaign() -> None:
    rng = np.random.default_rng(11)
    imu_a, bat_a = streams(az=lambda t: 9.81 + rng.normal(0, 0.4, t.shape), wx=0.02, wy=0.01)
    imu_b, _ = streams(az=lambda t: 9.81 + np.sin(2 * np.pi * 8 * t), wx=0.03, wy=0.04)
    # battery samples missing around 20 s in session a: a battery gap, which must not drop a
    # POI once M_p is not computed
    bat_a = bat_a[~((bat_a["t"] > T0 + 20.0) & (bat_a["t"] < T0 + 20.5))]
    pois = pd.concat([straight_pois(np.arange(15.0, 25.0, 0.2), "a"),
                      straight_pois(np.arange(15.0, 25.0, 0.2), "b", "vegetation")])
    tables = {"a": {"imu": imu_a, "battery": bat_a}, "b": {"imu": imu_b, "battery": None}}
    result = compute_labels(pois, CONFIG, lambda s, n: tables[s][n])
    assert list(result.labels.columns) == ["poi_id", "m_z", "m_omega", "m_z_raw",
                                           "m_omega_raw"]
    assert result.metrics == ("m_z", "m_omega")
    assert len(result.labels) == len(pois) and len(result.dropped) == 0
    assert result.absent == {"m_p": {"input": "battery", "sessions": ["b"],
                                     "reason": "no battery table in session b"}}
    report = result.report()
    assert report["metrics"] == ["m_z", "m_omega"] and "b" in report["absent"]["m_p"]["reason"]
    # the labels themselves are those of the IMU alone: sin(8 Hz) of amplitude 1 in b
    b = result.labels[result.labels["poi_id"].str.startswith("b")]
    np.testing.assert_allclose(np.expm1(b["m_z_raw"]), 0.5, rtol=0.05)
    np.testing.assert_allclose(b["m_omega_raw"], 0.05, rtol=1e-9)
    assert median_by_terrain(result.labels, pois).columns.tolist() == ["pois", "m_z", "m_omega"]


def test_with_every_battery_m_p_is_there_and_the_gap_counts_again() -> None:
    imu, battery = streams(power_w=600.0)
    gapped = battery[~((battery["t"] > T0 + 20.0) & (battery["t"] < T0 + 20.5))]
    pois = pd.concat([straight_pois(np.arange(15.0, 25.0, 0.2), "a"),
                      straight_pois([5.0, 6.0], "b")])
    tables = {"a": {"imu": imu, "battery": gapped}, "b": {"imu": imu, "battery": battery}}
    result = compute_labels(pois, CONFIG, lambda s, n: tables[s][n])
    assert list(result.labels.columns) == list(LABEL_COLUMNS)
    assert result.metrics == ("m_z", "m_omega", "m_p") and result.absent == {}
    assert set(result.dropped["reason"]) == {"battery_gap"}
    np.testing.assert_allclose(result.labels["m_p_raw"], 600.0 * CONFIG.window_s, rtol=1e-6)


def test_without_m_p_the_file_has_no_m_p_columns(tmp_path: Path) -> None:
    imu, _ = streams()
    result = compute_labels(straight_pois([5.0, 5.2]), CONFIG,
                            lambda s, n: imu if n == "imu" else None)
    path = write_labels(result.labels, tmp_path / "labels.parquet")
    back = pd.read_parquet(path)
    assert list(back.columns) == ["poi_id", "m_z", "m_omega", "m_z_raw", "m_omega_raw"]
    assert not any(c.startswith("m_p") for c in back.columns)
    assert label_metrics(back) == ("m_z", "m_omega")
    with pytest.raises(LabelError, match="with its \\*_raw column"):
        write_labels(back.drop(columns="m_z_raw"), tmp_path / "half.parquet")


def test_a_session_without_an_imu_is_an_error_naming_it() -> None:
    _, battery = streams()
    with pytest.raises(LabelError, match="session s1: no imu table"):
        compute_labels(straight_pois([5.0]), CONFIG,
                       lambda s, n: None if n == "imu" else battery)


def test_interim_reader_returns_none_for_a_table_ingest_did_not_write(tmp_path: Path) -> None:
    imu, battery = streams(duration_s=10.0)
    for session, tables in (("a", {"imu": imu, "battery": battery}), ("b", {"imu": imu})):
        (tmp_path / session).mkdir()
        for name, table in tables.items():
            table.to_parquet(tmp_path / session / f"{name}.parquet")
    read = interim_reader(tmp_path)
    assert read("b", "battery") is None
    pd.testing.assert_frame_equal(read("a", "battery"), battery)
    result = compute_labels(pd.concat([straight_pois([5.0], "a"), straight_pois([5.0], "b")]),
                            CONFIG, read)
    assert result.absent["m_p"]["sessions"] == ["b"]


AUTO_PARAMS = {"vibration__band_hz": "auto", "vibration__nperseg": "auto",
               "vibration__noverlap": "auto"}


@pytest.mark.parametrize("imu_hz, f_in, f_above, band_top", [(50.0, 8.0, 23.0, 20.0),
                                                              (30.0, 5.0, 14.0, 12.0)])
def test_auto_band_and_segment_follow_the_imu_rate(imu_hz: float, f_in: float, f_above: float,
                                                   band_top: float) -> None:
    amplitude = 1.2  # m/s²: a sine's bandpower is A²/2
    config = with_params(**AUTO_PARAMS)
    times = np.arange(3.0, 55.0, 0.7)
    tables = {}
    for session, f0 in (("in", f_in), ("above", f_above)):
        imu, battery = streams(imu_hz=imu_hz, az=lambda t, f0=f0: 9.81 + amplitude * np.sin(
            2 * np.pi * f0 * t + 0.3))
        tables[session] = (imu, battery)
    pois = pd.concat([straight_pois(times, "in"), straight_pois(times, "above")])
    result = compute_labels(pois, config, reader(tables))
    assert len(result.labels) == len(pois)
    inside = result.labels["poi_id"].str.startswith("in")
    np.testing.assert_allclose(result.labels.loc[inside, "m_z_raw"],
                               np.log1p(amplitude**2 / 2), rtol=0.03)
    assert np.all(np.expm1(result.labels.loc[~inside, "m_z_raw"]) < 0.01 * amplitude**2 / 2)
    nperseg = int(np.floor(CONFIG.window_s * imu_hz))  # the samples in one 1.013 s window
    for session in ("in", "above"):
        used = result.vibration[session]
        assert used["rate_hz"] == pytest.approx(imu_hz, rel=1e-5)
        assert used["band_hz"] == pytest.approx([1.0, band_top], rel=1e-5)
        assert (used["nperseg"], used["noverlap"]) == (nperseg, nperseg // 2)


def test_auto_at_100_hz_is_the_papers_band_with_a_101_sample_segment() -> None:
    resolved = with_params(**AUTO_PARAMS).vibration.resolve(100.0, CONFIG.window_s)
    assert resolved.band_hz == (1.0, 30.0)
    assert (resolved.nperseg, resolved.noverlap) == (101, 50)
    # explicit values pass through resolve unchanged, and still refuse a rate they do not fit
    assert CONFIG.vibration.resolve(50.0, CONFIG.window_s) == CONFIG.vibration
    imu, battery = streams(imu_hz=50.0)
    with pytest.raises(LabelError, match="Nyquist frequency"):
        compute_labels(straight_pois([5.0]), CONFIG, reader({"s1": (imu, battery)}))
    # explicit nperseg, auto overlap: half of it
    assert with_params(vibration__noverlap="auto").vibration.resolve(
        100.0, CONFIG.window_s).noverlap == 50


def test_explicit_settings_are_reported_per_session_too() -> None:
    imu, battery = streams()
    result = compute_labels(straight_pois([5.0]), CONFIG, reader({"s1": (imu, battery)}))
    assert result.vibration == {"s1": {"rate_hz": pytest.approx(100.0, rel=1e-5),
                                       "band_hz": [1.0, 30.0], "nperseg": 100, "noverlap": 50}}


@pytest.mark.parametrize("change, match", [
    ({"vibration__band_hz": "automatic"}, "band_hz"),
    ({"vibration__nperseg": "auto", "vibration__noverlap": -1}, "noverlap"),
    ({"vibration__nperseg": 3.5}, "nperseg"),
])
def test_bad_auto_params_name_the_key(change: dict, match: str) -> None:
    with pytest.raises(LabelError, match=match):
        with_params(**change)


def test_auto_segment_shorter_than_the_explicit_overlap_is_refused() -> None:
    config = with_params(vibration__nperseg="auto", vibration__noverlap=40)
    imu, battery = streams(imu_hz=30.0)  # auto nperseg 30 <= noverlap 40
    with pytest.raises(LabelError, match="nperseg 30 and noverlap 40"):
        compute_labels(straight_pois([5.0]), config, reader({"s1": (imu, battery)}))
