"""A scratch copy of the project with some params changed, and DVC run in it (for the scripts
that compare runs: the honesty control, the seeds). The copy holds the tracked and untracked,
not ignored files of the project, as a fresh clone with local edits would; not its data."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from uavterrain.core.profiles import apply_profile

__all__ = ["copy_project", "run_dvc", "set_param"]


def _project_files(root: Path) -> list[str]:
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=root,
                            check=True, capture_output=True).stdout.decode()
    return [p for p in listed.split("\0") if p and (root / p).is_file()]


def set_param(params: dict, assignment: str) -> None:
    """Apply ``dotted.key=value`` (value parsed as YAML) to ``params`` in place."""
    key, sep, value = assignment.partition("=")
    if not sep:
        raise SystemExit(f"expected KEY=VALUE, got {assignment!r}")
    *parents, leaf = key.split(".")
    node = params
    for part in parents:
        if not isinstance(node.get(part), dict):
            raise SystemExit(f"params.yaml has no section {key.rsplit('.', 1)[0]!r}")
        node = node[part]
    node[leaf] = yaml.safe_load(value)


def copy_project(root: Path, workdir: Path, assignments: list[str],
                 profile: str | None = None) -> None:
    """Replace ``workdir`` by a copy of the project at ``root``: ``profile`` applied first, then
    each ``KEY=VALUE`` of ``assignments``; a git repository of its own, so DVC runs there."""
    if workdir.exists():
        shutil.rmtree(workdir)
    for rel in _project_files(root):
        target = workdir / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)
    if profile:
        apply_profile(profile, workdir)
    params_path = workdir / "params.yaml"
    params = yaml.safe_load(params_path.read_text(encoding="utf-8"))
    for assignment in assignments:
        set_param(params, assignment)
    params_path.write_text(yaml.safe_dump(params, sort_keys=False, allow_unicode=True),
                           encoding="utf-8")
    for command in (["git", "init", "-q"], ["git", "add", "-A"],
                    ["git", "-c", "user.name=copy", "-c", "user.email=copy@localhost", "commit",
                     "-q", "-m", "scratch copy: " + " ".join(assignments)]):
        subprocess.run(command, cwd=workdir, check=True)


def run_dvc(workdir: Path, *targets: str) -> None:
    """``dvc repro [targets]`` in ``workdir`` with this environment's DVC and Python."""
    bin_dir = Path(sys.executable).parent
    env = {k: v for k, v in os.environ.items() if k != "UAVTERRAIN_ROOT"}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    # the environment's editable install points at the original's src/; the copy runs its own
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(workdir / "src"),
                                                      env.get("PYTHONPATH")]))
    subprocess.run([str(bin_dir / "dvc"), "repro", *targets], cwd=workdir, check=True, env=env)
