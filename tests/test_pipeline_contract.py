"""The pipeline's contract: dvc.yaml, params.yaml and the notebooks agree with each other.

A notebook may only read params sections its stage declares, only files its stage depends on, and
no two stages may write the same output.
"""

from __future__ import annotations

import re
from pathlib import Path, PurePosixPath

import pytest
import yaml

from uavterrain.notebooks import stage_notebook, stage_sections

REPO = Path(__file__).resolve().parents[1]
STAGES: dict = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
PARAMS: dict = yaml.safe_load((REPO / "params.yaml").read_text())
DVC_MANAGED = {"data", "results", "reports", "figures", "tables", "models"}

SECTION_CALL = re.compile(r"load_section\(\s*['\"](\w+)['\"]")
IMPORT = re.compile(r"^\s*(?:from|import)\s+uavterrain\.([\w.]+)", re.MULTILINE)
DATA_LITERAL = re.compile(r"['\"]((?:data|results|models)/[\w./-]+)['\"]")


def _outs(stage: dict) -> list[str]:
    entries = stage.get("outs", []) + stage.get("metrics", []) + stage.get("plots", [])
    return [next(iter(o)) if isinstance(o, dict) else o for o in entries]


def _covered(path: str, entries: list[str]) -> bool:
    p = PurePosixPath(path)
    return any(p == PurePosixPath(e) or PurePosixPath(e) in p.parents for e in entries)


@pytest.mark.parametrize("name", STAGES)
def test_stage_runs_its_notebook_through_the_runner(name: str) -> None:
    stage = STAGES[name]
    assert stage["cmd"] == f"python -m uavterrain.notebooks {name}"
    notebook = REPO / stage_notebook(stage)
    assert notebook.is_file(), f"{name}: {notebook} missing"


@pytest.mark.parametrize("name", STAGES)
def test_declared_params_exist_and_cover_what_the_notebook_reads(name: str) -> None:
    stage = STAGES[name]
    declared = stage_sections(stage)
    assert declared, f"{name} declares no params"
    for section in declared:
        assert section in PARAMS, f"{name} declares params section {section!r} missing from params.yaml"
    text = (REPO / stage_notebook(stage)).read_text()
    read = set(SECTION_CALL.findall(text))
    assert read, f"{name}: the notebook reads no params section through load_section"
    assert read <= set(declared), f"{name} reads undeclared sections {read - set(declared)}"


@pytest.mark.parametrize("name", STAGES)
def test_notebook_imports_and_reads_only_declared_dependencies(name: str) -> None:
    stage = STAGES[name]
    deps = [d for d in stage.get("deps", []) if isinstance(d, str)]
    text = (REPO / stage_notebook(stage)).read_text()
    for module in set(IMPORT.findall(text)):
        parts = module.split(".")
        candidates = [f"src/uavterrain/{'/'.join(parts[:k])}" for k in range(1, len(parts) + 1)]
        files = [c + ".py" for c in candidates] + candidates
        assert any(_covered(f, deps) for f in files if (REPO / f).exists()), (
            f"{name}: notebook imports uavterrain.{module} but no dep covers it")
    for literal in set(DATA_LITERAL.findall(text)):
        assert _covered(literal, deps + _outs(stage)), f"{name}: reads {literal}, not a dep/out"


def test_outputs_do_not_overlap_between_or_within_stages() -> None:
    owned = [(name, out) for name, stage in STAGES.items() for out in _outs(stage)]
    for a, (stage_a, out_a) in enumerate(owned):
        for stage_b, out_b in owned[a + 1:]:
            pa, pb = PurePosixPath(out_a), PurePosixPath(out_b)
            assert not (pa == pb or pa in pb.parents or pb in pa.parents), (
                f"{stage_a}:{out_a} overlaps {stage_b}:{out_b}")


def test_outputs_are_dvc_managed_and_git_ignored() -> None:
    ignored = (REPO / ".gitignore").read_text().split()
    for name, stage in STAGES.items():
        for out in _outs(stage):
            top = PurePosixPath(out).parts[0]
            assert top in DVC_MANAGED, f"{name}: output {out} outside the DVC-managed folders"
            assert f"/{top}/" in ignored, f"{top}/ is not git-ignored"


def test_every_notebook_belongs_to_exactly_one_stage() -> None:
    used = [stage_notebook(stage) for stage in STAGES.values()]
    assert len(used) == len(set(used))
    on_disk = {f"notebooks/{p.name}" for p in (REPO / "notebooks").glob("[0-9][0-9]_*.py")}
    assert on_disk == set(used), f"notebooks without a stage: {on_disk - set(used)}"


def test_stages_are_in_pipeline_order() -> None:
    numbers = [int(PurePosixPath(stage_notebook(s)).name[:2]) for s in STAGES.values()]
    assert numbers == sorted(numbers)
