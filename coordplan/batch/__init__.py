"""Plant scale: many jobs planned on a Dask cluster (``coordplan batch``) and layout studies over
them (``coordplan study``); docs/batch.md.

The package is also the one-call API's ``coordplan.batch(jobs, out, ...)``: calling it calls
``coordplan.api.batch`` (this module is callable, as coordplan.plan is); type-checked code calls
``coordplan.api.batch``. Its names load on first use, so that the command line's parser stays light
(no pyarrow or dask until a batch runs).
"""

import importlib
import sys
import types
from typing import Any

#: The package's names and the submodules that hold them.
_NAMES = {
    "JobSpec": "jobs", "discover": "jobs", "BatchResult": "runner", "BatchSettings": "runner",
    "run_batch": "runner", "Outcome": "task", "StudyResult": "study", "run_study": "study",
    "Variant": "variants", "parse_vary": "variants",
}


class _CallableBatchModule(types.ModuleType):
    """``coordplan.batch(...)``: the one-call API (coordplan.api.batch)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:  # forwards to coordplan.api.batch
        from coordplan.api import batch

        return batch(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name in _NAMES:
            return getattr(importlib.import_module(f"coordplan.batch.{_NAMES[name]}"), name)
        raise AttributeError(f"module 'coordplan.batch' has no attribute {name!r}")


sys.modules[__name__].__class__ = _CallableBatchModule

__all__ = sorted(_NAMES)
