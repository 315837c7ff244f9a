"""The plan format's polynomial surface (docs/plan_format.md), evaluated: one definition of its
monomials' order and variables for every reader of a plan file (the validator, the 3D view, the
report), so that they cannot disagree about what the file says.

The planner fits and writes the polynomial (coordplan.problem.surface); this module only reads it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def monomials(degree: int) -> list[tuple[int, int]]:
    """The exponents (i, j) of ``u^i v^j`` in the file's coefficient order: by total degree, then
    i descending."""
    return [(i, d - i) for d in range(degree + 1) for i in range(d, -1, -1)]


def polynomial_height(centre_mm: Sequence[float], scale_mm: float, degree: int, coefficients_mm: Sequence[float],
                      x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """The surface's top z at (x, y) [mm]: ``sum c_k u^i v^j``, ``u = (x - x0)/scale``,
    ``v = (y - y0)/scale``.

    Args:
        centre_mm: (x0, y0) [mm].
        scale_mm: The scale [mm].
        degree: The polynomial's total degree.
        coefficients_mm: One coefficient per monomial, in :func:`monomials`' order [mm].
        x, y: Where [mm] (arrays broadcast together).
    """
    x0, y0 = centre_mm
    u, v = (np.asarray(x, dtype=float) - x0) / scale_mm, (np.asarray(y, dtype=float) - y0) / scale_mm
    out = np.zeros(np.broadcast(u, v).shape)
    for c, (i, j) in zip(coefficients_mm, monomials(degree)):
        out = out + c * u**i * v**j
    return out


__all__ = ["monomials", "polynomial_height"]
