"""Small value checks shared by the problem dataclasses; each raises a one-line ProblemError."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from coordplan.errors import ProblemError


def finite(field: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(field, value, "expected a number")
    v = float(value)
    if not math.isfinite(v):
        raise ProblemError(field, value, "must be finite (not NaN or infinite)")
    return v


def positive(field: str, value: Any) -> float:
    """A finite float > 0."""
    v = finite(field, value)
    if v <= 0.0:
        raise ProblemError(field, value, "must be > 0")
    return v


def non_negative(field: str, value: Any) -> float:
    """A finite float >= 0."""
    v = finite(field, value)
    if v < 0.0:
        raise ProblemError(field, value, "must be >= 0")
    return v


def in_range(field: str, value: Any, lo: float, hi: float, unit: str = "") -> float:
    """A finite float in the closed range [lo, hi]."""
    v = finite(field, value)
    if not lo <= v <= hi:
        raise ProblemError(field, value, f"must be in [{lo:g}, {hi:g}]{(' ' + unit) if unit else ''}")
    return v


def positive_int(field: str, value: Any, lo: int = 1, hi: int | None = None) -> int:
    """An integer in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProblemError(field, value, "expected an integer")
    if value < lo or (hi is not None and value > hi):
        rng = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ProblemError(field, value, f"must be an integer {rng}")
    return int(value)


def vector(field: str, value: Any, n: int) -> tuple[float, ...]:
    """A sequence of ``n`` finite floats."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
        raise ProblemError(field, value, f"expected a list of {n} numbers")
    return tuple(finite(f"{field}[{i}]", x) for i, x in enumerate(value))
