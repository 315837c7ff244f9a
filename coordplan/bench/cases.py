"""Benchmark cases: reference problems from problems/, generated scale problems, parameter sweeps."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coordplan.errors import ProblemError
from coordplan.problem import Hole, Job, Order, Problem, load_problem, load_workcell

#: Real SwarmItFIX planner: first drill start to last drill end (MRROC plans, DOMAIN.md) [s].
REAL_PLANNER_SPAN_S = {"mrroc_m3": 221.915, "mrroc_50x100": 361.425}
#: The paper's SARSA learning times per pattern on an i5-8265U [s] (paper, section 4).
PAPER_SARSA_S = {"paper_sparse": 391.95, "paper_close_even": 515.8, "paper_close_uneven": 504.72}


@dataclass(frozen=True)
class Case:
    """One benchmark case: a problem file or a generated scale problem, with parameter overrides.

    Attributes:
        name: Row label (the problem's stem, ``scale_N``, plus overrides).
        path: Job TOML, or None for a generated problem.
        holes: For generated problems: the number of holes.
        seed: For a random job (``random_holes``, the hole order optimized): its seed; None for the
            serpentine grids.
        overrides: ``{"process.safe_d_mm": 30, "path.eta_deg": 4, "fixture.agents": 3, ...}``.
    """

    name: str
    path: str | None = None
    holes: int = 0
    seed: int | None = None
    overrides: tuple[tuple[str, float], ...] = field(default_factory=tuple)


def scale_holes(n: int) -> list[tuple[str, float, float]]:
    """The deterministic serpentine grid of problems/make_problems.py (same formula)."""
    spacing = max(20.0, min(60.0, 500.0 / math.sqrt(n)))
    nx = math.ceil(math.sqrt(n * 1.6))
    ny = math.ceil(n / nx)
    cx, cy = 1217.0, 1200.0
    x0, y0 = cx - spacing * (nx - 1) / 2.0, cy - spacing * (ny - 1) / 2.0
    pts: list[tuple[float, float]] = []
    for j in range(ny):
        cols = range(nx) if j % 2 == 0 else range(nx - 1, -1, -1)
        pts.extend((x0 + i * spacing, y0 + j * spacing) for i in cols)
    return [(f"S{i + 1}", x, y) for i, (x, y) in enumerate(pts[:n])]


#: Random jobs' defaults (issue 28's study): at least this far apart [mm] and this far inside the
#: sheet's outline [mm] (the workcell's edge margin, problems/workcell_default.toml).
RANDOM_MIN_SPACING_MM = 40.0
RANDOM_EDGE_MARGIN_MM = 60.0
#: Draws per hole before a random table gives up on its last holes (assumption: ample for 30
#: holes 40 mm apart on a 1.2 x 1.0 m sheet, where one draw in many fits).
RANDOM_DRAWS_PER_HOLE = 2000


def random_holes(seed: int, n: int, outline: list[tuple[float, float]] | tuple[tuple[float, float], ...],
                 spacing: float = RANDOM_MIN_SPACING_MM, margin: float = RANDOM_EDGE_MARGIN_MM) -> list[Hole]:
    """A seeded random hole table: ``n`` holes uniform over the outline's bounding box less
    ``margin``, kept inside the outline ``margin`` or more from its edges and ``spacing`` or more
    apart, in the random order they were drawn (ids ``R1..Rn``).

    Raises:
        ProblemError: fewer than ``n`` holes fit.
    """
    import numpy as np
    import shapely

    poly = shapely.Polygon(outline)
    inner = poly.buffer(-margin)
    x0, y0, x1, y1 = inner.bounds
    rng = np.random.default_rng(seed)
    pts: list[tuple[float, float]] = []
    for _ in range(RANDOM_DRAWS_PER_HOLE * n):
        if len(pts) == n:
            break
        x, y = (round(float(v), 1) for v in rng.uniform((x0, y0), (x1, y1)))
        if not inner.covers(shapely.Point(x, y)):
            continue
        if all(math.hypot(x - a, y - b) >= spacing for a, b in pts):
            pts.append((x, y))
    if len(pts) < n:
        raise ProblemError("random holes", n, f"only {len(pts)} fit {spacing:g} mm apart and {margin:g} mm inside")
    return [Hole(f"R{i + 1}", x, y) for i, (x, y) in enumerate(pts)]


OVERRIDABLE = {
    "process.safe_d_mm": ("process", "safe_d", 1.0),
    "process.max_support_d_mm": ("process", "max_support_d", 1.0),
    "process.tool_feed_mm_s": ("process", "tool_feed", 1.0),
    "fixture.agents": ("fixture", "agents", None),
}


def build_problem(case: Case, problems_dir: Path) -> tuple[Problem, dict[str, Any]]:
    """The case's Problem and the planner-setting overrides (``path.eta_deg``) it asks for."""
    settings: dict[str, Any] = {}
    if case.path is not None:
        pr = load_problem(case.path)
    elif case.seed is not None:
        wc = load_workcell(problems_dir / "workcell_default.toml")
        holes = random_holes(case.seed, case.holes, wc.sheet.outline)
        pr = Problem(wc, Job(case.name, tuple(holes), order=Order.OPTIMIZE))
    else:
        wc = load_workcell(problems_dir / "workcell_default.toml")
        pr = Problem(wc, Job(f"scale_{case.holes}", tuple(Hole(h, x, y) for h, x, y in scale_holes(case.holes))))
    wc = pr.workcell
    for key, value in case.overrides:
        if key == "path.eta_deg":
            settings["eta"] = math.radians(value)
            continue
        if key not in OVERRIDABLE:
            raise ProblemError(f"--sweep {key}", value, f"unknown parameter (known: {', '.join([*OVERRIDABLE, 'path.eta_deg'])})")
        part, attr, scale = OVERRIDABLE[key]
        v = int(value) if scale is None else float(value) * scale
        wc = dataclasses.replace(wc, **{part: dataclasses.replace(getattr(wc, part), **{attr: v})})
    if case.overrides:
        pr = Problem(wc, pr.job, pr.source)
    return pr, settings


def default_cases(problems_dir: Path) -> list[Case]:
    """Every job in problems/ (the workcell file excluded)."""
    return [Case(p.stem, str(p)) for p in sorted(problems_dir.glob("*.toml")) if p.name != "workcell_default.toml"]


def scaling_cases(sizes: tuple[int, ...] = (10, 30, 100, 300, 1000)) -> list[Case]:
    """Generated problems for the scaling study."""
    return [Case(f"scale_{n}", None, n) for n in sizes]


def sweep_cases(base: list[Case], sweeps: list[str]) -> list[Case]:
    """Each base case once per value of every ``KEY=V1,V2,...`` sweep."""
    out = []
    for spec in sweeps:
        if "=" not in spec:
            raise ProblemError("--sweep", spec, "expected KEY=V1,V2,...")
        key, vals = spec.split("=", 1)
        try:
            values = [float(v) for v in vals.split(",") if v.strip()]
        except ValueError:
            raise ProblemError("--sweep", spec, "values must be numbers") from None
        for c in base:
            for v in values:
                out.append(Case(f"{c.name}[{key}={v:g}]", c.path, c.holes, c.seed, c.overrides + ((key, v),)))
    return out
