"""HiGHS behind cvxpy, without its banner: the library prints nothing of its own.

HiGHS writes a copyright banner to the process's standard output (C level) the first time a
``Highs`` object is made, whatever the options. :func:`quiet_highs` makes that first object
with file descriptor 1 pointed at /dev/null, once per process.
"""

from __future__ import annotations

import functools
import os
import sys


@functools.lru_cache(maxsize=1)
def quiet_highs() -> None:
    """Swallow the HiGHS banner (idempotent)."""
    try:
        import highspy
    except ImportError:  # pragma: no cover - highspy is a dependency
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
