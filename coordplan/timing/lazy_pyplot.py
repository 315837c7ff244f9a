"""Defer ``matplotlib.pyplot`` until something uses it.

TOPP-RA imports ``matplotlib.pyplot`` at import time (``toppra.algorithm.algorithm`` and
``toppra.parametrizer``) for its plotting helpers, which coordplan never calls; pyplot and what it
pulls in (the figure and axes machinery, fonts, PIL) were 0.6-1 s of every ``coordplan`` command's
start (issue 27, ``python -X importtime``). Before TOPP-RA is imported, ``sys.modules`` is given a
stand-in for ``matplotlib.pyplot``: TOPP-RA's ``import matplotlib.pyplot as plt`` binds it, and
the first attribute anyone reads from it (the report's figures, ``coordplan/report/``, which set
the Agg backend first) imports the real module and answers from it; the real module then takes
its place in ``sys.modules``.

(:class:`importlib.util.LazyLoader` does not serve: a second ``import matplotlib.pyplot`` reads
the lazy module's ``__spec__`` and so loads it at once, inside TOPP-RA's own import.)
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from typing import Any

PYPLOT = "matplotlib.pyplot"


class _Deferred(types.ModuleType):
    """``matplotlib.pyplot`` until its first use: every missing attribute is the real module's."""

    def __getattr__(self, name: str) -> Any:
        return getattr(_real(), name)


def _real() -> types.ModuleType:
    """The real ``matplotlib.pyplot``, imported (once) in the stand-in's place."""
    if isinstance(sys.modules.get(PYPLOT), _Deferred):
        del sys.modules[PYPLOT]
    return importlib.import_module(PYPLOT)


def defer_pyplot() -> None:
    """Register the stand-in unless ``matplotlib.pyplot`` is imported already or not installed."""
    if PYPLOT in sys.modules:
        return
    try:
        spec = importlib.util.find_spec(PYPLOT)  # imports the (small) matplotlib package itself
    except (ImportError, ValueError):
        return
    if spec is None:
        return
    stub = _Deferred(PYPLOT, "matplotlib.pyplot, imported on first use (coordplan/timing/lazy_pyplot.py)")
    stub.__spec__ = spec
    sys.modules[PYPLOT] = stub


__all__ = ["PYPLOT", "defer_pyplot"]
