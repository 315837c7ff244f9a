"""The report page: one self-contained HTML file (images embedded), plus a short Markdown summary.

The pages are jinja2 templates (coordplan/report/templates); this module gathers what they show.
"""

from __future__ import annotations

import base64
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jinja2
from markupsafe import Markup

from coordplan.planfile.bounds import named_bounds
from coordplan.report.physics import HEAD as PHYSICS_HEAD
from coordplan.report.physics import physics_lines, physics_rows

if TYPE_CHECKING:
    from coordplan.planfile.model import PlanFile


@functools.cache
def _env() -> jinja2.Environment:
    """The templates (coordplan/report/templates): HTML escaped automatically, Markdown as text."""
    env = jinja2.Environment(loader=jinja2.PackageLoader("coordplan.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html.j2"]), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True)
    env.filters["fmt"] = _fmt
    return env


def _figure(path: Path, alt: str, mime: str = "image/png") -> dict[str, str]:
    """An image embedded in the page (base64)."""
    return {"data": base64.b64encode(path.read_bytes()).decode("ascii"), "alt": alt, "mime": mime}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x) for x in v)
    return str(v)


STYLE = """
body{font-family:sans-serif;margin:2em;max-width:1300px;color:#222}
h1{font-size:1.5em} h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em} td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f0f0f0} figure{margin:1em 0} img{max-width:100%;border:1px solid #ddd}
.ok{color:#060;font-weight:bold} .bad{color:#a00;font-weight:bold} .grid{display:flex;flex-wrap:wrap;gap:1em}
"""

#: On load, the page writes how many images failed to load into #img-check (read by the browser test).
IMG_CHECK_JS = """
<script>
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); }).length;
  document.getElementById('img-check').textContent = 'images ' + imgs.length + ' broken ' + broken;
});
</script>
"""


#: Figures by section of the page (by file name); any other figure goes to "What was planned".
CLEARANCE_FIGURES = ("fig_clearance_pose.png", "fig_clearance_time.png")
EVIDENCE_FIGURES = ("fig_solvers.png",)


def clearance_lines(clear: dict[str, Any] | None) -> list[tuple[str, bool]]:
    """Plain-text lines on the clearance (the validator's record, the independent check, the
    verdict), each with whether it is a warning; ``clear`` is clearance.summary's."""
    if not clear:
        return [("no collision bodies in the plan file: clearance not shown", False)]
    need = clear["required_mm"]
    rec = clear.get("record")
    lines = []
    if rec is not None:
        lines.append((f"minimum {rec.min_mm:.2f} mm at t = {rec.time_s:.3f} s, {rec.body} to the "
                      f"{rec.obstacle}, by {rec.checked_by}; required {need:g} mm", False))
    o, a = clear["over_sheet"], clear["anywhere"]
    if math.isfinite(o["min_mm"]):
        lines.append((f"independent check from the DH table ({clear['samples']} samples): lowest arm body "
                      f"{o['min_mm']:.2f} mm above the sheet at t = {o['time_s']:.3f} s ({o['body']}); "
                      f"{a['min_mm']:.2f} mm above the surface extended beyond the sheet at t = {a['time_s']:.3f} s "
                      f"({a['body']})", False))
    if clear.get("record_overstates"):
        lines.append((f"the validator's recorded minimum is above the independent one: a body comes within "
                      f"{o['min_mm']:.2f} mm of the sheet (a height above the sheet is never below the distance), so "
                      f"the record is not the plan's least clearance", True))
    if clear.get("below_required"):
        lines.append((f"an arm body is lower than the required {need:g} mm above the sheet", True))
    return lines


def page(plan: PlanFile, figures: list[tuple[Path, str]], animation: Path | None, violations: list[str],
         timings: dict[str, Any], clearance: dict[str, Any] | None = None, view: str | None = None) -> str:
    """The HTML page of a valid (or invalid) plan; ``view``: the 3D page's file name beside it, embedded."""
    d = plan.diagnostics
    nlp, tp, fx, tim = d.nlp, d.time_plan, d.fixture, d.timing
    proc = plan.process
    params = [("problem", plan.problem.name), ("problem file", plan.problem.path),
              ("holes", len(plan.holes)), ("mode", plan.mode.value),
              ("tool feed [mm/s]", proc.tool_feed_mm_s), ("safe_d [mm]", proc.safe_d_mm),
              ("max support distance [mm]", proc.max_support_d_mm), ("clearance [mm]", proc.clearance_mm),
              ("drill depth [mm]", proc.drill_depth_mm), ("eta [deg]", math.degrees(plan.robot.eta)),
              ("agents", plan.fixture.agents), ("bench pitch [mm]", plan.bench.pitch_mm),
              ("PKM reach [mm]", plan.fixture.reach_mm),
              ("joint limits [deg]", [f"[{math.degrees(a):.0f}, {math.degrees(b):.0f}]" for a, b in plan.robot.joint_limits]),
              ("joint speed limits [deg/s]", [round(math.degrees(v)) for v in plan.robot.velocity_limits])]
    t_of: dict[str, Any] = {}
    for k, v in timings.items():
        if isinstance(v, dict):
            t_of.update({f"{k.split('.')[-1].removesuffix('_s')}: {kk.removesuffix('_s')}": vv for kk, vv in v.items()})
        else:
            t_of[k.split(".")[-1].removesuffix("_s")] = v
    solvers = [
        ("whole-path NLP (CasADi/IPOPT)", f"{nlp.status} ({nlp.solver_status}), {nlp.iterations} iterations, "
         f"{nlp.waypoints} waypoints, residual {nlp.max_position_residual_mm:.2g} mm, axis error "
         f"{nlp.max_axis_error_rad:.2g} rad; start: {nlp.seed_method}"),
        ("robot timing (TOPP-RA, Ruckig)", f"methods {tim.methods}; robot motion {tim.robot_motion_s:.2f} s; "
         f"checks: speed {tim.checks.max_velocity_ratio:.3f}, acceleration {tim.checks.max_acceleration_ratio:.3f}, "
         f"jerk {tim.checks.max_jerk_ratio:.3f} of the limits; feed error {tim.checks.max_feed_error:.2e}"),
        ("support placement", f"{fx.placement.method}: {fx.placement.status}, {fx.supports} supports"),
        ("base moves (SARSA vs Dijkstra)", f"{fx.sarsa_moves} moves with base steps, {fx.sarsa_nonzero_gaps} nonzero gaps, "
         f"{fx.base_steps} steps, locomotion {fx.locomotion_time_s:.1f} s"),
        ("time plan", f"{tp.solved} {tp.status}: makespan {tp.makespan_s:.3f} s, robot idle {tp.robot_idle_s:.3f} s"),
    ]
    fs = tp.fixture_schedule
    if fs is not None:
        def shown(x: float | None) -> str:
            return "-" if x is None else f"{x}"

        solvers.append(("global fixture schedule (CP-SAT)", f"{fs.method or '-'}: {fs.used} used ({fs.why or ''}); "
                        f"turn by turn {shown(fs.turn_by_turn_makespan_s)} s, global {shown(fs.global_makespan_s)} s, "
                        f"model bound {shown(fs.bound_s)} s"))
    for b in named_bounds(plan):  # each bound with what it holds for (planfile/bounds.py)
        solvers.append((f"lower bound, {b.scope}", f"makespan >= {b.bound_s:.3f} s (gap {100 * b.gap:.2f} %): "
                        f"{b.holds_for}"))
    times = [(k, f"{v:.3f} s") for k, v in sorted(t_of.items()) if isinstance(v, (int, float))]
    by_section: dict[str, list[dict[str, str]]] = {"planned": [], "clearance": [], "evidence": []}
    for path, alt in figures:
        key = "clearance" if path.name in CLEARANCE_FIGURES else "evidence" if path.name in EVIDENCE_FIGURES else "planned"
        by_section[key].append(_figure(path, alt))
    return _env().get_template("report.html.j2").render(
        style=STYLE, img_check_js=Markup(IMG_CHECK_JS), name=plan.problem.name,
        mode=plan.mode.value, makespan_s=plan.makespan_s, drilling_span_s=plan.drilling_span_s,
        robot_idle_s=plan.robot_idle_s, n_holes=len(plan.holes), n_supports=len(plan.supports),
        base_steps=fx.base_steps, violations=violations, planned=by_section["planned"],
        view=view, animation=_figure(animation, "the plan from above: TCP, engaged heads, bases", "image/gif") if animation else None,
        clearance_figures=by_section["clearance"],
        clearance_lines=clearance_lines(clearance) if (by_section["clearance"] or clearance) else [],
        evidence=by_section["evidence"], solvers=solvers, times=times, critical=(tp.critical or [])[:30],
        params=params, physics_lines=physics_lines(plan), physics_head=PHYSICS_HEAD, physics_rows=physics_rows(plan))


def failure_page(diag: dict[str, Any]) -> str:
    """The page of a run that could not plan (from its diagnostics.json)."""
    rows = [("error", diag.get("error", "")), ("kind", diag.get("kind", "")), ("problem", diag.get("problem", "")),
            ("culprits (holes, waypoints)", ", ".join(map(str, diag.get("culprits", []))) or "-"),
            ("constraint", diag.get("constraint", "") or "-")]
    details = diag.get("details", {})
    waypoints = []
    if isinstance(details, dict) and details.get("waypoints"):
        waypoints = [(w.get("label", w.get("waypoint")), w.get("reason")) for w in details["waypoints"]]
    return _env().get_template("failure.html.j2").render(
        style=STYLE, img_check_js=Markup(IMG_CHECK_JS), error=diag.get("error", ""), rows=rows,
        waypoints=waypoints, violations=diag.get("violations", []))


def markdown(plan: PlanFile, violations: list[str], figure_names: list[str],
             clearance: dict[str, Any] | None = None) -> str:
    """A short Markdown summary."""
    d = plan.diagnostics
    return _env().get_template("report.md.j2").render(
        name=plan.problem.name, mode=plan.mode.value, makespan_s=plan.makespan_s,
        drilling_span_s=plan.drilling_span_s, robot_idle_s=plan.robot_idle_s, n_holes=len(plan.holes),
        n_supports=len(plan.supports), base_steps=d.fixture.base_steps, nlp_status=d.nlp.status,
        nlp_iterations=d.nlp.iterations, tp_solved=d.time_plan.solved, tp_status=d.time_plan.status,
        sarsa_nonzero_gaps=d.fixture.sarsa_nonzero_gaps, sarsa_moves=d.fixture.sarsa_moves,
        violations=violations, clearance_lines=clearance_lines(clearance), figure_names=figure_names,
        physics_lines=physics_lines(plan))
