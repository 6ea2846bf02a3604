"""The papermill convention: a stage's notebook gets exactly its declared params, runs from the
project root whatever the caller's directory, and cannot read a section it did not declare."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from uavterrain.core.runner import run_stage, stage_sections

NOTEBOOK = '''# %% [markdown]
# A demo stage.

# %% tags=["parameters"]
from uavterrain.core.params import load_section
demo = load_section("demo")

# %%
import json, os
from pathlib import Path
from uavterrain.core import paths
out = paths.project_path("results", "demo.json")
out.parent.mkdir(parents=True, exist_ok=True)
out.write_text(json.dumps({"demo": demo, "cwd": os.getcwd(), "root": str(paths.ROOT)}))
'''

DVC = """stages:
  demo:
    cmd: python -m uavterrain.core.runner demo
    deps: [notebooks/00_demo.py]
    params: [demo]
    outs: [results/demo.json]
  greedy:
    cmd: python -m uavterrain.core.runner greedy
    deps: [notebooks/01_greedy.py]
    params: [demo]
    outs: [results/greedy.json]
"""


@pytest.fixture()
def demo_project(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "demo"
    (root / "notebooks").mkdir(parents=True)
    (root / "dvc.yaml").write_text(DVC)
    (root / "params.yaml").write_text("demo: {flag: false, sizes: [1, 2]}\nother: {secret: 1}\n")
    (root / "notebooks" / "00_demo.py").write_text(NOTEBOOK)
    (root / "notebooks" / "01_greedy.py").write_text(
        '# %% tags=["parameters"]\nfrom uavterrain.core.params import load_section\n'
        'demo = load_section("demo")\n\n# %%\nload_section("other")\n')
    monkeypatch.chdir(tmp_path)  # not the project root: the runner must not care
    monkeypatch.delenv("UAVTERRAIN_ROOT", raising=False)
    return root


def test_stage_sections_reads_plain_and_dotted_entries() -> None:
    stage = {"params": ["sim", "train.lr", {"params.yaml": ["labels"]}]}
    assert stage_sections(stage) == ["sim", "train", "labels"]


def test_notebook_runs_from_the_root_with_typed_params(demo_project: Path) -> None:
    report = run_stage("demo", root=demo_project)
    assert report == demo_project / "reports" / "00_demo.ipynb"
    assert report.is_file()
    written = json.loads((demo_project / "results" / "demo.json").read_text())
    # a YAML false must arrive as a boolean, a list as a list (the -p ${...} trap)
    assert written["demo"] == {"flag": False, "sizes": [1, 2]}
    assert Path(written["cwd"]).resolve() == demo_project.resolve()
    assert Path(written["root"]).resolve() == demo_project.resolve()
    assert "UAVTERRAIN_ROOT" not in os.environ  # restored after the run


def test_reading_an_undeclared_section_fails_the_stage(demo_project: Path) -> None:
    import papermill

    with pytest.raises(papermill.PapermillExecutionError, match="not declared"):
        run_stage("greedy", root=demo_project)
