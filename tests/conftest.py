"""Shared fixtures: the project root and a scratch copy of the project for pipeline tests."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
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


@pytest.fixture()
def dvc_project(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, list[str]]:
    """``(root, dvc)``: the pipeline's files in a scratch DVC repository (no git) and the command
    that runs DVC there; each stage's ``python -m …`` finds this environment's python first."""
    root = tmp_path / "project"
    root.mkdir()
    for name in ("dvc.yaml", "params.yaml", ".dvcignore"):
        shutil.copy(REPO / name, root / name)
    for folder in ("profiles", "notebooks", "src"):
        shutil.copytree(REPO / folder, root / folder, ignore=shutil.ignore_patterns("__pycache__"))
    (root / "docs").mkdir()
    shutil.copy(REPO / "docs" / "seeds_claims.csv", root / "docs")   # a dependency of paper_check
    monkeypatch.delenv("UAVTERRAIN_ROOT", raising=False)
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    dvc = [sys.executable, "-m", "dvc"]
    subprocess.run(dvc + ["init", "--no-scm", "-q"], cwd=root, check=True)
    subprocess.run(dvc + ["config", "core.analytics", "false"], cwd=root, check=True)
    return root, dvc
