"""A package's public names loaded on first use (PEP 562): ``coordplan.manipulator``,
``coordplan.fixture`` and ``coordplan.pipeline`` import their modules only when one of their names
is read, so a light submodule (settings, defaults) does not load the solvers (tests/test_startup.py)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any


def lazy_names(package: str, where: Mapping[str, str], public: Sequence[str], namespace: Mapping[str, Any]
               ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The package's ``__getattr__`` and ``__dir__``.

    Args:
        package: The package's name (``__name__``).
        where: Public name -> the submodule (relative to the package) that defines it.
        public: The package's ``__all__``.
        namespace: The package's ``globals()``.
    """

    def __getattr__(name: str) -> Any:
        if name in where:
            return getattr(importlib.import_module(f"{package}.{where[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*namespace, *public})

    return __getattr__, __dir__


__all__ = ["lazy_names"]
