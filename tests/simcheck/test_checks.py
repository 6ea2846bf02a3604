"""sim_check's comparison of the trained predictor with the oracle floor."""

from __future__ import annotations

import pandas as pd
import pytest

from uavterrain.simcheck.checks import learned_against_oracle


def test_gap_closed_is_the_share_of_the_constant_to_oracle_gap() -> None:
    floor = pd.DataFrame({"experiment": ["whole"] * 3, "metric": ["m_z", "m_omega", "m_p"],
                          "rmse_oracle": [0.10, 0.09, 0.03]})

    def cell(rmse):
        return {"rmse": rmse, "constant": 0.20}

    metrics = {"rmse": {"spatial": {"whole": {
        "ugv": {"m_z": cell(0.15), "m_omega": cell(0.20), "m_p": cell(0.03)},
        "uav": {"m_z": cell(0.22), "m_omega": cell(0.09), "m_p": cell(0.115)}}}}}
    rows = {r["metric"]: r for r in learned_against_oracle(metrics, floor)}
    assert set(rows) == {"m_z", "m_omega", "m_p"}
    assert rows["m_z"]["gap_closed_ugv"] == pytest.approx(0.5)    # halfway to the floor
    assert rows["m_z"]["gap_closed_uav"] == pytest.approx(-0.2)   # worse than the mean
    assert rows["m_omega"]["gap_closed_ugv"] == pytest.approx(0.0)
    assert rows["m_omega"]["gap_closed_uav"] == pytest.approx(1.0)
    assert rows["m_p"]["gap_closed_uav"] == pytest.approx(0.5)
    assert rows["m_p"]["rmse_oracle"] == 0.03 and rows["m_p"]["split"] == "spatial"


def test_rows_without_both_views_are_left_out() -> None:
    floor = pd.DataFrame({"experiment": ["whole"], "metric": ["m_z"], "rmse_oracle": [0.1]})
    metrics = {"rmse": {"random": {"whole": {"uav": {"m_z": {"rmse": 0.1, "constant": 0.2}}}}}}
    assert learned_against_oracle(metrics, floor) == []


def test_relief_visibility_finds_relief_drawn_into_the_patches(tmp_path) -> None:
    """Patches whose texture contrast is the relief feature: the images explain most of it;
    for the UGV, whose patches are noise, they explain nothing."""
    import numpy as np

    from uavterrain.simcheck.relief import relief_visibility

    rng = np.random.default_rng(0)
    n = 120
    relief = rng.uniform(-3.0, -1.0, n)
    pois = pd.DataFrame({"poi_id": [f"p{i:03d}" for i in range(n)], "session": "s",
                         "terrain": "gravel", "t": np.arange(n, dtype=float)})
    checker = (np.indices((16, 16)).sum(axis=0) % 2).astype(float)[..., None]
    uav = (128 + (20 * (relief + 3.0))[:, None, None, None] * (checker - 0.5) * 2
           + rng.normal(0, 2, (n, 16, 16, 3))).clip(0, 255).astype(np.uint8)
    ugv = rng.integers(0, 256, (n, 16, 16, 3), dtype=np.uint8)
    (tmp_path / "patches").mkdir()
    np.save(tmp_path / "patches" / "uav.npy", uav)
    np.save(tmp_path / "patches" / "ugv.npy", ugv)
    index = pd.concat([
        pd.DataFrame({"poi_id": pois["poi_id"], "view": "uav", "row": np.arange(n),
                      "distance_m": np.nan}),
        pd.DataFrame({"poi_id": pois["poi_id"], "view": "ugv", "row": np.arange(n),
                      "distance_m": 3.0})])
    index.to_parquet(tmp_path / "patches" / "index.parquet")
    visible = pd.DataFrame({"poi_id": pois["poi_id"], "log_envelope_curv": relief})
    labels = pd.DataFrame({"poi_id": pois["poi_id"], "m_z": 2.0 * relief})
    rows = {(r["view"], r["bin"]): r for r in relief_visibility(tmp_path / "patches", pois,
                                                               visible, labels)}
    assert set(rows) == {("uav", "all"), ("ugv", "0-5 m")}  # no UGV view beyond 5 m
    assert rows[("uav", "all")]["r2_relief_from_image"] > 0.9
    assert rows[("ugv", "0-5 m")]["r2_relief_from_image"] < 0.1
    assert rows[("uav", "all")]["corr_relief_m_z"] == pytest.approx(1.0)
