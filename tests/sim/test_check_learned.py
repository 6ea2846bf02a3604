"""sim_check's comparison of the trained predictor with the oracle floor."""

from __future__ import annotations

import pandas as pd
import pytest

from uavterrain.sim.check import learned_against_oracle


def test_gap_closed_is_the_share_of_the_constant_to_oracle_gap() -> None:
    floor = pd.DataFrame({"experiment": ["whole"] * 3, "metric": ["m_z", "m_omega", "m_p"],
                          "rmse_oracle": [0.10, 0.09, 0.03]})
    cell = lambda rmse: {"rmse": rmse, "constant": 0.20}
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
