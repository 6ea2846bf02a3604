"""Whether a stage's notebook recomputes its outputs or reads the ones DVC says are current.

Every stage notebook has a ``recompute`` parameter (:data:`RECOMPUTE`) in its parameters cell,
beside the ``params.yaml`` sections it reads. It is a runner parameter, not a DVC param:

* under the pipeline, :mod:`uavterrain.core.runner` passes ``recompute=True``: the notebook
  computes and writes everything its stage declares;
* opened in JupyterLab it keeps its default, ``False``: :func:`require_current_or_recompute` asks
  DVC whether the stage's outputs match its dependencies, params and command
  (``dvc status <stage>``), says so, and the notebook reads those outputs instead of recomputing
  them. When they are stale or missing it stops with :class:`StaleStageError`, which names the
  stage and the command that brings it up to date.

So exploring never writes a DVC-tracked file: a notebook guards its expensive or writing calls
with ``if recompute:`` and saves figures with ``save_figure(fig, name, write=recompute)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from uavterrain.core import paths
from uavterrain.core.errors import CoreError

#: the runner parameter every stage notebook declares in its parameters cell
RECOMPUTE = "recompute"


class StaleStageError(CoreError, RuntimeError):
    """A stage's outputs do not match its dependencies (or are missing): ``dvc repro`` it."""

    def __init__(self, stage: str, changes: list[Any]) -> None:
        self.stage = stage
        self.changes = list(changes)
        detail = describe_changes(self.changes)
        super().__init__(f"outputs of stage {stage} are stale or missing: run dvc repro {stage}"
                         + (f" (dvc status: {detail})" if detail else ""))


class StageStatusError(CoreError, RuntimeError):
    """DVC could not tell a stage's status (no such stage, not a DVC repository, ...)."""


def stage_status(stage: str, root: Path | None = None) -> list[Any]:
    """DVC's status entries for ``stage`` alone (``dvc status <stage>``); empty when current.

    An entry is what ``dvc status --json`` lists, e.g. ``{"changed deps": {"data/raw":
    "modified"}}``, ``{"changed outs": {"figures/x.png": "deleted"}}`` or ``"changed command"``.
    Upstream stages are not checked: a stage is current when its outputs match the dependencies
    as they are now.
    """
    from dvc.exceptions import DvcException
    from dvc.repo import Repo

    root = Path(root) if root is not None else paths.find_root()
    # DVC resolves a bare stage name against the current directory's dvc.yaml: name the file
    target = f"{root / paths.ROOT_MARKER}:{stage}"
    try:
        with Repo(str(root)) as repo:
            status = repo.status(targets=[target])
    except DvcException as err:
        raise StageStatusError(f"DVC cannot tell the status of stage {stage!r} in {root}: "
                               f"{err}") from err
    return [entry for entries in status.values() for entry in entries]


def stage_is_current(stage: str, root: Path | None = None) -> bool:
    """Whether DVC finds ``stage``'s outputs up to date with its deps, params and command."""
    return not stage_status(stage, root)


def require_current_or_recompute(stage: str, recompute: bool, root: Path | None = None) -> bool:
    """The first call of a stage notebook: return ``recompute``, after checking the outputs.

    With ``recompute`` (the pipeline) nothing is checked: the notebook writes the outputs. Without
    it (JupyterLab) the stage's outputs must be current, or :class:`StaleStageError` is raised
    (``outputs of stage <stage> are stale or missing: run dvc repro <stage>``); the message
    printed says which case holds, so it is the notebook's first output.
    """
    if not isinstance(recompute, bool):
        raise TypeError(f"{RECOMPUTE} must be True or False, got {recompute!r}")
    if recompute:
        print(f"{stage}: {RECOMPUTE}=True: computing the stage's outputs and writing them")
        return True
    changes = stage_status(stage, root)
    if changes:
        raise StaleStageError(stage, changes)
    print(f"{stage}: the stage's outputs are current (dvc status {stage}: up to date). "
          f"{RECOMPUTE}=False: this notebook reads them instead of recomputing, and writes "
          f"nothing. To recompute: dvc repro {stage}")
    return False


def describe_changes(changes: list[Any]) -> str:
    """One line from DVC status entries.

    >>> describe_changes([{"changed deps": {"data/raw": "modified"}}, "changed command"])
    'changed deps: data/raw modified; changed command'
    """
    parts = []
    for entry in changes:
        if not isinstance(entry, dict):
            parts.append(str(entry))
            continue
        for kind, items in entry.items():
            if isinstance(items, dict):
                listed = ", ".join(f"{path} {_state(state)}" for path, state in items.items())
                parts.append(f"{kind}: {listed}")
            else:
                parts.append(f"{kind}: {items}")
    return "; ".join(parts)


def _state(state: Any) -> str:
    if isinstance(state, dict):  # params: {"params.yaml": {"sim.scale": "modified"}}
        return "(" + ", ".join(f"{k} {v}" for k, v in state.items()) + ")"
    return str(state)
