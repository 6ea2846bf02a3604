"""Which parts of ``src/uavterrain`` a notebook really runs: its transitive import graph.

Importing ``uavterrain.a.b`` executes ``uavterrain/__init__.py``, ``uavterrain/a/__init__.py`` and
``uavterrain/a/b.py``, and then whatever each of those imports, lazily inside a function or not. A
DVC stage must depend on every top-level subpackage that closure touches, and on nothing else of
the package, or ``dvc repro`` skips a stage whose code changed (or re-runs one whose did not).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = "uavterrain"


def imported_modules(source: str, module: str | None = None,
                     is_package: bool = False) -> set[str]:
    """Dotted names of the project modules that ``source`` imports, anywhere in its body.

    ``from pkg import name`` yields ``pkg`` and ``pkg.name`` (a submodule or an attribute: the
    caller keeps what exists). Relative imports resolve against ``module``.
    """
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = (module or "").split(".")
                anchor = parts if is_package else parts[:-1]
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if name == PACKAGE or name.startswith(PACKAGE + ".")}


def module_file(src: Path, dotted: str) -> Path | None:
    """The file that defines module ``dotted`` under ``src``, or ``None`` (an attribute)."""
    base = src.joinpath(*dotted.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def import_closure(src: Path, roots: set[str]) -> set[Path]:
    """Every project file executed when the modules ``roots`` are imported."""
    seen: set[Path] = set()
    stack = sorted(roots)
    while stack:
        dotted = stack.pop()
        parts = dotted.split(".")
        # a module's parent packages run first
        for k in range(1, len(parts) + 1):
            name = ".".join(parts[:k])
            path = module_file(src, name)
            if path is None or path in seen:
                continue
            seen.add(path)
            stack.extend(imported_modules(path.read_text(), name, path.name == "__init__.py"))
    return seen


def stage_units(src: Path, notebook_source: str) -> set[str]:
    """The dependency units a notebook runs: ``src/uavterrain/<subpackage>`` folders, and
    ``src/uavterrain/__init__.py`` itself (paths relative to the repository)."""
    units = set()
    for path in import_closure(src, imported_modules(notebook_source)):
        rel = path.relative_to(src)
        top = rel.parts[1] if len(rel.parts) > 2 else rel.name
        units.add(f"src/{PACKAGE}/{top}")
    return units
