"""Plant scale: many jobs planned on a Dask cluster (``coordplan batch``) and layout studies over
them (``coordplan study``); docs/batch.md.

The one-call API is ``coordplan.batch(jobs, out, ...)`` and ``coordplan.study(...)`` (plain
functions of coordplan/api.py; the package is named ``plant``, not ``batch``, so that importing it
never replaces the function ``coordplan.batch``). Its names load on first use, so that the command
line's parser stays light (no pyarrow or dask until a batch runs).
"""

import importlib
from typing import Any

#: The package's names and the submodules that hold them.
_NAMES = {
    "JobSpec": "jobs", "discover": "jobs", "BatchResult": "runner", "BatchSettings": "runner",
    "run_batch": "runner", "Outcome": "task", "StudyResult": "study", "run_study": "study",
    "Variant": "variants", "parse_vary": "variants",
}


def __getattr__(name: str) -> Any:  # module attribute, loaded on first use
    if name in _NAMES:
        return getattr(importlib.import_module(f"coordplan.plant.{_NAMES[name]}"), name)
    raise AttributeError(f"module 'coordplan.plant' has no attribute {name!r}")


__all__ = sorted(_NAMES)
