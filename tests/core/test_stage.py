"""Exploring a stage safely: a notebook that does not recompute reads its stage's outputs only
when DVC itself says they are current, and otherwise stops, naming the stage and `dvc repro`.

Each test builds a scratch DVC repository with one stage and asks DVC's real status."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from uavterrain.core.stage import (
    StageStatusError,
    StaleStageError,
    require_current_or_recompute,
    stage_is_current,
    stage_status,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:dvc.*")

REPO = Path(__file__).resolve().parents[2]
STAGE_NOTEBOOKS = {"simulate": "00_simulate.py", "ingest": "01_ingest.py",
                   "calibration": "02_calibration.py", "sync": "03_sync.py",
                   "patches": "04_patch_extraction.py", "labels": "05_labels.py",
                   "sim_check": "99_sim_check.py"}

# the stage's notebook in the project's shape: parameters, then recompute or read
NOTEBOOK = '''# %% tags=["parameters"]
recompute = False

# %%
from pathlib import Path
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("shout", recompute)
if recompute:
    Path("out.txt").write_text(Path("in.txt").read_text().upper())
shouted = Path("out.txt").read_text()
print("read:", shouted.strip())
'''


def _dvc(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=root, check=True,
                          capture_output=True, text=True)


@pytest.fixture()
def dvc_repo(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A DVC repository (no Git) whose one stage `shout` upper-cases in.txt into out.txt, run."""
    root = tmp_path / "repo"
    root.mkdir()
    _dvc(root, "init", "--no-scm", "-q")
    _dvc(root, "config", "core.analytics", "false")
    (root / "in.txt").write_text("hello\n")
    cmd = (f'{sys.executable} -c "from pathlib import Path; '
           f"Path('out.txt').write_text(Path('in.txt').read_text().upper())\"")
    (root / "dvc.yaml").write_text(
        "stages:\n  shout:\n    cmd: " + json.dumps(cmd) + "\n    deps: [in.txt]\n"
        "    outs: [out.txt]\n")
    _dvc(root, "repro", "-q")
    monkeypatch.delenv("UAVTERRAIN_ROOT", raising=False)
    return root


def test_current_outputs_are_read_not_recomputed(dvc_repo: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    assert stage_status("shout", dvc_repo) == []
    assert stage_is_current("shout", dvc_repo)
    assert require_current_or_recompute("shout", False, dvc_repo) is False
    said = capsys.readouterr().out
    assert "outputs are current" in said and "dvc repro shout" in said


def test_a_changed_dependency_stops_with_the_stage_and_dvc_repro(dvc_repo: Path) -> None:
    (dvc_repo / "in.txt").write_text("changed\n")
    assert not stage_is_current("shout", dvc_repo)
    with pytest.raises(StaleStageError, match=re.escape(
            "outputs of stage shout are stale or missing: run dvc repro shout")) as caught:
        require_current_or_recompute("shout", False, dvc_repo)
    assert caught.value.stage == "shout"
    assert "in.txt modified" in str(caught.value)


def test_a_missing_output_is_stale(dvc_repo: Path) -> None:
    (dvc_repo / "out.txt").unlink()
    with pytest.raises(StaleStageError, match="run dvc repro shout") as caught:
        require_current_or_recompute("shout", False, dvc_repo)
    assert "out.txt deleted" in str(caught.value)


def test_recompute_asks_nothing_of_dvc(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # no DVC repository here: the pipeline's own run must not depend on one
    assert require_current_or_recompute("shout", True, tmp_path) is True
    assert "recompute=True" in capsys.readouterr().out
    with pytest.raises(StageStatusError, match="shout"):
        require_current_or_recompute("shout", False, tmp_path)
    with pytest.raises(TypeError):
        require_current_or_recompute("shout", "yes", tmp_path)  # type: ignore[arg-type]


def test_an_unknown_stage_is_named(dvc_repo: Path) -> None:
    with pytest.raises(StageStatusError, match="nosuch"):
        stage_is_current("nosuch", dvc_repo)


def test_a_notebook_left_at_its_default_reads_or_stops(dvc_repo: Path) -> None:
    """As in JupyterLab: no parameter injected, so recompute stays False."""
    import jupytext
    import nbformat
    import papermill

    source = dvc_repo.parent / "shout.ipynb"
    nbformat.write(jupytext.reads(NOTEBOOK, fmt="py:percent"), source)
    before = (dvc_repo / "out.txt").stat().st_mtime_ns
    executed = dvc_repo.parent / "executed.ipynb"
    papermill.execute_notebook(str(source), str(executed), kernel_name="uavterrain",
                               cwd=str(dvc_repo), progress_bar=False)
    outputs = [o for cell in nbformat.read(executed, as_version=4).cells
               if cell.cell_type == "code" for o in cell.outputs]
    assert "outputs are current" in outputs[0]["text"]  # the first output says so
    assert "read: HELLO" in "".join(o.get("text", "") for o in outputs)
    assert (dvc_repo / "out.txt").stat().st_mtime_ns == before  # nothing recomputed
    assert stage_is_current("shout", dvc_repo)

    (dvc_repo / "in.txt").write_text("changed\n")
    with pytest.raises(papermill.PapermillExecutionError,
                       match="outputs of stage shout are stale or missing: run dvc repro shout"):
        papermill.execute_notebook(str(source), str(executed), kernel_name="uavterrain",
                                   cwd=str(dvc_repo), progress_bar=False)
    assert (dvc_repo / "out.txt").read_text() == "HELLO\n"  # still the old output, untouched


@pytest.mark.parametrize("stage", STAGE_NOTEBOOKS)
def test_stage_notebooks_recompute_only_when_told(stage: str) -> None:
    """Each stage notebook defaults to exploring and asks about its own stage first."""
    text = (REPO / "notebooks" / STAGE_NOTEBOOKS[stage]).read_text(encoding="utf-8")
    parameters = text.split('# %% tags=["parameters"]', 1)[1].split("# %%", 1)[0]
    assert re.search(r"^recompute = False\b", parameters, re.MULTILINE), parameters
    first_cell = text.split('# %% tags=["parameters"]', 1)[1].split("# %%", 2)[1]
    assert f'recompute = require_current_or_recompute("{stage}", recompute)' in first_cell
    for call in re.findall(r"save_figure\((.*)\)$", text, re.MULTILINE):
        assert "write=recompute" in call or _under_recompute(text, call), call


def _under_recompute(text: str, call: str) -> bool:
    """Whether ``save_figure(call)`` sits in an ``if recompute:`` block."""
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if f"save_figure({call})" in line)
    indent = len(lines[at]) - len(lines[at].lstrip())
    for line in reversed(lines[:at]):
        stripped = line.lstrip()
        if stripped and len(line) - len(stripped) < indent:
            return stripped.startswith("if recompute:")
    return False
