"""Reading ``params.yaml``, the one source of truth for every stage's parameters.

Under the pipeline (``uavterrain.core.runner``) a notebook is told which sections its DVC stage
declares, and :func:`load_section` refuses any other: a notebook cannot depend on a parameter that
DVC does not track for it.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from uavterrain.core import paths
from uavterrain.core.errors import CoreError

DECLARED_ENV = "UAVTERRAIN_STAGE_PARAMS"


class ParamsError(CoreError, ValueError):
    """A parameter file or section is missing, malformed or not declared for the stage."""


def read_yaml_mapping(path: str | os.PathLike, error: type[Exception] = ParamsError
                      ) -> dict[str, Any]:
    """The mapping a YAML file holds; an unreadable file, bad YAML or another type of document
    is an ``error`` naming the file."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise error(f"cannot read {path}: {err}") from err
    except yaml.YAMLError as err:
        raise error(f"{path} is not valid YAML: {err}") from err
    if not isinstance(doc, dict):
        raise error(f"{path} must hold a mapping, got {type(doc).__name__}")
    return doc


def load_params(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Load ``params.yaml`` (from the project root unless ``path`` is given)."""
    return read_yaml_mapping(path if path is not None else paths.project_path("params.yaml"))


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


def unknown_keys(base: Mapping[str, Any], override: Mapping[str, Any],
                 prefix: str = "") -> list[str]:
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


# -- reading a section into a stage's config dataclass ----------------------------------------
# Every stage validates its section the same way, and names the dotted key in the error; each
# passes its own error class so that a caller catches one error per subpackage.

def read_value(section: Any, key: str, where: str, error: type[Exception] = ParamsError) -> Any:
    """``section[key]``; a missing key or a section that is not a mapping is an ``error``."""
    if not isinstance(section, Mapping) or key not in section:
        raise error(f"params: missing key {where}.{key}")
    return section[key]


def read_number(section: Any, key: str, where: str, *, low: float | None = 0.0,
                high: float | None = None, strict_low: bool = True, integer: bool = False,
                error: type[Exception] = ParamsError) -> Any:
    """``section[key]`` as a float (or int), within ``(low, high]`` (``[low, high]`` when not
    ``strict_low``; ``None`` leaves a side open). Booleans are refused: YAML's ``true`` is not 1.

    >>> read_number({"size_m": 1.5}, "size_m", "patches.patch")
    1.5
    >>> read_number({"size_m": 0}, "size_m", "patches.patch")
    Traceback (most recent call last):
    ...
    uavterrain.core.params.ParamsError: params patches.patch.size_m must be > 0.0, got 0
    """
    value = read_value(section, key, where, error)
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind):
        what = "an integer" if integer else "a number"
        raise error(f"params {where}.{key} must be {what}, got {value!r}")
    if low is not None and (value <= low if strict_low else value < low):
        raise error(f"params {where}.{key} must be {'>' if strict_low else '>='} {low}, "
                    f"got {value!r}")
    if high is not None and value > high:
        raise error(f"params {where}.{key} must be <= {high}, got {value!r}")
    return int(value) if integer else float(value)


def read_vector(section: Any, key: str, where: str, size: int,
                error: type[Exception] = ParamsError) -> tuple[float, ...]:
    """``section[key]`` as ``size`` finite numbers, e.g. a position or roll-pitch-yaw angles.

    >>> read_vector({"rpy_deg": [90, 0, 0]}, "rpy_deg", "ingest.imu", 3)
    (90.0, 0.0, 0.0)
    """
    value = read_value(section, key, where, error)
    if (not isinstance(value, (list, tuple)) or len(value) != size
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise error(f"params {where}.{key} must be {size} finite numbers, got {value!r}")
    return tuple(float(v) for v in value)


def read_choice(section: Any, key: str, where: str, options: tuple[str, ...],
                error: type[Exception] = ParamsError) -> str:
    """``section[key]``, one of ``options``."""
    value = read_value(section, key, where, error)
    if value not in options:
        raise error(f"params {where}.{key} must be one of {list(options)}, got {value!r}")
    return str(value)


def require_keys(section: Any, keys: tuple[str, ...], where: str,
                 error: type[Exception] = ParamsError) -> Mapping[str, Any]:
    """``section`` itself, when it holds exactly ``keys`` (a typo is an error, not a default).

    >>> require_keys({"a": 1, "c": 2}, ("a", "b"), "demo")  # doctest: +NORMALIZE_WHITESPACE
    Traceback (most recent call last):
    ...
    uavterrain.core.params.ParamsError: params demo must hold exactly ['a', 'b']:
    unknown keys ['c'], missing keys ['b']
    """
    if not isinstance(section, Mapping):
        raise error(f"params {where} must be a mapping, got {type(section).__name__}")
    unknown, missing = sorted(set(section) - set(keys)), [k for k in keys if k not in section]
    if unknown or missing:
        raise error(f"params {where} must hold exactly {list(keys)}: unknown keys {unknown}, "
                    f"missing keys {missing}")
    return section
