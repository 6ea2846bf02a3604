"""Shared fixtures: the project root and a scratch copy of the project for pipeline tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture()
def scratch_project(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the project's pipeline files in ``tmp_path``, set as the project root."""
    root = tmp_path / "project"
    root.mkdir()
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(REPO / name, root / name)
    for folder in ("profiles", "notebooks"):
        shutil.copytree(REPO / folder, root / folder)
    monkeypatch.setenv("UAVTERRAIN_ROOT", str(root))
    return root
