"""Points against the sheet's outline: inside it, and how far from its edge (shapely)."""

from __future__ import annotations

import numpy as np
import shapely


def inside_with_margin(outline: np.ndarray, pts: np.ndarray, margin: float) -> np.ndarray:
    """Vectorised: points inside the polygon and at least ``margin`` from every edge [mm].

    Args:
        outline: (m, 2) polygon vertices, either orientation [mm].
        pts: (k, 2) points [mm].
        margin: Smallest distance to the outline [mm].

    Returns:
        (k,) bool mask.
    """
    poly = shapely.Polygon(np.asarray(outline, dtype=float))
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    inside = shapely.contains_xy(poly, pts[:, 0], pts[:, 1])
    dist = shapely.distance(poly.exterior, shapely.points(pts))
    return np.asarray(inside & (dist >= margin), dtype=bool)


__all__ = ["inside_with_margin"]
