"""Running a pipeline stage's notebook: the one papermill convention every stage uses.

Notebooks are kept as jupytext percent scripts (``notebooks/NN_name.py``) so that running one never
changes the DVC dependency. For a stage of ``dvc.yaml``::

    python -m uavterrain.core.runner simulate

finds the stage's notebook among its ``deps``, converts it to ``.ipynb`` with the project kernel,
and executes it with papermill into ``reports/NN_name.ipynb``, injecting exactly the ``params.yaml``
sections that the stage declares (the equivalent of ``papermill -f`` restricted to them) and
``recompute=True`` (a runner parameter, not a DVC param: see :mod:`uavterrain.core.stage`). The
kernel runs with the project root as its working directory and ``$UAVTERRAIN_ROOT`` set, so paths
resolve the same as in JupyterLab, and with matplotlib's inline backend, so every figure is in the
executed notebook. The executed notebook is also exported to ``reports/NN_name.html`` (nbconvert's
``lab`` template, figures embedded), readable without a kernel.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

from uavterrain.core import paths
from uavterrain.core.errors import CoreError
from uavterrain.core.params import DECLARED_ENV, ParamsError, load_params
from uavterrain.core.stage import RECOMPUTE

KERNEL_NAME = "uavterrain"
NOTEBOOK_DIR = "notebooks"
REPORT_DIR = "reports"
#: the kernel's matplotlib backend: figures become image/png outputs, headless as well (a
#: ``MPLBACKEND=Agg`` inherited from the caller would leave plotting cells without output)
KERNEL_MPLBACKEND = "module://matplotlib_inline.backend_inline"


class StageError(CoreError, RuntimeError):
    """A stage is missing from dvc.yaml or does not name exactly one notebook."""


def load_stages(root: Path | None = None) -> dict[str, dict[str, Any]]:
    dvc_file = paths.project_path("dvc.yaml", root=root)
    with open(dvc_file, encoding="utf-8") as stream:
        return yaml.safe_load(stream)["stages"]


def stage_notebook(stage: dict[str, Any]) -> str:
    """The ``notebooks/*.py`` entry among a stage's deps."""
    notebooks = [dep for dep in stage.get("deps", [])
                 if isinstance(dep, str) and dep.startswith(f"{NOTEBOOK_DIR}/")
                 and dep.endswith(".py")]
    if len(notebooks) != 1:
        raise StageError(f"stage must depend on exactly one notebook, found {notebooks}")
    return notebooks[0]


def stage_sections(stage: dict[str, Any]) -> list[str]:
    """Top-level ``params.yaml`` sections a stage declares (``- sim`` or ``- sim.scale``)."""
    sections: list[str] = []
    for entry in stage.get("params", []):
        names = entry.values() if isinstance(entry, dict) else [[entry]]
        for group in names:
            for name in group if isinstance(group, list) else [group]:
                top = str(name).split(".")[0]
                if top not in sections:
                    sections.append(top)
    return sections


def to_ipynb(notebook: Path, kernel: str = KERNEL_NAME):
    """Read a jupytext percent script as a notebook bound to ``kernel``."""
    import jupytext
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    nb = jupytext.read(notebook)
    try:
        spec = KernelSpecManager().get_kernel_spec(kernel)
    except NoSuchKernel as err:
        raise StageError(
            f"Jupyter kernel {kernel!r} is not registered; run `make setup` "
            f"(it runs `python -m ipykernel install --sys-prefix --name {kernel}`)"
        ) from err
    nb.metadata["kernelspec"] = {"name": kernel, "display_name": spec.display_name,
                                 "language": spec.language}
    nb.metadata.setdefault("language_info", {"name": spec.language})
    return nb


def run_notebook(notebook: Path, parameters: dict[str, Any], output: Path, root: Path,
                 kernel: str = KERNEL_NAME, declared: list[str] | None = None) -> Path:
    """Execute ``notebook`` with papermill into ``output`` and export it to HTML beside it
    (also when a cell fails, so the failure can be read); return the executed copy's path."""
    import nbformat
    import papermill

    nb = to_ipynb(notebook, kernel)
    output.parent.mkdir(parents=True, exist_ok=True)
    env_backup = {k: os.environ.get(k) for k in ("UAVTERRAIN_ROOT", DECLARED_ENV, "MPLBACKEND")}
    os.environ["UAVTERRAIN_ROOT"] = str(root)
    os.environ["MPLBACKEND"] = KERNEL_MPLBACKEND
    os.environ[DECLARED_ENV] = ",".join(declared if declared is not None else parameters)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            source = Path(tmp) / notebook.with_suffix(".ipynb").name
            nbformat.write(nb, source)
            try:
                papermill.execute_notebook(
                    str(source), str(output), parameters=parameters, kernel_name=kernel,
                    cwd=str(root), log_output=True, progress_bar=False,
                )
            except papermill.PapermillExecutionError:
                if output.is_file():
                    try:
                        export_html(output)
                    except Exception as err:  # noqa: BLE001 - the cell's error is the one to report
                        print(f"exporting {output} to HTML failed too: {err}", file=sys.stderr)
                raise
    finally:
        for key, value in env_backup.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    export_html(output)
    return output


def export_html(notebook: Path, target: Path | None = None) -> Path:
    """Write an executed notebook as a standalone HTML page (``NN_name.html`` beside it).

    nbconvert's ``lab`` template, installed with JupyterLab: its styles are inlined from local
    files and figures are embedded as base64 PNG, so exporting needs no network and the page
    shows text, tables and figures offline (only MathJax, for typesetting equations, and
    require.js, for widgets, are linked from a CDN by the viewer's browser).
    """
    import nbformat
    from nbconvert import HTMLExporter

    notebook = Path(notebook)
    target = Path(target) if target is not None else notebook.with_suffix(".html")
    nb = nbformat.read(notebook, as_version=4)
    body, _ = HTMLExporter(template_name="lab").from_notebook_node(
        nb, resources={"metadata": {"name": notebook.stem, "path": str(notebook.parent)}})
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(body, encoding="utf-8")
    return target


def run_stage(name: str, root: Path | None = None, params: dict[str, Any] | None = None,
              kernel: str = KERNEL_NAME) -> Path:
    """Run the notebook of DVC stage ``name`` with its declared params sections and
    ``recompute=True``: the stage computes and writes its outputs."""
    root = Path(root or paths.find_root())
    stages = load_stages(root)
    if name not in stages:
        raise StageError(f"dvc.yaml has no stage {name!r}; stages: {list(stages)}")
    stage = stages[name]
    notebook = root / stage_notebook(stage)
    params = params if params is not None else load_params(root / "params.yaml")
    sections = stage_sections(stage)
    missing = [s for s in sections if s not in params]
    if missing:
        raise ParamsError(f"stage {name!r} declares params sections missing from params.yaml: "
                          f"{missing}")
    output = root / REPORT_DIR / notebook.with_suffix(".ipynb").name
    parameters = {s: params[s] for s in sections} | {RECOMPUTE: True}
    return run_notebook(notebook, parameters, output, root, kernel, sections)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m uavterrain.core.runner",
                                     description="Run a DVC stage's notebook with papermill.")
    parser.add_argument("stage", help="stage name in dvc.yaml")
    parser.add_argument("--kernel", default=KERNEL_NAME)
    args = parser.parse_args(argv)
    output = run_stage(args.stage, kernel=args.kernel)
    print(f"{args.stage}: executed notebook written to {output} and {output.with_suffix('.html')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
