"""Solver diagnostics reports: figures, an animation and one self-contained HTML page per plan.

The only package that imports matplotlib. ``write_report(DIR/plan.json)`` writes DIR/report.html,
DIR/report.md and every figure as a PNG; given a failed run's diagnostics.json it writes the page
that explains the refusal.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from coordplan.atomic import write_atomic, writing
from coordplan.errors import PlanFileError

FIGURES = (
    ("fig_bench.png", "the bench from above: holes in drilling order, TCP path, heads and the bases holding them"),
    ("fig_joints.png", "joint angles (limits dotted) and TCP x, y, z against time"),
    ("fig_coordination.png", "TCP and engaged heads against time, drilling shaded"),
    ("fig_gantt.png", "Gantt chart of the time plan: robot segments and waits, agents' actions and supports"),
    ("fig_solvers.png", "solver evidence: IPOPT convergence, per-waypoint residuals, margins and eta usage, "
                        "SARSA learning, robot waits"),
    ("fig_clearance_pose.png", "least clearance: the arm's bodies (capsules as stadiums, cylinders as their outlines) "
                               "over the sheet in side elevation (projected on the vertical plane through the base "
                               "axis and the TCP), a close-up of the closest point, and from above; the required "
                               "clearance dashed above the surface"),
    ("fig_clearance_time.png", "clearance against time: at every trajectory sample the lowest arm body's height above "
                               "the sheet (black: over its outline; grey: above the surface extended, the planner's "
                               "rule), the required clearance dashed, strokes shaded, the lowest body below"),
)


def write_report(path: Path, quiet: bool = True, animation: bool = True, view: bool = True) -> Path:
    """Write the report for a plan.json (or a failed run's diagnostics.json); returns report.html.

    With ``view``, also the plan's 3D page (view.html beside it, coordplan.view), which the report
    embeds above the GIF.

    Raises:
        PlanFileError: the file is missing, truncated or not a plan or diagnostics file.
    """
    from coordplan.report import html as H

    path = Path(path)
    out = path.parent
    if path.name == "diagnostics.json" or (path.suffix == ".json" and _is_diagnostics(path)):
        try:
            diag = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise PlanFileError(f"{path}: cannot be read as diagnostics: {exc}") from None
        report = out / "report.html"
        write_atomic(report, H.failure_page(diag))
        write_atomic(out / "report.md", f"# coordplan: refused\n\n{diag.get('error', '')}\n")
        return report
    from coordplan.planfile import load_plan
    from coordplan.report import figures as F
    from coordplan.validator import validate_plan

    plan = load_plan(path)
    violations = [str(v) for v in validate_plan(plan)]
    timings = {}
    tpath = out / "timings.json"
    if tpath.exists():
        try:
            timings = json.loads(tpath.read_text())
        except json.JSONDecodeError:
            timings = {}
    from coordplan.report import clearance as C

    # A plan the validator refuses (edited by hand, damaged) may lack what a figure draws: that figure
    # is left out and the page says why, beside the violations. On a valid plan a figure that
    # cannot be drawn is a bug and raises.
    notes: list[str] = []

    def attempt(what: str, make: Callable[[], Any]) -> Any:
        try:
            return make()
        except Exception as exc:
            if not violations:
                raise
            notes.append(f"report: {what} not drawn for this invalid plan ({type(exc).__name__}: {exc})")
            return None

    # The clearance curve (every sample, vectorised) is computed once for both figures and the text.
    curve = attempt("the clearance curve", lambda: C.clearance_curve(plan) if F.has_bodies(plan) else None)
    makers: tuple[Callable[..., Any], ...] = (F.bench_view, F.joints_and_tcp, F.coordination, F.gantt, F.solver_evidence,
              partial(F.clearance_pose, curve=curve), partial(F.clearance_time, curve=curve))
    figs = []
    for (name, alt), make in zip(FIGURES, makers):
        def draw(make: Callable[..., Any] = make, name: str = name) -> bool:
            with writing(out / name) as tmp:
                make(plan, tmp)
            return True

        if attempt(name, draw):
            figs.append((out / name, alt))
    if plan.physics is not None and plan.sheet is not None:  # the sheet's deflection map (issue 31)
        from coordplan.report import physics as P

        def physics_map() -> bool:
            with writing(out / P.FIGURE[0]) as tmp:
                P.deflection_map(plan, tmp)
            return True

        if attempt(P.FIGURE[0], physics_map):
            figs.append((out / P.FIGURE[0], P.FIGURE[1]))
    anim = None
    if animation:
        from coordplan.report.animation import animate

        def gif() -> Path:
            with writing(out / "animation.gif") as tmp:
                animate(plan, tmp)
            return out / "animation.gif"

        anim = attempt("animation.gif", gif)
    view_page = None
    if view:
        from coordplan.view import VIEW_FILE, view_html

        def page3d() -> str:
            write_atomic(out / VIEW_FILE, view_html(plan)[0])
            return VIEW_FILE

        view_page = attempt(VIEW_FILE, page3d)
    report = out / "report.html"
    clear = attempt("the clearance summary", lambda: C.summary(plan, curve))
    violations += notes
    write_atomic(report, H.page(plan, figs, anim, violations, timings, clear, view=view_page))
    write_atomic(out / "report.md", H.markdown(plan, violations, [n for n, _ in FIGURES] + (["animation.gif"] if anim else [])
                                          + [p.name for p, _ in figs if p.name == "fig_physics.png"], clear))
    if not quiet:
        print(f"wrote     {report} ({len(figs)} figures{', animation' if anim else ''}{', 3D view' if view_page else ''})")
    return report


def _is_diagnostics(path: Path) -> bool:
    try:
        with path.open() as f:
            head = f.read(2000)
    except OSError:
        return False
    return '"error"' in head and '"format"' not in head[:200] and "coordplan-plan" not in head
