"""Bad simulator parameters fail at once, naming the key, before any work starts."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from uavterrain.sim.config import SimConfig, SimConfigError

DEFAULT = yaml.safe_load((Path(__file__).resolve().parents[2] / "params.yaml").read_text())["sim"]


def _with(path: str, value):
    params = copy.deepcopy(DEFAULT)
    node = params
    *parents, leaf = path.split(".")
    for key in parents:
        node = node[key]
    if value is KeyError:
        del node[leaf]
    else:
        node[leaf] = value
    return params


def test_default_parameters_are_valid() -> None:
    config = SimConfig.from_params(DEFAULT)
    assert config.drive.speed_mps == 1.5
    assert config.sites == ("quarry", "trails", "mossy", "gravel", "vegetation")


@pytest.mark.parametrize(("path", "value", "message"), [
    ("drive.speed_mps", -1.5, r"sim\.drive\.speed_mps must be > 0"),
    ("drive.speed_mps", "fast", r"speed_mps must be a number"),
    ("sites", ["quarry", "moon"], r"unknown site\(s\) \['moon'\]"),
    ("sites", ["quarry", "quarry"], "lists a site twice"),
    ("sites", [], "non-empty list"),
    ("world.resolution_m", 0.0, r"resolution_m must be > 0"),
    ("world.resolution_m", 0.2, r"resolution_m must be <= 0.05"),
    ("world.size_m", 1500.0, "cells per layer"),
    ("scale", 0, r"sim\.scale must be an integer in 1\.\.32"),
    ("scale", 2.5, r"sim\.scale must be an integer"),
    ("seed", True, "non-negative integer"),
    ("drive.idle_start_s", KeyError, r"missing key sim\.drive\.idle_start_s"),
    ("campus.size_m", [5, 60], r"campus\.size_m"),
])
def test_bad_parameter_is_named_in_the_error(path: str, value, message: str) -> None:
    with pytest.raises(SimConfigError, match=message):
        SimConfig.from_params(_with(path, value))
