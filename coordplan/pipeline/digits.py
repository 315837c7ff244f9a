"""The plan file's rounding of numbers (every float of plan.json: 1e-9 s, mm, rad)."""

from __future__ import annotations

from typing import Any

import numpy as np

#: Decimal places kept in the plan file: 1e-9 s, mm, rad (well inside every tolerance).
DIGITS = 9


def rounded(x: float) -> float:
    """``x`` rounded to DIGITS places (-0.0 written as 0.0)."""
    v = round(float(x), DIGITS)
    return 0.0 if v == 0.0 else v


def rounded_list(a: Any) -> list[Any]:
    """Nested list of floats rounded to DIGITS places (-0.0 written as 0.0)."""
    arr = np.round(np.asarray(a, dtype=float), DIGITS) + 0.0
    return arr.tolist()


__all__ = ["DIGITS", "rounded", "rounded_list"]
