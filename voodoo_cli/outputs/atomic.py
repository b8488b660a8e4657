"""Write files so that an interrupted run never leaves a half-written output.

Everything goes to `NAME.partial` beside the target and is renamed over it only when complete
(`os.replace` is atomic on one file system). On an exception the partial file is removed.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from voodoo_cli.errors import ExportError

__all__ = ["atomic_output", "partial_path"]


def partial_path(target: Path) -> Path:
    return target.with_name(target.name + ".partial")


@contextlib.contextmanager
def atomic_output(target: str | os.PathLike[str], mode: str = "w", **open_kw) -> Iterator[IO]:
    """Open `target.partial` for writing; rename it to `target` when the block ends cleanly."""
    target = Path(target)
    tmp = partial_path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if "b" not in mode:
            open_kw.setdefault("encoding", "utf-8")
            open_kw.setdefault("newline", "")
        handle = open(tmp, mode, **open_kw)
    except OSError as exc:
        raise ExportError(f"cannot write: {exc.strerror or exc}", path=target) from exc
    try:
        with handle:
            yield handle
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
