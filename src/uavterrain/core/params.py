"""Reading ``params.yaml``, the one source of truth for every stage's parameters.

Under the pipeline (``uavterrain.core.runner``) a notebook is told which sections its DVC stage
declares, and :func:`load_section` refuses any other: a notebook cannot depend on a parameter that
DVC does not track for it.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from uavterrain.core import paths

DECLARED_ENV = "UAVTERRAIN_STAGE_PARAMS"


class ParamsError(ValueError):
    """A parameter file or section is missing, malformed or not declared for the stage."""


def load_params(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Load ``params.yaml`` (from the project root unless ``path`` is given)."""
    path = Path(path) if path is not None else paths.project_path("params.yaml")
    try:
        with open(path, encoding="utf-8") as stream:
            params = yaml.safe_load(stream)
    except OSError as err:
        raise ParamsError(f"cannot read parameters {path}: {err}") from err
    except yaml.YAMLError as err:
        raise ParamsError(f"{path} is not valid YAML: {err}") from err
    if not isinstance(params, dict):
        raise ParamsError(f"{path} must hold a mapping of sections, got {type(params).__name__}")
    return params


def declared_sections() -> set[str] | None:
    """Sections the running DVC stage declares, or ``None`` outside the pipeline."""
    value = os.environ.get(DECLARED_ENV)
    if value is None:
        return None
    return {name for name in value.split(",") if name}


def load_section(name: str, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Return a deep copy of one top-level section of ``params.yaml``.

    Raises :class:`ParamsError` when the section is absent, or when the notebook runs as a DVC
    stage that does not declare it under ``params:``.
    """
    declared = declared_sections()
    if declared is not None and name not in declared:
        raise ParamsError(
            f"section {name!r} is not declared in this stage's params in dvc.yaml "
            f"(declared: {sorted(declared)})"
        )
    params = load_params(path)
    if name not in params:
        raise ParamsError(f"params.yaml has no section {name!r}")
    return copy.deepcopy(params[name])


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``base`` with ``override`` merged in; mappings merge, everything else replaces.

    >>> deep_merge({"sim": {"scale": 4, "seed": 1}}, {"sim": {"scale": 1}})
    {'sim': {'scale': 1, 'seed': 1}}
    """
    merged = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def unknown_keys(base: Mapping[str, Any], override: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys of ``override`` that ``base`` does not have (a profile's typos).

    >>> unknown_keys({"sim": {"scale": 4}}, {"sim": {"scael": 1}})
    ['sim.scael']
    """
    missing = []
    for key, value in override.items():
        dotted = f"{prefix}{key}"
        if key not in base:
            missing.append(dotted)
        elif isinstance(value, Mapping) and isinstance(base[key], Mapping):
            missing.extend(unknown_keys(base[key], value, prefix=f"{dotted}."))
    return missing
