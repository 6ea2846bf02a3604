"""Running the code must not change what DVC hashes: bytecode and Numba's kernel cache land in
``__pycache__`` next to the sources, and the project's ``.dvcignore`` keeps them out of every
dependency, so `make test` on an up-to-date pipeline leaves `dvc status` clean."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DVC = [sys.executable, "-m", "dvc"]
#: compiles one cached Numba kernel of the renderer and imports the simulator (bytecode)
COMPILE = ("import uavterrain.sim.record.campaign\n"
           "from uavterrain.sim.render.raymarch import hash_unit\n"
           "assert 0.0 <= hash_unit(1, 2, 3, 4) < 1.0\n")


def _scratch_project(root: Path, dvcignore: bool) -> None:
    shutil.copytree(REPO / "src", root / "src", ignore=shutil.ignore_patterns("__pycache__"))
    if dvcignore:
        shutil.copy(REPO / ".dvcignore", root / ".dvcignore")
    (root / "dvc.yaml").write_text(
        "stages:\n  simulate:\n    cmd: echo recorded > out.txt\n"
        "    deps: [src/uavterrain/sim, src/uavterrain/core]\n    outs: [out.txt]\n")
    subprocess.run(DVC + ["init", "--no-scm", "-q"], cwd=root, check=True)
    subprocess.run(DVC + ["repro", "-q"], cwd=root, check=True, capture_output=True)


def _status_after_running_the_code(root: Path) -> str:
    # Numba's default cache: __pycache__ beside the module, as on a user's machine
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root / "src")
    subprocess.run([sys.executable, "-c", COMPILE], cwd=root, env=env, check=True)
    caches = list((root / "src" / "uavterrain" / "sim").rglob("__pycache__/*.nb[ic]"))
    assert caches, "the kernel was not cached beside its module: the test would prove nothing"
    return subprocess.run(DVC + ["status"], cwd=root, capture_output=True, text=True,
                          check=True).stdout


@pytest.mark.slow
def test_compiled_kernels_and_bytecode_leave_dvc_status_clean(tmp_path: Path) -> None:
    root = tmp_path / "project"
    _scratch_project(root, dvcignore=True)
    assert "up to date" in _status_after_running_the_code(root)


@pytest.mark.slow
def test_without_the_dvcignore_the_same_run_marks_the_stage_changed(tmp_path: Path) -> None:
    root = tmp_path / "project"
    _scratch_project(root, dvcignore=False)
    assert "src/uavterrain/sim" in _status_after_running_the_code(root)
