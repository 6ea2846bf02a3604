"""The ``robot`` params section of the simulated Warthog, for tests that must not depend on
params.yaml (``tests/sim/test_robot_section.py`` checks that params.yaml and the simulator agree
with it)."""

ROBOT = {
    "footprint_m": [1.52, 1.38],
    "imu_position_m": [0.30, 0.0, 0.55],
    "marker": {"dictionary": "DICT_4X4_50", "id": 0, "side_m": 0.35, "height_m": 0.83,
               "xy_m": [0.0, 0.0], "yaw_deg": 0.0},
}
