"""Profiles hold only keys that differ from params.yaml, and applying one keeps the comments."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import pytest
import yaml

from uavterrain.core.params import ParamsError, load_section
from uavterrain.core.profiles import ProfileError, apply_profile, load_profile, profile_params
from uavterrain.sim.config import SimConfig

REPO = Path(__file__).resolve().parents[2]
PROFILES = sorted(p.stem for p in (REPO / "profiles").glob("*.yaml"))


def _leaves(tree: Mapping, prefix: str = ""):
    for key, value in tree.items():
        if isinstance(value, Mapping):
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _lookup(tree: Mapping, dotted: str):
    for key in dotted.split("."):
        tree = tree[key]
    return tree


def test_the_three_profiles_exist() -> None:
    assert {"smoke", "paper"} <= set(PROFILES)


@pytest.mark.parametrize("name", PROFILES)
def test_profile_holds_only_keys_that_differ(name: str) -> None:
    base = yaml.safe_load((REPO / "params.yaml").read_text())
    override = load_profile(name, REPO)
    for dotted, value in _leaves(override):
        assert _lookup(base, dotted) != value, f"{name}: {dotted} equals the default"


@pytest.mark.parametrize("name", [*PROFILES, "default"])
def test_profile_gives_a_valid_simulator_config(name: str) -> None:
    SimConfig.from_params(profile_params(name, REPO)["sim"])


def test_apply_merges_keeps_comments_and_refuses_a_second_profile(scratch_project: Path) -> None:
    apply_profile("smoke", scratch_project)
    text = (scratch_project / "params.yaml").read_text()
    assert text.startswith("# profile: smoke")
    assert "# raster cell;" in text  # a comment of the default survives the merge
    merged = yaml.safe_load(text)
    assert merged == profile_params("smoke", REPO)
    with pytest.raises(ProfileError, match="already has profile 'smoke'"):
        apply_profile("paper", scratch_project)


def test_unknown_profile_key_is_refused(scratch_project: Path) -> None:
    (scratch_project / "profiles" / "typo.yaml").write_text("sim:\n  scael: 2\n")
    with pytest.raises(ProfileError, match=r"sim\.scael"):
        load_profile("typo", scratch_project)


def test_missing_profile_lists_the_available_ones(scratch_project: Path) -> None:
    with pytest.raises(ProfileError, match="available"):
        load_profile("nope", scratch_project)


def test_load_section_refuses_sections_the_stage_did_not_declare(
        scratch_project: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("UAVTERRAIN_STAGE_PARAMS", "sim")
    assert (load_section("sim")["seed"]
            == yaml.safe_load((REPO / "params.yaml").read_text())["sim"]["seed"])
    (scratch_project / "params.yaml").write_text("sim: {seed: 1}\nother: {a: 1}\n")
    with pytest.raises(ParamsError, match="not declared"):
        load_section("other")
