"""The sheet's top surface as a smooth height field z = h(x, y), for the planners.

A bivariate polynomial in normalised coordinates, ``h = sum c_ij u^i v^j`` with
``u = (x - x0) / scale``, ``v = (y - y0) / scale`` and ``i + j <= degree``; a flat sheet is the
degree-0 polynomial. It is smooth everywhere, so the NLP's clearance rows and the IK's clearance
residuals can use it directly, and cheap to evaluate in numpy and CasADi alike.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from coordplan.errors import ProblemError


@functools.lru_cache(maxsize=16)
def monomials(degree: int) -> tuple[tuple[int, int], ...]:
    """Exponents (i, j) with i + j <= degree, in a fixed order (by total degree, then i)."""
    return tuple((i, d - i) for d in range(degree + 1) for i in range(d, -1, -1))


@dataclass(frozen=True)
class PolySurface:
    """z = h(x, y) as a polynomial (see the module docstring).

    Attributes:
        degree: Total degree [-].
        coefficients: One per monomial, in :func:`monomials` order [mm].
        centre: (x0, y0) of the normalisation [mm].
        scale: Normalisation length [mm].
    """

    degree: int
    coefficients: tuple[float, ...]
    centre: tuple[float, float] = (0.0, 0.0)
    scale: float = 1000.0

    def __post_init__(self) -> None:
        if len(self.coefficients) != len(monomials(self.degree)):
            raise ProblemError("sheet.surface", len(self.coefficients),
                               f"a degree-{self.degree} surface needs {len(monomials(self.degree))} coefficients")
        if not np.all(np.isfinite(self.coefficients)):
            raise ProblemError("sheet.surface", self.coefficients, "coefficients must be finite")

    @staticmethod
    def flat(height: float) -> PolySurface:
        """The plane z = height [mm]."""
        return PolySurface(0, (float(height),))

    @property
    def is_flat(self) -> bool:
        """True when the surface is a horizontal plane."""
        return all(c == 0.0 for c in self.coefficients[1:])

    def _uv(self, x: Any, y: Any) -> tuple[Any, Any]:
        return (x - self.centre[0]) / self.scale, (y - self.centre[1]) / self.scale

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """h(x, y) [mm] (numpy, broadcasting)."""
        u, v = self._uv(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        # Each power once (the IK calls this per iteration on a few points: the calls' overhead is
        # its cost); the same products in the same order as sum(c * u**i * v**j).
        up = [u**i for i in range(self.degree + 1)]
        vp = [v**j for j in range(self.degree + 1)]
        return sum(c * up[i] * vp[j] for c, (i, j) in zip(self.coefficients, monomials(self.degree)))

    def gradient(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) [-] (numpy, broadcasting)."""
        u, v = self._uv(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        gx = np.zeros(np.broadcast(u, v).shape)
        gy = np.zeros_like(gx)
        up = [u**i for i in range(self.degree + 1)]
        vp = [v**j for j in range(self.degree + 1)]
        for c, (i, j) in zip(self.coefficients, monomials(self.degree)):
            if i:
                gx = gx + c * i * up[i - 1] * vp[j]
            if j:
                gy = gy + c * j * up[i] * vp[j - 1]
        return gx / self.scale, gy / self.scale

    def symbolic(self, x: Any, y: Any, coefficients: Any = None) -> Any:
        """h(x, y) for CasADi expressions ``x``, ``y`` (with symbolic ``coefficients``, a column of
        as many entries, when the surface is an NLP parameter)."""
        u, v = self._uv(x, y)
        cs = self.coefficients if coefficients is None else [coefficients[k] for k in range(len(self.coefficients))]
        out = 0
        for c, (i, j) in zip(cs, monomials(self.degree)):
            out = out + c * u**i * v**j
        return out

    def normal(self, x: float, y: float) -> np.ndarray:
        """Outward (upward) unit normal at (x, y) [-]."""
        gx, gy = self.gradient(x, y)
        n = np.array([-float(gx), -float(gy), 1.0])
        return n / np.linalg.norm(n)




#: Highest degree tried when fitting a surface to holes [-].
MAX_FIT_DEGREE = 3


@dataclass(frozen=True)
class SurfaceFit:
    """A surface fitted to the holes' heights.

    Attributes:
        surface: The fitted surface.
        rms: Root-mean-square residual of the holes' heights [mm].
        max_residual: Largest residual [mm].
        points: Points it was fitted to [-].
        of: What the points are ("holes", "mesh vertices").
    """

    surface: PolySurface
    rms: float
    max_residual: float
    points: int
    of: str = "holes"

    def describe(self) -> str:
        """One line for people: which fit, on how many holes, how well."""
        what = {0: "a level plane", 1: "a tilted plane", 2: "a quadratic surface", 3: "a cubic surface",
                4: "a quartic surface"}.get(
            self.surface.degree, f"a degree-{self.surface.degree} polynomial surface")
        return (f"{what} (degree {self.surface.degree}) least-squares fitted to the heights of {self.points} {self.of}: "
                f"residual {self.rms:.4f} mm rms, {self.max_residual:.4f} mm at most")


def fit_surface(points: np.ndarray, tolerance: float, max_degree: int = MAX_FIT_DEGREE) -> SurfaceFit:
    """The lowest-degree polynomial surface (degree 0 to ``max_degree``) whose heights match the
    points' within ``tolerance`` [mm]; the best of them when none does. A degree needs at least as
    many points as it has coefficients, and points that are not degenerate for it (full rank).

    Args:
        points: (n, 3) x, y, z [mm].
        tolerance: Largest residual accepted [mm].
        max_degree: Highest degree tried [-].
    """
    P = np.asarray(points, dtype=float)
    centre = (float(P[:, 0].mean()), float(P[:, 1].mean()))
    scale = max(1.0, float(np.ptp(P[:, 0])), float(np.ptp(P[:, 1])))
    best: SurfaceFit | None = None
    for deg in range(max_degree + 1):
        mons = monomials(deg)
        if len(P) < len(mons):
            break
        u, v = (P[:, 0] - centre[0]) / scale, (P[:, 1] - centre[1]) / scale
        A = np.stack([u**i * v**j for i, j in mons], axis=1)
        if np.linalg.matrix_rank(A) < len(mons):
            continue
        c, *_ = np.linalg.lstsq(A, P[:, 2], rcond=None)
        r = A @ c - P[:, 2]
        fit = SurfaceFit(PolySurface(deg, tuple(float(x) for x in c), centre, scale), float(np.sqrt(np.mean(r**2))),
                         float(np.abs(r).max()), len(P))
        if best is None or fit.max_residual < best.max_residual - 1e-12:
            best = fit
        if fit.max_residual <= tolerance:
            return fit
    assert best is not None  # degree 0 always fits
    return best


__all__ = ["MAX_FIT_DEGREE", "PolySurface", "SurfaceFit", "fit_surface", "monomials"]
