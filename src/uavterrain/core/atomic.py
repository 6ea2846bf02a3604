"""Writing a folder all or nothing: a hidden scratch sibling, swapped into place when complete.

A folder that exists under its real name is therefore always complete; a crash leaves at most a
hidden ``.<name>.*.partial`` sibling, which session discovery skips.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def staged_folder(target: Path | str) -> Iterator[Path]:
    """Yield an empty scratch folder beside ``target``; on success it becomes ``target``.

    An existing ``target`` is replaced only once the new one is complete (and restored if the
    swap itself fails); on any error the scratch folder is removed and the error propagates.

    >>> import tempfile, pathlib
    >>> base = pathlib.Path(tempfile.mkdtemp())
    >>> with staged_folder(base / "out") as scratch:
    ...     _ = (scratch / "a.txt").write_text("done")
    >>> sorted(p.name for p in base.iterdir()), (base / "out" / "a.txt").read_text()
    (['out'], 'done')
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial",
                                    dir=target.parent))
    try:
        yield scratch
        if target.exists():
            old = scratch.with_name(scratch.name + ".old")
            target.rename(old)
            try:
                scratch.rename(target)
            except BaseException:
                old.rename(target)  # put the previous, complete folder back
                raise
            shutil.rmtree(old)
        else:
            scratch.rename(target)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
