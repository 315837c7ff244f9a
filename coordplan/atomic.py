"""One way to write a file so that it is never seen half-written."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


def temporary_beside(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to a hidden temporary beside ``path`` and return it (rename it into place)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    if isinstance(data, str):
        tmp.write_text(data)
    else:
        tmp.write_bytes(data)
    return tmp


def write_atomic(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary beside it and a rename."""
    path = Path(path)
    os.replace(temporary_beside(path, data), path)
    return path


@contextlib.contextmanager
def writing(path: Path) -> Iterator[Path]:
    """A hidden temporary beside ``path`` for a writer that takes a file name (matplotlib, a GIF
    encoder), renamed into place when the block ends without an error (removed when it raises).

    The temporary keeps ``path``'s suffix, so writers that choose the format by it still do.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        yield tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)


__all__ = ["temporary_beside", "write_atomic", "writing"]
