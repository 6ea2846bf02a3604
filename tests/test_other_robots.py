"""Another lab's robot: the simulator records the same drive as a Husky's ROS 1 bag (Husky topic
names, IMU mounted with gravity on +y, NavSatFix only, no battery), and the pipeline reads it from
params alone (``profiles/husky.yaml``): the answers must be the Warthog bag's, not merely some.
"""

from __future__ import annotations

import copy
import hashlib
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from uavterrain.core.profiles import load_profile, profile_params
from uavterrain.dataset.extract import extract_patches
from uavterrain.ingest.bags import IngestConfig, ingest_session, session_source
from uavterrain.ingest.mount import MountError
from uavterrain.sim.config import FOREST_SITES, SimConfig
from uavterrain.sim.record.campaign import record_site
from uavterrain.sim.record.truth import read_truth
from uavterrain.sync.attitude import write_attitudes
from uavterrain.sync.sessions import sync_sessions

REPO = Path(__file__).resolve().parents[1]
SITE = "trails"
HUSKY = {"robot": "husky", "imu_mount_rpy_deg": [90.0, 0.0, 0.0], "cameras": True}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same smoke-scale drive three times: Warthog, Husky, Husky without cameras."""
    root = tmp_path_factory.mktemp("robots")
    sim = copy.deepcopy(profile_params("smoke")["sim"])
    for name, recorder in (("warthog", None), ("husky", HUSKY),
                           ("husky_blind", {**HUSKY, "cameras": False})):
        params = copy.deepcopy(sim)
        if recorder is not None:
            params["recorder"] = recorder
        record_site(SimConfig.from_params(params), SITE, FOREST_SITES.index(SITE),
                    root / name / "raw", root / name / "truth")
    return root


def ingest_params(profile: str | None = None, **topics) -> dict:
    section = copy.deepcopy(profile_params("smoke")["ingest"])
    if profile:
        section = copy.deepcopy(profile_params(profile)["ingest"])
    section["topics"].update(topics)
    return section


def ingest(recordings: Path, name: str, section: dict, out: str = "interim"):
    return ingest_session(session_source(recordings / name / "raw" / SITE),
                          recordings / name / out, IngestConfig.from_params(section))


def test_a_husky_bag_without_the_mount_is_refused_with_the_fix(recordings: Path) -> None:
    section = ingest_params("husky")
    section["imu"]["mount_rpy_deg"] = [0.0, 0.0, 0.0]
    with pytest.raises(MountError) as caught:
        ingest(recordings, "husky", section, "unmounted")
    message = str(caught.value)
    assert f"session {SITE}, topic /imu/data: bag " in message and "husky.bag" in message
    assert "gravity points along (+0.0" in message and "+1.000" in message  # +y
    assert "set ingest.imu.mount_rpy_deg: [90.0, 0.0, 0.0]" in message
    assert not (recordings / "husky" / "unmounted" / SITE).exists()


def test_the_husky_bag_reads_as_the_warthog_bag_of_the_same_drive(recordings: Path) -> None:
    warthog = ingest(recordings, "warthog", ingest_params())
    husky = ingest(recordings, "husky", ingest_params("husky"))
    assert husky.imu_mount["source"] == "/tf_static" and husky.imu_mount["rpy_deg"] == [90, 0, 0]
    assert husky.motion_sources == {"position": "navsatfix", "odometry": "wheel_odometry"}
    assert warthog.motion_sources["position"] == "rtk_odometry"
    assert "battery" not in husky.tables and husky.bag_format == "rosbag1"
    a = pd.read_parquet(recordings / "warthog" / "interim" / SITE / "imu.parquet")
    b = pd.read_parquet(recordings / "husky" / "interim" / SITE / "imu.parquet")
    # the true vertical: az of the rotated bag is the Warthog's z, not the IMU's horizontal z
    np.testing.assert_allclose(b[["ax", "ay", "az"]], a[["ax", "ay", "az"]], atol=1e-9)
    np.testing.assert_allclose(b[["wx", "wy", "wz"]], a[["wx", "wy", "wz"]], atol=1e-12)
    # NavSatFix converted about session.yaml's origin: the RTK odometry's ENU track
    ra = pd.read_parquet(recordings / "warthog" / "interim" / SITE / "rtk.parquet")
    rb = pd.read_parquet(recordings / "husky" / "interim" / SITE / "rtk.parquet")
    assert np.abs(rb[["x", "y"]].to_numpy() - ra[["x", "y"]].to_numpy()).max() < 1e-3
    robot = profile_params("smoke")["robot"]
    attitude = profile_params("smoke")["sync"]["attitude"]
    for name in ("warthog", "husky"):
        write_attitudes(attitude, robot, interim_dir=recordings / name / "interim",
                        attitude_dir=recordings / name / "attitude")
    ta = pd.read_parquet(recordings / "warthog" / "attitude" / f"{SITE}.parquet")
    tb = pd.read_parquet(recordings / "husky" / "attitude" / f"{SITE}.parquet")
    for angle in ("roll_rad", "pitch_rad"):
        assert np.degrees(np.abs(tb[angle] - ta[angle])).max() < 0.5


def test_the_husky_bag_goes_through_sync_and_patches(recordings: Path) -> None:
    """Clock offset from the drone video, POIs from NavSatFix, ground and drone patches."""
    params = profile_params("smoke")
    husky = recordings / "husky"
    if not (husky / "interim" / SITE).is_dir():
        ingest(recordings, "husky", ingest_params("husky"))
        write_attitudes(params["sync"]["attitude"], params["robot"],
                        interim_dir=husky / "interim", attitude_dir=husky / "attitude")
    sync_config = copy.deepcopy(params["sync"])
    results = sync_sessions(sync_config, params["robot"], raw_dir=husky / "raw",
                            interim_dir=husky / "interim", output=husky / "sync.yaml",
                            progress=False)
    truth = read_truth(husky / "truth", SITE)
    assert results[0].status == "ok", results[0].reason
    assert abs(results[0].estimate.offset_s - truth["drone_clock_offset_s"]) < 0.05
    calibration = husky / "calibration.yaml"
    calibration.write_text(yaml.safe_dump(
        {"T_base_cam": truth["ground_camera_extrinsics"]["T_base_cam"]}))
    result = extract_patches(params["patches"], params["sync"]["marker"], params["robot"],
                             progress=False, raw_dir=husky / "raw",
                             interim_dir=husky / "interim", attitude_dir=husky / "attitude",
                             calibration=calibration, sync=husky / "sync.yaml",
                             pois=husky / "pois.parquet", patches=husky / "patches")
    assert len(result.pois) > 20
    assert result.summary["views"]["ugv"] > 0 and result.summary["views"]["uav"] > 0


def test_a_session_without_cameras_is_skipped_with_its_reasons(recordings: Path) -> None:
    params = profile_params("smoke")
    blind = recordings / "husky_blind"
    report = ingest(recordings, "husky_blind",
                    ingest_params("husky", ground_camera=None, camera_info=None))
    assert "camera_frames" not in report.tables
    write_attitudes(params["sync"]["attitude"], params["robot"], interim_dir=blind / "interim",
                    attitude_dir=blind / "attitude")
    results = sync_sessions(params["sync"], params["robot"], raw_dir=blind / "raw",
                            interim_dir=blind / "interim", output=blind / "sync.yaml",
                            progress=False)
    assert results[0].status == "failed" and "no drone video" in results[0].reason
    result = extract_patches(params["patches"], params["sync"]["marker"], params["robot"],
                             progress=False, raw_dir=blind / "raw", interim_dir=blind / "interim",
                             attitude_dir=blind / "attitude", calibration=blind / "none.yaml",
                             sync=blind / "sync.yaml", pois=blind / "pois.parquet",
                             patches=blind / "patches")
    entry = result.summary["sessions"][SITE]
    assert "no ground camera" in entry["ugv"]["skipped"]
    assert "no drone video" in entry["uav"]["skipped"]
    assert result.summary["views"] == {"ugv": 0, "uav": 0} and len(result.pois) > 20


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_dvc_repro_reads_a_users_recordings_and_never_rewrites_them(
        recordings: Path, dvc_project: tuple[Path, list[str]]) -> None:
    root, dvc = dvc_project
    params = yaml.safe_load((root / "params.yaml").read_text())
    husky = load_profile("husky", root)
    params["data"] = husky["data"]
    params["ingest"] = profile_params("husky", root)["ingest"]
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    user = root / "data" / "recordings"
    shutil.copytree(recordings / "husky" / "raw", user)
    before = _digest(user)
    subprocess.run(dvc + ["add", "-q", "data/recordings"], cwd=root, check=True)
    for _ in range(2):  # the second run finds nothing to do
        run = subprocess.run(dvc + ["repro", "ingest"], cwd=root, capture_output=True, text=True)
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
        assert _digest(user) == before
    assert "simulate" not in yaml.safe_load((root / "dvc.lock").read_text())["stages"]
    assert not (root / "data" / "raw").exists()
    report = yaml.safe_load((root / "data" / "interim" / SITE / "ingest_report.json").read_text())
    assert report["bag_format"] == "rosbag1" and report["motion_sources"]["position"] == "navsatfix"
    # what `dvc add` recorded is what is there: DVC itself sees the recordings unchanged
    status = subprocess.run(dvc + ["status", "data/recordings.dvc"], cwd=root,
                            capture_output=True, text=True, check=True)
    assert "up to date" in status.stdout, status.stdout


@pytest.mark.parametrize("absent", ["wheel_odom", "rtk"])
def test_without_wheel_odometry_or_gnss_the_path_comes_from_what_is_left(
        recordings: Path, absent: str) -> None:
    """Wheel odometry gone: speed from the NavSatFix track, yaw rate from the gyro. GNSS gone:
    wheel speed along the gyro heading. Either way the POIs follow the same straight runs."""
    from uavterrain.dataset.pois import PoiConfig, make_pois, read_session_track

    config = PoiConfig.from_params(profile_params("smoke")["patches"]["pois"])
    full = ingest(recordings, "husky", ingest_params("husky"), "full")
    report = ingest(recordings, "husky", ingest_params("husky", **{absent: None}), absent)
    expected = {"wheel_odom": {"position": "navsatfix", "odometry": "position_track_imu_yaw_rate"},
                "rtk": {"position": "wheel_odometry_imu_heading", "odometry": "wheel_odometry"}}
    assert full.motion_sources != report.motion_sources == expected[absent]
    tracks = {name: read_session_track(SITE, recordings / "husky" / name, config)
              for name in ("full", absent)}
    pois = {name: make_pois(SITE, "trail", track, config) for name, track in tracks.items()}
    # the same stretches of straight driving, found from other signals (±1 POI per stretch)
    assert abs(len(tracks[absent].intervals) - len(tracks["full"].intervals)) <= 1
    assert abs(len(pois[absent]) - len(pois["full"])) <= 2 * len(tracks["full"].intervals) + 2
    if absent != "rtk":
        return
    # dead reckoning lives in the odometry frame: the rigid motion that best lays it onto the
    # ENU track (Kabsch) must leave only the drift of a few minutes of wheel speed and gyro
    from uavterrain.ingest.motion import read_position

    enu = read_position(SITE, recordings / "husky" / "full")
    odom = read_position(SITE, recordings / "husky" / absent)
    t = enu["t"].to_numpy()
    a = np.column_stack([np.interp(t, odom["t"], odom[c]) for c in ("x", "y")])
    b = enu[["x", "y"]].to_numpy()
    a0, b0 = a - a.mean(0), b - b.mean(0)
    u, _, vt = np.linalg.svd(a0.T @ b0)
    rotation = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    residual = np.linalg.norm(a0 @ rotation - b0, axis=1)
    extent = np.ptp(b, axis=0).max()
    assert np.sqrt(np.mean(residual**2)) < 0.02 * extent, (residual.max(), extent)


def test_husky_labels_are_the_warthogs_on_the_true_vertical_without_m_p(
        recordings: Path) -> None:
    """Same drive, same POIs: M_z and M_ω from the rotated ROS 1 bag equal the Warthog bag's,
    M_p is absent with its reason; M_z on the IMU's own (horizontal) z would be far off."""
    from uavterrain.dataset.labels import LabelConfig, compute_labels, interim_reader
    from uavterrain.dataset.pois import PoiConfig, make_pois, read_session_track
    from uavterrain.ingest.mount import rotation_from_rpy_deg

    params = profile_params("smoke")
    for name in ("warthog", "husky"):
        folder = recordings / name / "interim"
        if not (folder / SITE).is_dir():
            ingest(recordings, name, ingest_params(None if name == "warthog" else "husky"))
    track = read_session_track(SITE, recordings / "husky" / "interim",
                               PoiConfig.from_params(params["patches"]["pois"]))
    pois = make_pois(SITE, "trail", track, PoiConfig.from_params(params["patches"]["pois"]))
    config = LabelConfig.from_params(params["labels"], params["robot"])
    husky = compute_labels(pois, config, interim_reader(recordings / "husky" / "interim"))
    warthog = compute_labels(pois, config, interim_reader(recordings / "warthog" / "interim"))
    assert set(husky.metrics) == {"m_z", "m_omega"} and "m_p" in warthog.metrics
    assert "m_p" not in husky.labels.columns and "m_p_raw" not in husky.labels.columns
    assert SITE in husky.absent["m_p"]["sessions"]
    assert len(husky.labels) > 20
    merged = husky.labels.merge(warthog.labels, on="poi_id", suffixes=("", "_w"))
    assert len(merged) == len(husky.labels)
    for metric in ("m_z", "m_omega"):
        np.testing.assert_allclose(merged[metric], merged[f"{metric}_w"], rtol=1e-9)
    # the bag as it is, read without the mount: its z axis is base_link's -y
    unmounted = recordings / "husky" / "unmounted_tables"
    shutil.copytree(recordings / "husky" / "interim", unmounted, dirs_exist_ok=True)
    imu = pd.read_parquet(unmounted / SITE / "imu.parquet")
    R = rotation_from_rpy_deg((90.0, 0.0, 0.0))
    for cols in (["ax", "ay", "az"], ["wx", "wy", "wz"]):
        imu[cols] = imu[cols].to_numpy() @ R
    imu.to_parquet(unmounted / SITE / "imu.parquet", index=False)
    wrong = compute_labels(pois, config, interim_reader(unmounted)).labels
    # bandpower B = exp(M_z) - 1 of the lateral axis against the vertical one, POI by POI
    power = np.expm1(wrong["m_z_raw"].to_numpy()) / np.expm1(husky.labels["m_z_raw"].to_numpy())
    # (here 1.8x in the median, 0.85-8.7x from the 10th to the 90th percentile)
    assert np.median(np.abs(np.log(power))) > np.log(1.3), np.percentile(power, [10, 50, 90])
