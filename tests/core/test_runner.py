"""The papermill convention: a stage's notebook gets exactly its declared params and
``recompute=True``, runs from the project root whatever the caller's directory, cannot read a
section it did not declare, draws its figures inline, and is exported to HTML beside."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from uavterrain.core.runner import export_html, run_stage, stage_sections

NOTEBOOK = '''# %% [markdown]
# A demo stage.

# %% tags=["parameters"]
from uavterrain.core.params import load_section
recompute = False
demo = load_section("demo")

# %%
import json, os
from pathlib import Path
from uavterrain.core import paths
out = paths.project_path("results", "demo.json")
out.parent.mkdir(parents=True, exist_ok=True)
out.write_text(json.dumps({"demo": demo, "cwd": os.getcwd(), "root": str(paths.ROOT),
                           "recompute": recompute}))
'''

FIGURE_NOTEBOOK = '''# %% [markdown]
# A stage that draws.

# %% tags=["parameters"]
from uavterrain.core.params import load_section
recompute = False
demo = load_section("demo")

# %%
import matplotlib.pyplot as plt
from uavterrain.core.plotting import save_figure, use_style
use_style()
fig, ax = plt.subplots()
ax.plot([0, 1, 2], [1, 0, 2])
save_figure(fig, "demo_curve", write=recompute)

# %%
print("after the figure")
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
  figure:
    cmd: python -m uavterrain.core.runner figure
    deps: [notebooks/02_figure.py]
    params: [demo]
    outs: [reports/02_figure.ipynb, reports/02_figure.html, figures/demo_curve.png,
           figures/demo_curve.pdf]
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
    (root / "notebooks" / "02_figure.py").write_text(FIGURE_NOTEBOOK)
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
    assert written["recompute"] is True  # the runner's parameter; the notebook's default is False
    assert "UAVTERRAIN_ROOT" not in os.environ  # restored after the run


def test_reading_an_undeclared_section_fails_the_stage(demo_project: Path) -> None:
    import papermill

    with pytest.raises(papermill.PapermillExecutionError, match="not declared"):
        run_stage("greedy", root=demo_project)
    # the failed run is exported too, so the error can be read without a kernel
    assert "not declared" in (demo_project / "reports" / "01_greedy.html").read_text()


def test_figures_are_inline_once_and_the_report_is_html_beside(
        demo_project: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import nbformat

    # `make test` exports Agg; the stage's kernel must still draw inline
    monkeypatch.setenv("MPLBACKEND", "Agg")
    report = run_stage("figure", root=demo_project)
    nb = nbformat.read(report, as_version=4)
    drawing = next(c for c in nb.cells if c.cell_type == "code" and "save_figure" in c.source)
    kinds = [(o.output_type, sorted(o.get("data", {}))) for o in drawing.outputs]
    # one figure, and no list of the saved paths
    assert [k for k in kinds if "image/png" in k[1]] == [("display_data", ["image/png",
                                                                           "text/plain"])]
    assert not [k for k in kinds if k[0] == "execute_result"], kinds
    assert os.environ["MPLBACKEND"] == "Agg"  # the caller's environment is left as it was
    # recompute=True from the runner: the figure files are written
    assert (demo_project / "figures" / "demo_curve.png").is_file()
    assert (demo_project / "figures" / "demo_curve.pdf").is_file()

    html = report.with_suffix(".html")
    assert html == demo_project / "reports" / "02_figure.html"
    text = html.read_text(encoding="utf-8")
    assert "<img" in text and "data:image/png;base64," in text
    assert "after the figure" in text
    # exporting again gives the same bytes: the HTML is a stable DVC output
    again = export_html(report, demo_project / "again.html")
    assert again.read_bytes() == html.read_bytes()
