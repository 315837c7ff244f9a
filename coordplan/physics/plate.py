"""The sheet as a Kirchhoff plate (scikit-fem, Morley elements): its deflection under the drill's
thrust and its own weight, held by its edge and by the engaged heads.

Why Kirchhoff and Morley: the sheets are thin (1.6 mm over a metre: span / thickness ~ 600), where
shear deformation is negligible and Reissner-Mindlin elements lock or need reduced integration;
Morley's triangle is the simplest convergent Kirchhoff element (6 DOFs: the deflection at the
vertices, the normal slope at the edge midpoints), ~4 unknowns per node, so a 1.2 x 1.0 m sheet at
20 mm is ~15 000 unknowns, factorised in a fraction of a second. Argyris (C1, 21 DOFs) is more
accurate per element but ~5 times the unknowns for the same mesh. The known answers
(tests/test_physics_plate.py, docs/physics.md) are met on the 20 mm mesh.

The plate lies on the sheet's outline in its own plane (a curved sheet is modelled flat on its
outline: the shell's membrane stiffening is left out, which overstates a curved sheet's
deflection; docs/physics.md). Bending form: a(w, v) = int D [(1 - nu) k(w):k(v) + nu tr k(w) tr k(v)],
k = the Hessian, D = E t^3 / (12 (1 - nu^2)); loads: gravity q = rho g t over the sheet, and the
thrust P as a point load (the Dirac delta through the basis at the hole, skfem's probes).

Boundary conditions: the outline as the workcell says (free; simply supported: w = 0 on it;
clamped: w = 0 and dw/dn = 0), and each engaged head as a rigid patch of its cup's triangle
(w = 0 and dw/dn = 0 at every node and edge midpoint inside it: the vacuum cup holds the sheet
flat against the head; the mesh is fitted to every cup of the plan, its sides a node every half
mesh size). One factorisation per set of engaged heads (:meth:`Plate.solver`, cached), reused by
every hole drilled while that set is engaged.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.sparse as sp
import shapely
import skfem
from scipy.spatial import Delaunay
from skfem.helpers import dd, ddot, eye, trace

from coordplan.errors import InfeasibleError
from coordplan.fixture.cup import corners, distance_to_triangle
from coordplan.problem.physics import EdgeSupport, Material

#: Interior lattice points closer than this fraction of the mesh size to the outline are dropped
#: (they would make slivers with the outline's points) [-].
BOUNDARY_GAP = 0.5
#: A factorisation whose solution leaves a relative residual above this is a mechanism (a sheet
#: not held against rigid motion) [-].
SINGULAR_RESIDUAL = 1e-6
#: Fewest mesh nodes a head's patch must hold (else it takes the nearest ones) [-].
PATCH_MIN_NODES = 3
#: Factorised sets of heads a plate keeps [-] (assumption: a plan's evaluation takes each set
#: once, the report a few; each factorisation holds a few MB, and 256 of them, a class-wide cache
#: before, were 1 GB of scale_1000's 2.2 GB peak).
SOLVERS_KEPT = 8
#: The KD-tree's search radius over the one tested, so that no pair the exact test keeps is lost to
#: the tree's own rounding [-] (assumption: rounding is ~1e-16 relative).
NEAR_WIDEN = 1.0 + 1e-9


@dataclass(frozen=True)
class Patch:
    """An engaged head's cup under the sheet.

    Attributes:
        support: The support's index in the plan (a key and a name).
        centre: Cup centre (x, y) [mm].
        side: Cup side [mm].
        yaw: Direction of the cup's first corner from its centre [rad].
    """

    support: int
    centre: tuple[float, float]
    side: float
    yaw: float


def mesh_outline(outline: Sequence[tuple[float, float]], size: float,
                 nodes: Sequence[tuple[float, float]] = ()) -> skfem.MeshTri:
    """A triangle mesh of the polygon ``outline`` [mm] with edges about ``size`` [mm]: the outline
    cut into pieces of at most ``size``, a triangular lattice of spacing ``size`` inside, their
    Delaunay triangulation restricted to the polygon; ``nodes`` (the holes, where the point loads
    act) are nodes of the mesh, the lattice kept half a size away from them."""
    poly = shapely.Polygon(outline)
    pts = []
    ring = list(poly.exterior.coords)[:-1]
    for i, a in enumerate(ring):
        b = ring[(i + 1) % len(ring)]
        n = max(1, math.ceil(math.dist(a, b) / size))
        for k in range(n):
            pts.append((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n))
    x0, y0, x1, y1 = poly.bounds
    dy = size * math.sqrt(3.0) / 2.0
    ys = np.arange(y0 + dy / 2.0, y1, dy)
    grid = []
    for j, y in enumerate(ys):
        off = size / 2.0 if j % 2 else 0.0
        for x in np.arange(x0 + off + size / 4.0, x1, size):
            grid.append((x, y))
    g = np.array(grid) if grid else np.zeros((0, 2))
    if len(g):
        inside = shapely.contains_xy(poly, g[:, 0], g[:, 1])
        far = shapely.distance(poly.exterior, shapely.points(g)) > BOUNDARY_GAP * size
        g = g[inside & far]
    extra = np.array([xy for xy in nodes if shapely.contains_xy(poly, xy[0], xy[1])], dtype=float).reshape(-1, 2)
    if len(extra) and len(g):
        extra = np.unique(np.round(extra, 6), axis=0)
        near = _near(g, extra, BOUNDARY_GAP * size)
        g = g[~near]
    p = np.vstack([np.array(pts), g, extra])
    tri = Delaunay(p).simplices
    c = p[tri].mean(axis=1)
    tri = tri[shapely.contains_xy(poly, c[:, 0], c[:, 1])]
    a, b, cc = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    area = 0.5 * ((b[:, 0] - a[:, 0]) * (cc[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (cc[:, 0] - a[:, 0]))
    keep = np.abs(area) > 1e-9 * size**2
    tri, area = tri[keep], area[keep]
    tri[area < 0] = tri[area < 0][:, [0, 2, 1]]
    used = np.unique(tri)
    index = np.full(len(p), -1)
    index[used] = np.arange(len(used))
    return skfem.MeshTri(p[used].T.copy(), index[tri].T.copy())


def cup_nodes(patch: Patch, spacing: float) -> np.ndarray:
    """Points (n, 2) [mm] that make the mesh fit a cup: its corners and its sides every
    ``spacing``, so the held region is the cup's triangle whatever the mesh size."""
    tri = corners(np.asarray(patch.centre), patch.side, patch.yaw)
    pts = []
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        pts += [a + (b - a) * k / n for k in range(n)]
    return np.array(pts)


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = min(1.0, max(0.0, float((q - a) @ ab) / float(ab @ ab)))
    return float(np.linalg.norm(q - (a + t * ab)))


class _LDL:
    """QDLDL's LDL^T of a symmetric positive definite K, from its upper triangle (AMD ordering).

    Issue 27: on scale_1000's 64 sets of heads, 18 000 unknowns each, 2.6 s to factorise and
    1.2 s to solve against SuperLU's 4.0 and 2.3 s in symmetric mode with minimum degree on
    K + K^T, which it replaced; the solutions equal to 2e-11 relative. A mechanism is caught by
    the solve's residual test (:meth:`PlateSolver.solve`): its pivots are ~1e-12, not zero, so
    neither factoriser raises on it; an exactly zero pivot raises RuntimeError.
    """

    def __init__(self, K: sp.spmatrix) -> None:
        self._f = qdldl.Solver(sp.triu(K, format="csc"), upper=True)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """K^-1 b for a vector or for each column of a matrix (QDLDL solves one at a time)."""
        if b.ndim == 1:
            return np.asarray(self._f.solve(b))
        out = np.empty_like(b, dtype=float)
        for k in range(b.shape[1]):
            out[:, k] = self._f.solve(np.ascontiguousarray(b[:, k]))
        return out


def _near(points: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Which points lie closer than ``radius`` to a centre: the pairs a KD-tree finds within a
    slightly larger radius, their distances then taken as ``np.linalg.norm`` takes them, so the
    answer is the dense pairwise test's (issue 27: that test's (points, centres, 2) array was
    scale_1000's peak, 0.7 GB and ~1 s, in paper mode 1.63 GB of resident memory at that line)."""
    from scipy.spatial import cKDTree

    near = np.zeros(len(points), dtype=bool)
    if not len(points) or not len(centres):
        return near
    pairs = cKDTree(points).query_ball_tree(cKDTree(centres), radius * NEAR_WIDEN)
    i = np.fromiter((k for k, js in enumerate(pairs) for _ in js), dtype=int)
    j = np.fromiter((c for js in pairs for c in js), dtype=int)
    if len(i):
        ok = np.linalg.norm(points[i] - centres[j], axis=1) < radius
        near[i[ok]] = True
    return near


def _probe(basis: skfem.CellBasis, x: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Matrices giving w, dw/dx and dw/dy of a solution at the points x (2, n) [mm]."""
    cells = basis.mesh.element_finder(mapping=basis.mapping)(*x)
    pts = basis.mapping.invF(x[:, :, np.newaxis], tind=cells)
    vals, gx, gy = [], [], []
    for k in range(basis.Nbfun):
        f = basis.elem.gbasis(basis.mapping, pts, k, tind=cells)[0]
        vals.append(np.asarray(f).ravel())
        gx.append(np.asarray(f.grad[0]).ravel())
        gy.append(np.asarray(f.grad[1]).ravel())
    n = x.shape[1]
    rows = np.tile(np.arange(n), basis.Nbfun)
    cols = basis.element_dofs[:, cells].ravel()
    shape = (n, basis.N)
    return tuple(sp.coo_matrix((np.concatenate(v), (rows, cols)), shape=shape).tocsr()
                 for v in (vals, gx, gy))


@dataclass(frozen=True)
class PointResponse:
    """The plate's answer to a load at one point.

    Attributes:
        deflection: Downward deflection at the point [mm].
        slope: Magnitude of the deflection's gradient there [rad] (small angles).
        reactions: Upward force of each engaged head on the sheet [N], by support index.
        edge_reaction: Upward force of the edge [N].
    """

    deflection: float
    slope: float
    reactions: dict[int, float]
    edge_reaction: float


class PlateSolver:
    """The plate held by its edge and one set of engaged heads, factorised once for the set.

    The heads' DOFs (their cups, clamped) and the edge's are removed and the rest factorised
    (QDLDL's LDL^T); every hole drilled while the set is engaged reuses it. The heads'
    reactions are K u - b at their DOFs.
    """

    def __init__(self, plate: Plate, patches: tuple[Patch, ...]) -> None:
        self.plate = plate
        self.patches = patches
        self._dofs = {p.support: plate.patch_dofs(p) for p in patches}
        P = np.concatenate([self._dofs[p.support] for p in patches]) if patches else np.zeros(0, dtype=int)
        self._P = P
        keep = np.setdiff1d(np.arange(plate.n_free), P)
        self._keep = keep
        self._K = plate.K_free[keep][:, keep].tocsc()
        try:
            self._lu = _LDL(self._K)
        except RuntimeError:
            raise InfeasibleError(self._mechanism(), constraint="sheet held against rigid motion") from None
        self.gravity = self.solve(plate.gravity_free)

    def _mechanism(self) -> str:
        heads = ", ".join(str(p.support) for p in self.patches) or "none"
        return (f"the sheet's plate model is a mechanism: edge {self.plate.edge.value} with engaged heads [{heads}] "
                "does not hold it against rigid motion (give physics.edge = simply_supported or clamped)")

    def solve(self, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The deflection on the plate's free DOFs (positive up) under the loads b [N] on them (one
        column per load case, or a vector), and the heads' reactions at their DOFs [N] (upward on
        the sheet), one column per case.

        Raises:
            InfeasibleError: the set does not hold the sheet (a mechanism: the factorisation's
                solution does not solve the system).
        """
        plate = self.plate
        u = np.zeros((plate.n_free,) + b.shape[1:])
        bk = b[self._keep]
        uk = self._lu.solve(np.asfortranarray(bk))
        res = np.linalg.norm(self._K @ uk - bk)
        if not np.all(np.isfinite(uk)) or res > SINGULAR_RESIDUAL * max(float(np.linalg.norm(bk)), 1e-30):
            raise InfeasibleError(self._mechanism(), constraint="sheet held against rigid motion")
        u[self._keep] = uk
        r = (plate.K_free[self._P] @ u - b[self._P]) if len(self._P) else np.zeros((0,) + b.shape[1:])
        return u, np.asarray(r)

    def _split(self, r: np.ndarray, total: float) -> tuple[dict[int, float], float]:
        """Each head's upward force (its nodes' reactions; its edges' are moments) and the edge's,
        which balances the load ``total`` (upward positive) [N]."""
        out, i = {}, 0
        for p in self.patches:
            d = self._dofs[p.support]
            out[p.support] = float(r[i:i + len(d)][self.plate.is_vertex[d]].sum())
            i += len(d)
        return out, float(-total - sum(out.values()))

    def points(self, xys: list[tuple[float, float]], force: float) -> list[PointResponse]:
        """The responses to a downward ``force`` [N] at each of ``xys`` [mm], one load case each
        (solved together; gravity not included)."""
        if not xys:
            return []
        V, Gx, Gy = self.plate.probes_many(xys)
        U, R = self.solve(-force * np.asarray(V.T.todense()))
        w, gx, gy = (np.asarray(M.multiply(U.T).sum(axis=1)).ravel() for M in (V, Gx, Gy))  # row k at case k
        w = -w
        out = []
        for k in range(len(xys)):
            reac, edge = self._split(R[:, k], -force)
            out.append(PointResponse(float(w[k]), math.hypot(float(gx[k]), float(gy[k])), reac, edge))
        return out

    def point(self, xy: tuple[float, float], force: float) -> PointResponse:
        """The response to a downward ``force`` [N] at ``xy`` [mm] (gravity not included)."""
        return self.points([xy], force)[0]

    def gravity_reactions(self) -> tuple[dict[int, float], float]:
        """The heads' and the edge's upward forces under the sheet's weight [N]."""
        return self._split(self.gravity[1], -self.plate.weight)

    def gravity_at(self, xy: tuple[float, float]) -> float:
        """The sheet's sag under its own weight at xy [mm] (downward positive)."""
        return float(self.gravity_many([xy])[0])

    def gravity_many(self, xys: Sequence[tuple[float, float]]) -> np.ndarray:
        """:meth:`gravity_at` at each of ``xys`` [mm] (one probe for all: issue 27, a 1000-hole
        plan spent 17 s probing one hole at a time)."""
        if not len(xys):
            return np.zeros(0)
        V, _, _ = self.plate.probes_many(xys)
        return -np.asarray(V @ self.gravity[0], dtype=float).ravel()

    def gravity_field(self) -> np.ndarray:
        """The sag at every mesh node [mm] (downward positive; 0 on a held edge)."""
        return self.plate.nodal_values(self.gravity[0])

    def point_field(self, xy: tuple[float, float], force: float) -> np.ndarray:
        """The deflection at every mesh node under ``force`` [N] at xy [mm] (downward positive)."""
        V, _, _ = self.plate.probes(xy)
        u, _ = self.solve(-force * np.asarray(V.todense()).ravel())
        return self.plate.nodal_values(u)


class Plate:
    """A sheet's plate model: mesh, Morley basis and bending stiffness, assembled once.

    Args:
        outline: The sheet's outline (x, y) [mm].
        thickness: Sheet thickness [mm].
        material: Its material.
        edge: How the outline is held.
        mesh_size: Target element edge [mm].
        gravity: Gravity [mm/s^2] (0: no weight).
        nodes: Points that are to be mesh nodes [mm] (the holes).
    """

    def __init__(self, outline: Sequence[tuple[float, float]], thickness: float, material: Material,
                 edge: EdgeSupport, mesh_size: float, gravity: float,
                 nodes: Sequence[tuple[float, float]] = ()) -> None:
        self.outline = tuple((float(x), float(y)) for x, y in outline)
        self.thickness = thickness
        self.material = material
        self.edge = edge
        self.mesh = mesh_outline(self.outline, mesh_size, nodes)
        self.basis = skfem.Basis(self.mesh, skfem.ElementTriMorley())
        E, nu, t = material.youngs_modulus, material.poisson, thickness

        def C(T: skfem.DiscreteField) -> skfem.DiscreteField:
            return E / (1.0 + nu) * (T + nu / (1.0 - nu) * eye(trace(T), 2))

        def _bending(u: skfem.DiscreteField, v: skfem.DiscreteField, _w: skfem.DiscreteField) -> skfem.DiscreteField:
            return t**3 / 12.0 * ddot(C(dd(u)), dd(v))

        q = -material.density * gravity * thickness  # weight per area, downward [N/mm^2]

        def _weight(v: skfem.DiscreteField, _w: skfem.DiscreteField) -> skfem.DiscreteField:
            return q * v

        K = skfem.BilinearForm(_bending).assemble(self.basis).tocsr()
        f = np.asarray(skfem.LinearForm(_weight).assemble(self.basis))
        self.weight = float(-f[self.basis.nodal_dofs.ravel()].sum())  # the sheet's weight [N]
        if edge == EdgeSupport.FREE:
            edge_dofs = np.zeros(0, dtype=int)
        else:
            dofs = self.basis.get_dofs(self.mesh.boundary_facets())
            edge_dofs = np.asarray(dofs.nodal["u"] if edge == EdgeSupport.SIMPLY_SUPPORTED else dofs.all(), dtype=int)
        self.free = np.setdiff1d(np.arange(self.basis.N), edge_dofs)
        self.n_free = len(self.free)
        self._index = np.full(self.basis.N, -1)
        self._index[self.free] = np.arange(self.n_free)
        self.K_free = K[self.free][:, self.free].tocsr()
        self.gravity_free = f[self.free]
        self.is_vertex = np.isin(self.free, self.basis.nodal_dofs.ravel())  # a free DOF is a node's deflection
        self._caches()

    def _caches(self) -> None:
        # Per plate, not class-wide (functools.lru_cache on a method keeps every plate it saw
        # alive, with its stiffness matrix and factorisations, in a batch's long-lived process).
        self._patch_dofs: dict[Patch, np.ndarray] = {}
        self._probes: dict[tuple[float, float], tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]] = {}
        self._solvers: OrderedDict[tuple[Patch, ...], PlateSolver] = OrderedDict()

    def patch_dofs(self, patch: Patch) -> np.ndarray:
        """:meth:`patch_dofs_of`, once per patch (do not edit the array it returns)."""
        out = self._patch_dofs.get(patch)
        if out is None:
            out = self._patch_dofs[patch] = self.patch_dofs_of(patch)
        return out

    def patch_dofs_of(self, patch: Patch) -> np.ndarray:
        """The free DOFs a head's cup holds (indices among :attr:`free`): the deflection at every
        mesh node in the triangle or on its sides, the normal slope of every mesh edge between two
        of them (the sheet clamped flat on the cup); the nearest nodes when the mesh is too coarse
        for the cup and was not fitted to it."""
        tri = corners(np.asarray(patch.centre), patch.side, patch.yaw)
        nodes = np.flatnonzero(distance_to_triangle(self.mesh.p.T, tri) <= 1e-6 * patch.side)
        if len(nodes) < PATCH_MIN_NODES:
            d = np.linalg.norm(self.mesh.p.T - np.asarray(patch.centre), axis=1)
            nodes = np.argsort(d)[:PATCH_MIN_NODES]
        inside = np.zeros(self.mesh.p.shape[1], dtype=bool)
        inside[nodes] = True
        facets = np.flatnonzero(inside[self.mesh.facets[0]] & inside[self.mesh.facets[1]])
        dofs = np.concatenate([self.basis.nodal_dofs[0, nodes], self.basis.facet_dofs[0, facets]])
        idx = self._index[dofs]
        return np.asarray(idx[idx >= 0], dtype=int)

    def probes(self, xy: tuple[float, float]) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """Matrices giving w, dw/dx, dw/dy at one point [mm] from the free DOFs (once per point)."""
        out = self._probes.get(xy)
        if out is None:
            V, Gx, Gy = (m[:, self.free].tocsr() for m in _probe(self.basis, np.array([[xy[0]], [xy[1]]], dtype=float)))
            out = self._probes[xy] = (V, Gx, Gy)
        return out

    def probes_many(self, xys: Sequence[tuple[float, float]]) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """Matrices giving w, dw/dx, dw/dy at each point (one row each) from the free DOFs."""
        x = np.array(xys, dtype=float).T.reshape(2, -1)
        return tuple(m[:, self.free].tocsr() for m in _probe(self.basis, x))

    def nodal_values(self, u_free: np.ndarray) -> np.ndarray:
        """The deflection at every mesh node (downward positive) [mm] from the free DOFs' values."""
        u = np.zeros(self.basis.N)
        u[self.free] = u_free
        return -u[self.basis.nodal_dofs[0]]

    def solver(self, patches: tuple[Patch, ...]) -> PlateSolver:
        """The plate held by the edge and ``patches``, factorised (the last SOLVERS_KEPT sets of
        heads kept, per plate)."""
        kept = self._solvers
        if patches in kept:
            kept.move_to_end(patches)
            return kept[patches]
        out = kept[patches] = PlateSolver(self, patches)
        while len(kept) > SOLVERS_KEPT:
            kept.popitem(last=False)
        return out

    @property
    def unknowns(self) -> int:
        """Number of DOFs of the plate model [-]."""
        return int(self.basis.N)


__all__ = ["Patch", "Plate", "PlateSolver", "PointResponse", "mesh_outline"]
