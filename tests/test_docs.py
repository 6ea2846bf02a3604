"""The README and docs/ stand alone and stay true to the repository.

- README.md has at most 80 lines, and its results block (which the paper-check stage will render)
  holds at most 12 lines with room left for it to grow to that;
- README.md and docs/*.md point at nothing outside the repository: no parent-folder notes, no
  team design notes by file name, no issue numbers;
- every repository path written in backticks exists; a generated output (under data/, results/,
  reports/, figures/, tables/) must instead be declared in dvc.yaml, be under a declared output
  folder, or (written with a trailing slash) be a folder that holds declared outputs;
- every relative Markdown link resolves, every `uavterrain.x.y` name names a module (or a name
  defined in one), and every dotted parameter key (`train.crossval.seed`) is a key of params.yaml;
- every stage of dvc.yaml is named, in backticks, in the README, and docs/design.md's stage table
  gives each stage the notebook and params sections dvc.yaml gives it.

Each check is a plain function; the tests at the end plant a defect in a small text and show that
the check reports it, so none of the tests above passes vacuously.
"""

from __future__ import annotations

import fnmatch
import re
from itertools import product
from pathlib import Path, PurePosixPath

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MAX_README_LINES = 80
MAX_RESULTS_LINES = 12
RESULTS_START, RESULTS_END = "<!-- results:start -->", "<!-- results:end -->"

#: top-level folders whose contents the pipeline writes (DVC outputs, never committed)
GENERATED_ROOTS = frozenset({"data", "results", "reports", "figures", "tables"})
#: a bare name (no slash) with one of these suffixes is taken for a file at the repository root
FILE_SUFFIXES = frozenset({
    ".py", ".yaml", ".yml", ".toml", ".txt", ".md", ".json", ".csv", ".parquet", ".npy", ".npz",
    ".ipynb", ".png", ".pdf", ".tex", ".lock", ".mp4", ".cfg", ".ini", ".sh", ".geojson", ".tif",
    ".bag", ".mplstyle",
})
ROOT_FILES_WITHOUT_SUFFIX = frozenset({"Makefile"})

#: what must never appear: pointers out of the repository
FORBIDDEN = {
    "a parent-folder path (../shared)": re.compile(r"\.\./shared"),
    "a path into the shared workspace": re.compile(r"/work/shared"),
    "the design notes (DESIGN.md)": re.compile(r"\bDESIGN\.md\b"),
    "the simulator notes (SIM.md)": re.compile(r"\bSIM\.md\b"),
    "the paper notes (SUMMARY.md)": re.compile(r"\bSUMMARY\.md\b"),
    "an issue number": re.compile(r"\bissues?\s*#?\s*\d+", re.IGNORECASE),
}

FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
PLACEHOLDER = re.compile(r"<[^<>/]+>")
BRACES = re.compile(r"\{([^{}]*,[^{}]*)\}")
MODULE_NAME = re.compile(r"^uavterrain(\.[A-Za-z_]\w*)+$")


def doc_files() -> list[Path]:
    return [README, *sorted((REPO / "docs").rglob("*.md"))]


def declared_outputs(dvc_yaml: dict) -> list[str]:
    """Every path dvc.yaml declares as an output (outs, metrics, plots) of any stage."""
    paths = []
    for stage in dvc_yaml.get("stages", {}).values():
        for key in ("outs", "metrics", "plots"):
            for entry in stage.get(key, []) or []:
                paths.extend([entry] if isinstance(entry, str) else list(entry))
    return [p.rstrip("/") for p in paths]


DVC = yaml.safe_load((REPO / "dvc.yaml").read_text(encoding="utf-8"))
PARAMS = yaml.safe_load((REPO / "params.yaml").read_text(encoding="utf-8"))
#: a user's recordings folder, named by the profiles' data.raw_dir: an input no stage writes
USER_RECORDINGS = sorted({yaml.safe_load(p.read_text(encoding="utf-8")).get("data", {})
                          .get("raw_dir", "") for p in (REPO / "profiles").glob("*.yaml")} - {""})
OUTPUTS = declared_outputs(DVC) + USER_RECORDINGS
STAGES = list(DVC["stages"])


# ---------------------------------------------------------------- the checks, as plain functions

def code_spans(markdown: str) -> list[str]:
    """Inline code spans of a Markdown text, fenced code blocks left out."""
    return CODE_SPAN.findall(FENCE.sub("", markdown))


def expand_braces(token: str) -> list[str]:
    """``tables/table1.{csv,md}`` -> both paths (every brace group, in combination)."""
    parts = BRACES.split(token)
    choices = [[p] if i % 2 == 0 else p.split(",") for i, p in enumerate(parts)]
    return ["".join(c) for c in product(*choices)]


def path_candidates(token: str, root: Path) -> list[str] | None:
    """The repository paths a code span names (placeholders ``<x>`` as ``*``), or None if it is no
    repository path: a command, a topic, a parameter key, a module name, a relative file name."""
    token = token.strip()
    if not token or any(c.isspace() for c in token) or "://" in token:
        return None
    if token[0] in "/$~-=." and not re.match(r"^\.[A-Za-z]", token):
        return None
    paths = []
    for path in expand_braces(PLACEHOLDER.sub("*", token)):
        parts = [p for p in path.split("/") if p]
        if not parts:
            return None
        if "/" in path:
            first = parts[0]
            known_top = first in GENERATED_ROOTS or (root / first).exists()
            if not known_top and PurePosixPath(parts[-1]).suffix not in FILE_SUFFIXES:
                return None           # e.g. sensor_msgs/msg/Imu, m/s, f/s
        else:
            name = parts[0]
            if not (PurePosixPath(name).suffix in FILE_SUFFIXES or name in ROOT_FILES_WITHOUT_SUFFIX
                    or re.match(r"^\.[A-Za-z][\w.-]*$", name)):
                return None           # e.g. ingest.topics, uavterrain.core.runner, m_z
        paths.append(path)
    return paths


def is_declared_output(path: str, outputs: list[str]) -> bool:
    """``path`` (``*`` for placeholders) is a declared output, lies under one, or, ending in
    ``/``, is a folder that holds declared outputs."""
    folder = path.endswith("/")
    parts = [p for p in path.split("/") if p]
    for out in outputs:
        o = out.split("/")
        if len(o) <= len(parts) and all(fnmatch.fnmatchcase(o[i], parts[i]) for i in range(len(o))):
            return True
        if folder and len(parts) < len(o) and all(
                fnmatch.fnmatchcase(o[i], parts[i]) for i in range(len(parts))):
            return True
    return False


def exists_in_repo(path: str, root: Path) -> bool:
    folder = path.endswith("/")
    pattern = path.strip("/")
    hits = list(root.glob(pattern)) if "*" in pattern else [root / pattern]
    return any(h.is_dir() if folder else h.exists() for h in hits)


def path_problems(markdown: str, root: Path, outputs: list[str]) -> list[str]:
    """Backticked repository paths that do not exist (or, generated, are not declared)."""
    problems = []
    for token in code_spans(markdown):
        for path in path_candidates(token, root) or []:
            first = path.strip("/").split("/")[0]
            if "/" in path and first in GENERATED_ROOTS:
                if not is_declared_output(path, outputs):
                    problems.append(f"`{token}`: {path} is no output declared in dvc.yaml")
            elif not exists_in_repo(path, root):
                problems.append(f"`{token}`: {path} does not exist in the repository")
    return problems


def link_problems(markdown: str, where: Path) -> list[str]:
    """Relative Markdown links that resolve to nothing."""
    problems = []
    for target in LINK.findall(FENCE.sub("", markdown)):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        file_part = target.split("#", 1)[0]
        if not (where.parent / file_part).exists():
            problems.append(f"link ({target}) resolves to nothing")
    return problems


def module_problems(markdown: str, src: Path) -> list[str]:
    """``uavterrain.a.b`` names that are neither a module nor a name defined in one."""
    problems = []
    for token in code_spans(markdown):
        token = token.strip()
        if not MODULE_NAME.match(token):
            continue
        parts = token.split(".")
        found = None
        for n in range(len(parts), 0, -1):
            base = src.joinpath(*parts[:n])
            module = (base / "__init__.py") if base.is_dir() else base.with_suffix(".py")
            if module.is_file():
                found = (module, parts[n:])
                break
        if found is None or len(found[1]) > 1:
            problems.append(f"`{token}` names no module of the package")
        elif found[1] and not re.search(rf"\b{re.escape(found[1][0])}\b",
                                        found[0].read_text(encoding="utf-8")):
            problems.append(f"`{token}`: {found[1][0]} is not defined in {found[0].name}")
    return problems


def param_key_problems(markdown: str, params: dict) -> list[str]:
    """Dotted keys of a params section (``section.key[.key...]``, optionally ``: value``) that
    params.yaml does not have."""
    problems = []
    for token in code_spans(markdown):
        key = token.strip().split(": ", 1)[0]
        parts = key.split(".")
        if len(parts) < 2 or parts[0] not in params or not all(
                re.fullmatch(r"[A-Za-z_]\w*", p) for p in parts):
            continue
        node = params
        for part in parts:
            if not isinstance(node, dict) or part not in node:
                problems.append(f"`{token}`: params.yaml has no key {key}")
                break
            node = node[part]
    return problems


def forbidden_references(markdown: str) -> list[str]:
    problems = []
    for what, pattern in FORBIDDEN.items():
        problems += [f"{what}: {m.group(0)!r}" for m in pattern.finditer(markdown)]
    return problems


def stages_not_mentioned(markdown: str, stages: list[str]) -> list[str]:
    spans = {s.strip() for s in code_spans(markdown)}
    return [s for s in stages if s not in spans]


def broken_code_spans(markdown: str) -> list[int]:
    """Line numbers (1-based) outside fenced blocks with an odd number of backticks: a code span
    broken across lines, which the checks above would pair wrongly."""
    bad, fenced = [], False
    for number, line in enumerate(markdown.splitlines(), start=1):
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
        elif not fenced and line.count("`") % 2:
            bad.append(number)
    return bad


def stage_table_problems(markdown: str, stages: dict) -> list[str]:
    """Rows ``| `stage` | `notebook` | `params`... | ...`` of a stage table that disagree with
    dvc.yaml (notebook among the stage's deps, params cell equal to its ``params:``), and stages
    of dvc.yaml without a row."""
    problems, seen = [], set()
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not re.fullmatch(r"`\w+`", cells[0]) or cells[0][1:-1] not in stages:
            continue
        name = cells[0][1:-1]
        seen.add(name)
        stage = stages[name]
        notebook = code_spans(cells[1])
        if notebook != [d for d in stage.get("deps", []) if str(d).startswith("notebooks/")]:
            problems.append(f"{name}: notebook {notebook} is not the one dvc.yaml runs")
        declared = [p if isinstance(p, str) else next(iter(p)) for p in stage.get("params", [])]
        if sorted(code_spans(cells[2])) != sorted(declared):
            problems.append(f"{name}: params {code_spans(cells[2])}, dvc.yaml says {declared}")
    problems += [f"{name}: no row" for name in stages if name not in seen]
    return problems


def results_block(markdown: str) -> list[str]:
    """The lines between the results markers; an error if the markers are not there once each."""
    lines = markdown.splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip() == RESULTS_START]
    ends = [i for i, line in enumerate(lines) if line.strip() == RESULTS_END]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise ValueError(f"need one {RESULTS_START} line followed by one {RESULTS_END} line "
                         f"(found {len(starts)} and {len(ends)})")
    return lines[starts[0] + 1:ends[0]]


# ---------------------------------------------------------------- the repository's docs

def _rel(path: Path) -> str:
    return str(path.relative_to(REPO))


def test_readme_has_at_most_80_lines() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines"


def test_readme_results_block_is_short_and_has_room_to_grow() -> None:
    text = README.read_text(encoding="utf-8")
    block = results_block(text)
    assert len(block) <= MAX_RESULTS_LINES, f"the results block holds {len(block)} lines"
    outside = len(text.splitlines()) - len(block)
    assert outside + MAX_RESULTS_LINES <= MAX_README_LINES, (
        f"README.md outside the results block has {outside} lines: a rendered block of "
        f"{MAX_RESULTS_LINES} lines would take it past {MAX_README_LINES}")


def test_docs_exist() -> None:
    for name in ("protocol.md", "simulator.md", "design.md", "results.md"):
        assert (REPO / "docs" / name).is_file(), f"docs/{name} is missing"


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_no_reference_outside_the_repository(path: Path) -> None:
    assert forbidden_references(path.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_code_spans_stay_on_one_line(path: Path) -> None:
    assert broken_code_spans(path.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_backticked_paths_exist_or_are_declared_outputs(path: Path) -> None:
    assert path_problems(path.read_text(encoding="utf-8"), REPO, OUTPUTS) == []


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_relative_links_resolve(path: Path) -> None:
    assert link_problems(path.read_text(encoding="utf-8"), path) == []


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_module_names_exist(path: Path) -> None:
    assert module_problems(path.read_text(encoding="utf-8"), REPO / "src") == []


@pytest.mark.parametrize("path", doc_files(), ids=_rel)
def test_parameter_keys_exist(path: Path) -> None:
    assert param_key_problems(path.read_text(encoding="utf-8"), PARAMS) == []


def test_every_stage_is_mentioned_in_the_readme() -> None:
    assert STAGES, "dvc.yaml declares no stage"
    assert stages_not_mentioned(README.read_text(encoding="utf-8"), STAGES) == []


def test_design_stage_table_matches_dvc_yaml() -> None:
    text = (REPO / "docs" / "design.md").read_text(encoding="utf-8")
    assert stage_table_problems(text, DVC["stages"]) == []


def test_the_path_check_sees_the_readme_paths() -> None:
    """The README's paths are really checked: a broken extractor would pass everything."""
    seen = {p for t in code_spans(README.read_text(encoding="utf-8"))
            for p in path_candidates(t, REPO) or []}
    for expected in ("params.yaml", "notebooks/*.py", "data/raw/", "src/uavterrain/learn"):
        assert expected in seen, f"{expected} not among the README's checked paths"


# ---------------------------------------------------------------- each check catches its defect

def test_path_check_catches_missing_and_undeclared_paths() -> None:
    text = ("`notebooks/06_trainig.py`, `src/uavterrain/lern`, `profiles/gpu.yaml`, "
            "`parms.yaml`, `figures/fig9.png`, `results/cv/nothing.json`, "
            "`notebook/00_simulate.py`")
    problems = path_problems(text, REPO, OUTPUTS)
    assert len(problems) == 7, problems


def test_path_check_accepts_real_placeholder_brace_and_output_paths() -> None:
    text = ("`notebooks/06_training.py`, `src/uavterrain/learn`, `profiles/paper.yaml`, "
            "`params.yaml`, `Makefile`, `profiles/<name>.yaml`, `tables/table1.{csv,md,tex}`, "
            "`data/raw/<session>/bag/`, `reports/<NN_name>.ipynb`, `results/cv/`, `figures/`, "
            "`data/interim/<session>/imu.parquet`, `results/cv/metrics.json`")
    assert path_problems(text, REPO, OUTPUTS) == []


def test_path_check_ignores_what_is_no_repository_path() -> None:
    text = ("`make repro PROFILE=paper`, `/mti30/data`, `sensor_msgs/msg/Imu`, `ingest.topics`, "
            "`uavterrain.core.runner`, `m_z`, `t_robot = t_drone + offset_s`, `https://x.org/a.md`")
    assert [t for t in code_spans(text) if path_candidates(t, REPO)] == []


def test_path_check_skips_fenced_code_only() -> None:
    assert path_problems("```\n`missing/file.py`\n```\n", REPO, OUTPUTS) == []
    assert path_problems("text `src/missing.py`\n", REPO, OUTPUTS) != []


def test_broken_code_span_is_caught() -> None:
    assert broken_code_spans("a `b` c\n```\n`\n```\nd `e\nf` g\n") == [5, 6]


def test_forbidden_references_are_caught() -> None:
    text = ("see ../shared/DESIGN.md, SIM.md, paper/SUMMARY.md, issue 6, Issue #12, "
            "/work/shared/x")
    assert len(forbidden_references(text)) == 7
    assert forbidden_references("the design in docs/design.md; an issue tracker") == []


def test_link_check_catches_a_dead_link(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    (tmp_path / "there.md").write_text("x", encoding="utf-8")
    text = "[a](there.md) [b](there.md#part) [c](missing.md) [d](https://x.org) [e](#top)"
    assert link_problems(text, page) == ["link (missing.md) resolves to nothing"]


def test_module_check_catches_a_stale_name() -> None:
    text = ("`uavterrain.core.params.load_section`, `uavterrain.sim`, `uavterrain.paths`, "
            "`uavterrain.core.params.no_such_function`")
    problems = module_problems(text, REPO / "src")
    assert len(problems) == 2, problems


def test_param_check_catches_a_missing_key() -> None:
    text = ("`train.crossval.seed`, `labels.smoothing`, `train.crossval.subset_init: recalibrate`, "
            "`train.crossval.sead`, `labels.vibration.band`, `ingest.topic`, `uavterrain.sim`")
    problems = param_key_problems(text, PARAMS)
    assert len(problems) == 3, problems


def test_stage_check_catches_an_unmentioned_stage() -> None:
    assert stages_not_mentioned("`simulate` and train", ["simulate", "train"]) == ["train"]


def test_stage_table_check_catches_a_stale_row() -> None:
    stages = {"sync": {"deps": ["notebooks/03_sync.py", "data/raw"], "params": ["sync", "robot"]},
              "train": {"deps": ["notebooks/06_training.py"], "params": ["train"]}}
    good = "| `sync` | `notebooks/03_sync.py` | `sync`, `robot` | x |\n"
    assert stage_table_problems(good, {"sync": stages["sync"]}) == []
    stale = ("| `sync` | `notebooks/03_sync.py` | `sync` | x |\n"
             "| `train` | `notebooks/06.py` | `train` |\n")
    assert len(stage_table_problems(stale, stages)) == 2
    assert stage_table_problems(good, stages) == ["train: no row"]


def test_results_block_check() -> None:
    assert results_block(f"a\n{RESULTS_START}\nx\ny\n{RESULTS_END}\n") == ["x", "y"]
    with pytest.raises(ValueError):
        results_block(f"{RESULTS_END}\n{RESULTS_START}\n")
    with pytest.raises(ValueError):
        results_block("no markers\n")
