"""One robot, two homes that must agree: params.yaml ``robot`` (what the pipeline assumes) and the
simulator's own Warthog and roof marker (what it records). A disagreement would make every drone
patch, label window and attitude correction silently wrong on the simulated data."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from uavterrain.core.params import ParamsError, load_params
from uavterrain.core.robot import RobotConfig
from uavterrain.sim.render.renderer import ROBOT_SIZE_M, aruco_marker_texture, robot_box
from uavterrain.sim.vehicle.warthog import WARTHOG

from warthog import ROBOT


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return RobotConfig.from_params(load_params()["robot"])


def test_params_robot_is_the_tests_warthog() -> None:
    assert load_params()["robot"] == ROBOT


def test_the_pipeline_knows_the_simulated_body(robot: RobotConfig) -> None:
    assert robot.footprint_m == pytest.approx((WARTHOG.length_m, WARTHOG.width_m))
    assert robot.footprint_m == pytest.approx(ROBOT_SIZE_M[:2])
    assert robot.imu_position_m == pytest.approx(WARTHOG.imu_position_m)
    # the marker lies on the roof: its plane is the body's height above the ground at rest
    assert robot.marker.height_m == pytest.approx(WARTHOG.height_m)
    assert robot.marker.height_m == pytest.approx(ROBOT_SIZE_M[2])


def test_the_pipeline_knows_the_simulated_marker(robot: RobotConfig) -> None:
    marker = robot.marker
    # the renderer's roof texture is the marker the pipeline will look for
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, marker.dictionary))
    bits = cv2.aruco.generateImageMarker(dictionary, marker.id, 6, borderBits=1)
    texture = aruco_marker_texture(marker.id)[1:-1, 1:-1]  # without the white margin
    assert np.array_equal(texture < 0.5, bits < 128)
    # the rendered marker's black square has the side the pipeline assumes, centred in base_link
    box = robot_box(np.eye(4), marker.id, marker.side_m)
    modules = texture.shape[0]
    assert box.roof_texture_half_m * 2 * modules / (modules + 2) == pytest.approx(marker.side_m)
    assert marker.xy_m == (0.0, 0.0) and math.isclose(marker.yaw_rad, 0.0)


def test_a_bad_robot_section_is_named() -> None:
    with pytest.raises(ParamsError, match=r"robot\.marker must hold exactly"):
        RobotConfig.from_params({**ROBOT, "marker": {"id": 0}})
    with pytest.raises(ParamsError, match=r"robot\.footprint_m must be 2 finite numbers"):
        RobotConfig.from_params({**ROBOT, "footprint_m": [1.5]})
    with pytest.raises(ParamsError, match="no ArUco dictionary"):
        RobotConfig.from_params({**ROBOT, "marker": {**ROBOT["marker"], "dictionary": "DICT_X"}})
