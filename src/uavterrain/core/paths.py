"""Project paths, resolved from the project root rather than the current directory.

The root is the first directory holding ``dvc.yaml`` found, in order, from ``$UAVTERRAIN_ROOT``,
from the current directory upward, and from this file upward. A notebook therefore finds the same
files whether JupyterLab started it in ``notebooks/`` or DVC started it in the repository root.
"""

from __future__ import annotations

import os
from pathlib import Path

from uavterrain.core.errors import CoreError

ROOT_MARKER = "dvc.yaml"


class ProjectRootError(CoreError, RuntimeError):
    """No directory holding ``dvc.yaml`` was found."""


def _search_upward(start: Path) -> Path | None:
    for candidate in (start, *start.parents):
        if (candidate / ROOT_MARKER).is_file():
            return candidate
    return None


def find_root() -> Path:
    """Return the project root (the directory holding ``dvc.yaml``)."""
    env = os.environ.get("UAVTERRAIN_ROOT")
    if env:
        root = Path(env).resolve()
        if not (root / ROOT_MARKER).is_file():
            raise ProjectRootError(f"UAVTERRAIN_ROOT={env} holds no {ROOT_MARKER}")
        return root
    for start in (Path.cwd().resolve(), Path(__file__).resolve().parent):
        found = _search_upward(start)
        if found is not None:
            return found
    raise ProjectRootError(
        f"no {ROOT_MARKER} above {Path.cwd()} or {Path(__file__).parent}; set UAVTERRAIN_ROOT"
    )


def __getattr__(name: str) -> Path:
    # ``paths.ROOT`` is looked up on each access, so a test or the notebook runner that sets
    # ``$UAVTERRAIN_ROOT`` is honoured without re-importing.
    if name == "ROOT":
        return find_root()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def project_path(*parts: str | os.PathLike, root: Path | None = None) -> Path:
    """Join ``parts`` onto the project root (or onto ``root`` when given)."""
    return Path(root or find_root()).joinpath(*parts)


def data_dir(root: Path | None = None) -> Path:
    return project_path("data", root=root)


#: where the ``simulate`` stage writes its recordings (a DVC output: never put your own there)
SIMULATED_RAW_DIR = "data/raw"


def raw_dir(root: Path | None = None) -> Path:
    """The recordings every stage reads: params.yaml's ``data.raw_dir``, from the root.

    ``data/raw`` is the simulator's; a lab's own live where no stage writes (``data/recordings``).
    """
    from uavterrain.core.params import ParamsError, read_yaml_mapping  # params imports paths

    params_file = project_path("params.yaml", root=root)
    section = read_yaml_mapping(params_file).get("data")
    value = section.get("raw_dir") if isinstance(section, dict) else None
    if not (isinstance(value, str) and value.strip()):
        raise ParamsError(f"{params_file}: data.raw_dir must name the recordings folder "
                          f"(relative to the project root), got {value!r}")
    folder = Path(value.strip())
    if folder.is_absolute() or ".." in folder.parts:
        raise ParamsError(f"{params_file}: data.raw_dir must lie inside the project (DVC tracks "
                          f"it there), got {value!r}")
    return project_path(folder, root=root)


def reads_simulation(root: Path | None = None) -> bool:
    """True when the stages read the simulator's recordings (``data.raw_dir: data/raw``)."""
    return raw_dir(root) == project_path(SIMULATED_RAW_DIR, root=root)


def figures_dir(root: Path | None = None) -> Path:
    return project_path("figures", root=root)


def results_dir(root: Path | None = None) -> Path:
    return project_path("results", root=root)
