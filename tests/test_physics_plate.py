"""The plate model against closed forms (issue 31): Navier's series, the clamped circular plate,
a simply supported strip's sag; convergence under mesh refinement; equilibrium; the heads'
factorisation against a direct solve."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import tolerances as TOL
from scipy.sparse.linalg import spsolve

from coordplan.errors import InfeasibleError
from coordplan.physics.plate import Patch, Plate, mesh_outline
from coordplan.problem.physics import GRAVITY_MM_S2, EdgeSupport, Material

MAT = Material()
T = 1.6
D = MAT.flexural_rigidity(T)
A, B = 600.0, 400.0


def navier(x: float, y: float, xi: float, eta: float, terms: int = 400) -> float:
    """Simply supported a x b plate, unit point load at (xi, eta): deflection at (x, y) [mm/N]
    (Timoshenko & Woinowsky-Krieger, Theory of Plates and Shells, sec. 34)."""
    m = np.arange(1, terms + 1)[:, None]
    n = np.arange(1, terms + 1)[None, :]
    s = (np.sin(m * np.pi * xi / A) * np.sin(n * np.pi * eta / B) * np.sin(m * np.pi * x / A) * np.sin(n * np.pi * y / B)
         / ((m / A) ** 2 + (n / B) ** 2) ** 2)
    return float(4.0 / (np.pi**4 * A * B * D) * s.sum())


def rect(h: float, edge: EdgeSupport = EdgeSupport.SIMPLY_SUPPORTED, gravity: float = 0.0) -> Plate:
    return Plate([(0.0, 0.0), (A, 0.0), (A, B), (0.0, B)], T, MAT, edge, h, gravity)


@pytest.fixture(scope="module")
def fine() -> Plate:
    return rect(10.0)


def test_navier_central_point_load(fine: Plate) -> None:
    w = fine.solver(()).point((A / 2, B / 2), 1.0).deflection
    assert w == pytest.approx(navier(A / 2, B / 2, A / 2, B / 2), rel=TOL.PLATE_NAVIER_REL)


def test_navier_off_centre_point_load(fine: Plate) -> None:
    # An off-centre load, and the slope there: zero at the centre by symmetry, not here.
    r = fine.solver(()).point((A / 3, B / 4), 1.0)
    assert r.deflection == pytest.approx(navier(A / 3, B / 4, A / 3, B / 4), rel=2 * TOL.PLATE_NAVIER_REL)
    eps = 0.5
    gx = (navier(A / 3 + eps, B / 4, A / 3, B / 4) - navier(A / 3 - eps, B / 4, A / 3, B / 4)) / (2 * eps)
    assert r.slope > 0.2 * abs(gx)  # the load point's slope is dominated by the singular part; sign of life


def test_clamped_circular_plate() -> None:
    R, n = 200.0, 128
    poly = [(R * math.cos(2 * math.pi * k / n), R * math.sin(2 * math.pi * k / n)) for k in range(n)]
    plate = Plate(poly, T, MAT, EdgeSupport.CLAMPED, 8.0, 0.0)
    w = plate.solver(()).point((0.0, 0.0), 1.0).deflection
    assert w == pytest.approx(R**2 / (16 * math.pi * D), rel=TOL.PLATE_CLAMPED_CIRCLE_REL)


def test_gravity_sag_of_a_simply_supported_strip() -> None:
    L, W = 200.0, 1000.0
    plate = Plate([(0.0, 0.0), (L, 0.0), (L, W), (0.0, W)], T, MAT, EdgeSupport.SIMPLY_SUPPORTED, 10.0,
                  GRAVITY_MM_S2)
    q = MAT.density * GRAVITY_MM_S2 * T
    s = plate.solver(())
    assert s.gravity_at((L / 2, W / 2)) == pytest.approx(5 * q * L**4 / (384 * D), rel=TOL.PLATE_STRIP_REL)
    heads, edge = s.gravity_reactions()
    assert plate.weight == pytest.approx(q * L * W, rel=1e-9)
    assert edge == pytest.approx(plate.weight, rel=TOL.PLATE_EQUILIBRIUM_REL)


def test_convergence_under_refinement(fine: Plate) -> None:
    ref = navier(A / 2, B / 2, A / 2, B / 2)
    errors = [abs(rect(h).solver(()).point((A / 2, B / 2), 1.0).deflection / ref - 1) for h in (40.0, 20.0)]
    errors.append(abs(fine.solver(()).point((A / 2, B / 2), 1.0).deflection / ref - 1))
    # Each halving of the mesh cuts the error by more than 2.5 (measured ~3.3: order ~1.7).
    assert errors[0] > 2.5 * errors[1] > 2.5 * 2.5 * errors[2]


@pytest.fixture(scope="module")
def held() -> tuple[Plate, tuple[Patch, ...]]:
    plate = rect(20.0, gravity=GRAVITY_MM_S2)
    return plate, (Patch(0, (200.0, 200.0), 100.0, 0.3), Patch(3, (420.0, 250.0), 100.0, 1.0))


def test_the_sets_factorisation_matches_a_direct_solve(held) -> None:
    plate, patches = held
    r = plate.solver(patches).point((260.0, 215.0), 100.0)
    P = np.concatenate([plate.patch_dofs(p) for p in patches])
    keep = np.setdiff1d(np.arange(plate.n_free), P)
    V = plate.probes((260.0, 215.0))[0]
    b = -100.0 * np.asarray(V.todense()).ravel()
    u = np.zeros(plate.n_free)
    u[keep] = spsolve(plate.K_free[keep][:, keep].tocsc(), b[keep])
    assert r.deflection == pytest.approx(-(V @ u)[0], rel=TOL.PLATE_SCHUR_REL)
    # A head next to the load holds the sheet: far less deflection than with the edge alone.
    assert r.deflection < 0.5 * plate.solver(()).point((260.0, 215.0), 100.0).deflection


def test_reactions_balance_the_loads(held) -> None:
    plate, patches = held
    s = plate.solver(patches)
    r = s.point((260.0, 215.0), 100.0)
    assert sum(r.reactions.values()) + r.edge_reaction == pytest.approx(100.0, rel=TOL.PLATE_EQUILIBRIUM_REL)
    assert r.reactions[0] > r.reactions[3] and r.reactions[0] > 50.0  # the near head takes most of it
    g, edge = s.gravity_reactions()
    assert sum(g.values()) + edge == pytest.approx(plate.weight, rel=TOL.PLATE_EQUILIBRIUM_REL)


def test_a_free_sheet_needs_a_head() -> None:
    plate = rect(40.0, edge=EdgeSupport.FREE)
    with pytest.raises(InfeasibleError, match="mechanism"):
        plate.solver(()).point((300.0, 200.0), 10.0)
    # One cup holds a free sheet flat over its area: no rigid motion is left, and it takes the load.
    r = plate.solver((Patch(0, (200.0, 200.0), 100.0, 0.0),)).point((300.0, 200.0), 10.0)
    assert r.reactions[0] == pytest.approx(10.0, rel=TOL.PLATE_EQUILIBRIUM_REL) and r.edge_reaction == pytest.approx(0.0, abs=1e-9)


def test_the_mesh_covers_the_outline() -> None:
    poly = [(0.0, 0.0), (500.0, 0.0), (500.0, 300.0), (250.0, 150.0), (0.0, 300.0)]  # not convex
    mesh = mesh_outline(poly, 25.0)
    a, b, c = (mesh.p[:, mesh.t[k]] for k in range(3))
    areas = 0.5 * np.abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    assert areas.min() > 0.05 * 25.0**2  # no sliver
    assert float(areas.sum()) == pytest.approx(shapely.Polygon(poly).area, rel=1e-9)


def test_a_plate_keeps_a_few_factorisations_and_nothing_keeps_the_plate() -> None:
    """Its solvers are the plate's own, the last SOLVERS_KEPT sets of heads (a class-wide cache
    kept every plate and 256 factorisations alive: 1 GB of scale_1000's peak); a plate no one
    holds is freed, caches and all."""
    import gc
    import weakref

    from coordplan.physics.plate import SOLVERS_KEPT

    plate = rect(40.0)
    sets = [(Patch(k, (150.0 + 15.0 * k, 200.0), 100.0, 0.0),) for k in range(SOLVERS_KEPT + 3)]
    first = plate.solver(sets[0])
    assert plate.solver(sets[0]) is first  # kept
    for s in sets[1:]:
        plate.solver(s)
    assert plate.solver(sets[-1]) is plate.solver(sets[-1])
    assert plate.solver(sets[0]) is not first  # evicted, factorised again
    ref = weakref.ref(plate)
    del plate, first
    gc.collect()
    assert ref() is None


def test_the_lattice_points_near_a_node_are_the_dense_tests() -> None:
    """plate._near (a KD-tree, then the exact distances) keeps the points the dense pairwise
    test keeps, points on the radius to the last bit included (issue 27: the dense test's array
    was scale_1000's memory peak)."""
    from coordplan.physics.plate import _near

    rng = np.random.default_rng(48)
    for trial in range(60):
        n, m, r = int(rng.integers(0, 300)), int(rng.integers(0, 200)), 5.0
        g, e = rng.uniform(0.0, 100.0, (n, 2)), rng.uniform(0.0, 100.0, (m, 2))
        if trial % 2 and n and m:  # every point at the radius from a centre, to rounding
            ang = rng.uniform(0.0, 2.0 * math.pi, n)
            g = e[rng.integers(0, m, n)] + r * np.c_[np.cos(ang), np.sin(ang)]
        dense = (np.linalg.norm(g[:, None, :] - e[None, :, :], axis=2).min(axis=1) < r) if n and m \
            else np.zeros(n, dtype=bool)
        assert np.array_equal(_near(g, e, r), dense)
