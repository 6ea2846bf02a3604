"""Profiles: named sets of parameter overrides in ``profiles/<name>.yaml``.

A profile holds only the keys that differ from ``params.yaml``. ``uavterrain-profile apply NAME``
merges it into ``params.yaml`` (comments kept) so that ``dvc repro`` and ``dvc params diff`` see
exactly what ran; ``uavterrain-profile reset`` restores the committed default.

    make repro PROFILE=paper        # = uavterrain-profile apply paper && dvc repro
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from ruamel.yaml import YAML

from uavterrain.core import paths
from uavterrain.core.params import ParamsError, deep_merge, load_params, unknown_keys

HEADER = "# profile: "


class ProfileError(ParamsError):
    """A profile is missing, malformed, names unknown keys, or cannot be applied."""


def profile_path(name: str, root: Path | None = None) -> Path:
    return paths.project_path("profiles", f"{name}.yaml", root=root)


def load_profile(name: str, root: Path | None = None) -> dict[str, Any]:
    """Load ``profiles/<name>.yaml`` and check every key exists in ``params.yaml``."""
    path = profile_path(name, root)
    if not path.is_file():
        available = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ProfileError(f"no profile {name!r} ({path}); available: {available}")
    with open(path, encoding="utf-8") as stream:
        override = yaml.safe_load(stream) or {}
    if not isinstance(override, dict):
        raise ProfileError(f"{path} must hold a mapping of sections")
    base = load_params(paths.project_path("params.yaml", root=root))
    unknown = unknown_keys(base, override)
    if unknown:
        raise ProfileError(f"{path} sets keys that params.yaml does not have: {unknown}")
    return override


def profile_params(name: str, root: Path | None = None) -> dict[str, Any]:
    """``params.yaml`` with profile ``name`` merged in, without writing anything."""
    base = load_params(paths.project_path("params.yaml", root=root))
    if name == "default":
        return base
    return deep_merge(base, load_profile(name, root))


def _merge_roundtrip(target: Any, override: Mapping[str, Any]) -> None:
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(target.get(key), Mapping):
            _merge_roundtrip(target[key], value)
        else:
            target[key] = value


def apply_profile(name: str, root: Path | None = None, force: bool = False) -> Path:
    """Write ``params.yaml`` with profile ``name`` merged in; return its path."""
    params_file = paths.project_path("params.yaml", root=root)
    text = params_file.read_text(encoding="utf-8")
    if text.startswith(HEADER) and not force:
        applied = text.splitlines()[0][len(HEADER):].split()[0]
        raise ProfileError(
            f"params.yaml already has profile {applied!r} applied; run `uavterrain-profile reset` "
            "first (or pass --force to stack profiles)"
        )
    override = load_profile(name, root)
    rt = YAML()
    rt.preserve_quotes = True
    document = rt.load(text)
    _merge_roundtrip(document, override)
    out = io.StringIO()
    rt.dump(document, out)
    header = f"{HEADER}{name} (applied onto the default; `uavterrain-profile reset` restores it)\n"
    params_file.write_text(header + out.getvalue(), encoding="utf-8")
    return params_file


def reset_params(root: Path | None = None) -> None:
    """Restore the committed ``params.yaml``."""
    root = root or paths.find_root()
    try:
        subprocess.run(["git", "checkout", "HEAD", "--", "params.yaml"], cwd=root, check=True)
    except (OSError, subprocess.CalledProcessError) as err:
        raise ProfileError(f"could not restore params.yaml from git in {root}: {err}") from err


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="uavterrain-profile", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    apply = sub.add_parser("apply", help="merge profiles/NAME.yaml into params.yaml")
    apply.add_argument("name")
    apply.add_argument("--force", action="store_true", help="apply on top of another profile")
    sub.add_parser("reset", help="restore the committed params.yaml")
    show = sub.add_parser("show", help="print params.yaml with the profile merged in")
    show.add_argument("name")
    args = parser.parse_args(argv)
    try:
        if args.command == "apply":
            path = apply_profile(args.name, force=args.force)
            print(f"applied profile {args.name!r} to {path}")
        elif args.command == "reset":
            reset_params()
        else:
            yaml.safe_dump(profile_params(args.name), sys.stdout, sort_keys=False)
    except ParamsError as err:
        print(f"uavterrain-profile: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
