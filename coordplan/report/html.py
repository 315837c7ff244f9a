"""The report page: one self-contained HTML file (images embedded), plus a short Markdown summary."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any


def _img(path: Path, alt: str, mime: str = "image/png") -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<figure><img src="data:{mime};base64,{data}" alt="{html.escape(alt)}"><figcaption>{html.escape(alt)}</figcaption></figure>'


def _table(rows: list[tuple[str, Any]], head: tuple[str, str] = ("parameter", "value")) -> str:
    body = "".join(f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(_fmt(v))}</td></tr>" for k, v in rows)
    return f"<table><thead><tr><th>{head[0]}</th><th>{head[1]}</th></tr></thead><tbody>{body}</tbody></table>"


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
    verdict), each with whether it is a warning."""
    if not clear:
        return [("no collision bodies in the plan file: clearance not shown", False)]
    need = clear["required_mm"]
    rec = clear.get("record")
    lines = []
    if rec:
        lines.append((f"minimum {float(rec['min_mm']):.2f} mm at t = {float(rec['time_s']):.3f} s, {rec['body']} to the "
                      f"{rec['obstacle']}, by {rec.get('checked_by', 'the validator')}; required {need:g} mm", False))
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


def page(plan: dict[str, Any], figures: list[tuple[Path, str]], animation: Path | None, violations: list[str],
         timings: dict[str, Any], clearance: dict[str, Any] | None = None) -> str:
    """The HTML page of a valid (or invalid) plan."""
    d = plan["diagnostics"]
    nlp, tp, fx, tim = d["nlp"], d["time_plan"], d["fixture"], d["timing"]
    valid = not violations
    status = ('<p class="ok">Validation: passed (coordplan validate found no violation).</p>' if valid else
              '<p class="bad">Validation: ' + str(len(violations)) + ' violation(s)</p><ul>'
              + "".join(f"<li>{html.escape(v)}</li>" for v in violations) + "</ul>")
    proc = plan["process"]
    params = [("problem", plan["problem"]["name"]), ("problem file", plan["problem"]["path"]),
              ("holes", len(plan["holes"])), ("mode", plan["mode"]),
              ("tool feed [mm/s]", proc["tool_feed_mm_s"]), ("safe_d [mm]", proc["safe_d_mm"]),
              ("max support distance [mm]", proc["max_support_d_mm"]), ("clearance [mm]", proc["clearance_mm"]),
              ("drill depth [mm]", proc["drill_depth_mm"]), ("eta [deg]", math.degrees(plan["robot"]["eta"])),
              ("agents", plan["fixture"]["agents"]), ("bench pitch [mm]", plan["bench"]["pitch_mm"]),
              ("PKM reach [mm]", plan["fixture"]["reach_mm"]),
              ("joint limits [deg]", [f"[{math.degrees(a):.0f}, {math.degrees(b):.0f}]" for a, b in plan["robot"]["joint_limits"]]),
              ("joint speed limits [deg/s]", [round(math.degrees(v)) for v in plan["robot"]["velocity_limits"]])]
    t_of: dict[str, Any] = {}
    for k, v in timings.items():
        if isinstance(v, dict):
            t_of.update({f"{k.split('.')[-1].removesuffix('_s')}: {kk.removesuffix('_s')}": vv for kk, vv in v.items()})
        else:
            t_of[k.split(".")[-1].removesuffix("_s")] = v
    solvers = [
        ("whole-path NLP (CasADi/IPOPT)", f"{nlp['status']} ({nlp['solver_status']}), {nlp['iterations']} iterations, "
         f"{nlp['waypoints']} waypoints, residual {nlp['max_position_residual_mm']:.2g} mm, axis error "
         f"{nlp['max_axis_error_rad']:.2g} rad; start: {nlp['seed_method']}"),
        ("robot timing (TOPP-RA, Ruckig)", f"methods {tim['methods']}; robot motion {tim['robot_motion_s']:.2f} s; "
         f"checks: speed {tim['checks']['max_velocity_ratio']:.3f}, acceleration {tim['checks']['max_acceleration_ratio']:.3f}, "
         f"jerk {tim['checks']['max_jerk_ratio']:.3f} of the limits; feed error {tim['checks']['max_feed_error']:.2e}"),
        ("support placement", f"{fx['placement']['method']}: {fx['placement']['status']}, {fx['supports']} supports"),
        ("base moves (SARSA vs Dijkstra)", f"{fx['sarsa_moves']} moves with base steps, {fx['sarsa_nonzero_gaps']} nonzero gaps, "
         f"{fx['base_steps']} steps, locomotion {fx['locomotion_time_s']:.1f} s"),
        ("time plan", f"{tp['solved']} {tp['status']}: makespan {tp['makespan_s']:.3f} s, robot idle {tp['robot_idle_s']:.3f} s"),
    ]
    fs = tp.get("fixture_schedule")
    if fs:
        glob = fs.get("global_makespan_s")
        solvers.append(("global fixture schedule (CP-SAT)", f"{fs.get('method', '-')}: {fs['used']} used ({fs.get('why', '')}); "
                        f"turn by turn {fs['turn_by_turn_makespan_s'] if fs['turn_by_turn_makespan_s'] is not None else '-'} s, "
                        f"global {glob if glob is not None else '-'} s, model bound "
                        f"{fs['bound_s'] if fs.get('bound_s') is not None else '-'} s"))
    if d.get("lower_bound_s") is not None:
        solvers.append(("lower bound", f"makespan >= {d['lower_bound_s']:.3f} s (gap {100 * d['lower_bound_gap']:.2f} %): "
                        f"{d['lower_bound_method']}"))
    times = [(k, f"{v:.3f} s") for k, v in sorted(t_of.items()) if isinstance(v, (int, float))]
    crit = tp.get("critical", [])
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>coordplan report: {html.escape(plan['problem']['name'])}</title><style>{STYLE}</style></head><body>",
        f"<h1>coordplan report: {html.escape(plan['problem']['name'])} ({plan['mode']} mode)</h1>",
        f"<p>Makespan <b>{plan['makespan_s']:.2f} s</b>; drilling span {plan['drilling_span_s']:.2f} s; robot idle "
        f"{plan['robot_idle_s']:.2f} s; {len(plan['holes'])} holes, {len(plan['supports'])} supports, "
        f"{fx['base_steps']} base steps. Units: mm, s; angles in degrees on this page.</p>",
        status, '<p id="img-check">images not checked</p>',
        "<h2>What was planned</h2>",
    ]
    by_section: dict[str, list[Any]] = {"planned": [], "clearance": [], "evidence": []}
    for path, alt in figures:
        key = "clearance" if path.name in CLEARANCE_FIGURES else "evidence" if path.name in EVIDENCE_FIGURES else "planned"
        by_section[key].append((path, alt))
    for path, alt in by_section["planned"]:
        parts.append(_img(path, alt))
    if animation is not None:
        parts.append("<h2>Animation</h2>" + _img(animation, "the plan from above: TCP, engaged heads, bases", "image/gif"))
    if by_section["clearance"] or clearance:
        parts.append("<h2>Clearance</h2>")
        cls = ' class="bad"'
        parts.append("<ul>" + "".join(f"<li{cls if bad else ''}>{html.escape(x)}</li>"
                                      for x, bad in clearance_lines(clearance)) + "</ul>")
        for path, alt in by_section["clearance"]:
            parts.append(_img(path, alt))
    parts += ["<h2>Why: solver evidence</h2>"]
    for path, alt in by_section["evidence"]:
        parts.append(_img(path, alt))
    parts += ["<h2>Solvers</h2>", _table(solvers, ("solver", "status")),
              "<h2>Stage times</h2>", _table(times, ("stage", "wall clock")),
              "<h2>What made the robot wait (binding constraints of the time plan)</h2>",
              "<ul>" + "".join(f"<li>{html.escape(c)}</li>" for c in crit[:30]) + "</ul>" if crit else "<p>None: the fixture never delayed the robot.</p>",
              "<h2>Problem and workcell</h2>", _table(params),
              IMG_CHECK_JS, "</body></html>"]
    return "\n".join(parts)


def failure_page(diag: dict[str, Any]) -> str:
    """The page of a run that could not plan (from its diagnostics.json)."""
    rows = [("error", diag.get("error", "")), ("kind", diag.get("kind", "")), ("problem", diag.get("problem", "")),
            ("culprits (holes, waypoints)", ", ".join(map(str, diag.get("culprits", []))) or "-"),
            ("constraint", diag.get("constraint", "") or "-")]
    details = diag.get("details", {})
    extra = ""
    if isinstance(details, dict) and details.get("waypoints"):
        extra = _table([(w.get("label", w.get("waypoint")), w.get("reason")) for w in details["waypoints"]],
                       ("waypoint", "reason"))
    viol = diag.get("violations", [])
    return "\n".join([
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>coordplan report: refused</title>",
        f"<style>{STYLE}</style></head><body><h1>coordplan: the problem could not be planned</h1>",
        f'<p class="bad">{html.escape(diag.get("error", ""))}</p>', '<p id="img-check">images not checked</p>',
        "<h2>What made it infeasible</h2>", _table(rows, ("item", "value")), extra,
        ("<h2>Violations</h2><ul>" + "".join(f"<li>{html.escape(v)}</li>" for v in viol) + "</ul>") if viol else "",
        IMG_CHECK_JS, "</body></html>"])


def markdown(plan: dict[str, Any], violations: list[str], figure_names: list[str],
             clearance: dict[str, Any] | None = None) -> str:
    """A short Markdown summary."""
    d = plan["diagnostics"]
    lines = [f"# coordplan report: {plan['problem']['name']} ({plan['mode']} mode)", "",
             f"- makespan {plan['makespan_s']:.2f} s, drilling span {plan['drilling_span_s']:.2f} s, robot idle {plan['robot_idle_s']:.2f} s",
             f"- {len(plan['holes'])} holes, {len(plan['supports'])} supports, {d['fixture']['base_steps']} base steps",
             f"- NLP {d['nlp']['status']} in {d['nlp']['iterations']} iterations; time plan {d['time_plan']['solved']} {d['time_plan']['status']}",
             f"- SARSA: {d['fixture']['sarsa_nonzero_gaps']} nonzero gaps in {d['fixture']['sarsa_moves']} moves",
             f"- validation: {'passed' if not violations else f'{len(violations)} violations'}"]
    cl = [("**warning:** " if bad else "") + x for x, bad in clearance_lines(clearance)]
    lines += [f"- Clearance: {cl[0]}"] + [f"  - {x}" for x in cl[1:]] + [""]
    lines += [f"![{n}]({n})" for n in figure_names]
    return "\n".join(lines) + "\n"
