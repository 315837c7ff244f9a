"""The report's figures (matplotlib, Agg backend: no display needed). Each returns a PNG path."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch, Polygon  # noqa: E402

from coordplan.report.clearance import samples  # noqa: E402
from coordplan.validator.chain import model_from_plan, tool_positions  # noqa: E402

if TYPE_CHECKING:
    from coordplan.planfile.model import PlanFile

#: Figure size [in] and resolution [dpi] of every PNG: 1200 x 720 pixels.
FIG_SIZE_IN = (10.0, 6.0)
DPI = 120
AGENT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
#: Samples of the TCP path drawn (the trajectory is thinned to this many) [-].
TCP_SAMPLES = 4000


def tcp_path(plan: PlanFile, max_samples: int = TCP_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """(t, TCP positions) over the trajectory, thinned to ``max_samples`` [s, mm]."""
    t, Q = samples(plan.robot)
    step = max(1, len(t) // max_samples)
    idx = np.r_[np.arange(0, len(t), step), len(t) - 1]
    model, fid = model_from_plan(plan.robot)
    P, _ = tool_positions(model, fid, Q[idx])
    return t[idx], P


def _save(fig: Any, path: Path) -> Path:  # a matplotlib Figure
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def bench_view(plan: PlanFile, out: Path) -> Path:
    """The bench from above: pins, sheet, holes in order, TCP path, heads and their bases (paper Fig. 4)."""
    fig, ax = plt.subplots(figsize=FIG_SIZE_IN)
    pins = {(p.row, p.col): p.xy for p in plan.bench.pins}
    xy = np.array(list(pins.values()))
    ax.scatter(xy[:, 0], xy[:, 1], s=14, c="0.6", marker="o", label="docking pins", zorder=1)
    if plan.sheet is not None:
        ax.add_patch(Polygon(np.array(plan.sheet.outline), closed=True, fill=True, fc="0.93", ec="0.4",
                             lw=1.0, label="sheet", zorder=0))
    _, P = tcp_path(plan)
    ax.plot(P[:, 0], P[:, 1], "-", c="0.25", lw=0.8, label="TCP path", zorder=2)
    H = np.array([h.position for h in plan.holes])
    ax.plot(H[:, 0], H[:, 1], "k.", ms=5, zorder=3)
    for i, h in enumerate(plan.holes):
        if len(plan.holes) <= 60 or i % max(1, len(plan.holes) // 30) == 0:
            ax.annotate(h.id, (h.position[0], h.position[1]), fontsize=6, xytext=(2, 2), textcoords="offset points")
    r = plan.fixture.head_side_mm / math.sqrt(3.0)
    for s in plan.supports:
        col = AGENT_COLOURS[s.agent % len(AGENT_COLOURS)]
        c = np.array(s.head_position[:2])
        tri = np.array([c + r * np.array([math.cos(a), math.sin(a)]) for a in (math.pi / 2 + k * 2 * math.pi / 3 for k in range(3))])
        ax.add_patch(Polygon(tri, closed=True, fc=col, ec=col, alpha=0.35, zorder=4))
        base = np.array([pins[p[0], p[1]] for p in s.base_pins])
        ax.add_patch(Polygon(base, closed=True, fill=False, ec=col, lw=1.2, ls="--", zorder=4))
        bc = base.mean(axis=0)
        ax.plot([bc[0], c[0]], [bc[1], c[1]], c=col, lw=0.6, alpha=0.7, zorder=4)
        ax.annotate(str(s.index + 1), (float(c[0]), float(c[1])), fontsize=7, color=col, ha="center", va="center", zorder=5)
    for a in range(plan.fixture.agents):
        ax.plot([], [], c=AGENT_COLOURS[a % len(AGENT_COLOURS)], lw=6, alpha=0.5, label=f"agent {a + 1}: heads, bases (dashed)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"{plan.problem.name}: bench from above, {len(plan.holes)} holes, {len(plan.supports)} supports")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return _save(fig, out)


def joints_and_tcp(plan: PlanFile, out: Path) -> Path:
    """Joint angles with their limits, and TCP x, y, z against time (paper Fig. 5a)."""
    t, Q = samples(plan.robot)
    step = max(1, len(t) // TCP_SAMPLES)
    lim = np.asarray(plan.robot.joint_limits)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=FIG_SIZE_IN, sharex=True)
    for j in range(6):
        line, = a1.plot(t[::step], np.degrees(Q[::step, j]), lw=1.0, label=f"J{j + 1}")
        for v in lim[j]:
            a1.axhline(math.degrees(v), color=line.get_color(), lw=0.5, ls=":")
    a1.set_ylabel("joint angle [deg] (limits dotted)")
    a1.legend(ncol=6, fontsize=7)
    tt, P = tcp_path(plan)
    for k, name in enumerate("xyz"):
        a2.plot(tt, P[:, k], lw=1.0, label=f"TCP {name}")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("TCP [mm]")
    a2.legend(fontsize=7)
    a1.set_title("joint angles and TCP position against time")
    return _save(fig, out)


def coordination(plan: PlanFile, out: Path) -> Path:
    """TCP x, y and the engaged heads' x, y against time, drilling shaded (paper Fig. 5b)."""
    fig, axes = plt.subplots(2, 1, figsize=FIG_SIZE_IN, sharex=True)
    tt, P = tcp_path(plan)
    for k, ax in enumerate(axes):
        ax.plot(tt, P[:, k], c="k", lw=1.0, label=f"TCP {'xy'[k]}")
        for h in plan.holes:
            ax.axvspan(h.drill_start_s, h.drill_end_s, color="0.85", lw=0)
        for s in plan.supports:
            col = AGENT_COLOURS[s.agent % len(AGENT_COLOURS)]
            ax.plot([s.engaged_s, s.released_s], [s.head_position[k]] * 2, c=col, lw=2.5)
        ax.set_ylabel(f"{'xy'[k]} [mm]")
    for a in range(plan.fixture.agents):
        axes[0].plot([], [], c=AGENT_COLOURS[a % len(AGENT_COLOURS)], lw=2.5, label=f"head of agent {a + 1} (engaged)")
    axes[0].plot([], [], c="0.85", lw=6, label="drilling")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].set_xlabel("t [s]")
    axes[0].set_title("coordination: TCP and engaged heads against time")
    return _save(fig, out)


def gantt(plan: PlanFile, out: Path) -> Path:
    """Robot segments (and waits) and every agent's actions and supports over time."""
    fig, ax = plt.subplots(figsize=FIG_SIZE_IN)
    colours = {"home-move": "0.6", "transfer": "tab:cyan", "stroke": "tab:red"}
    prev_end = 0.0
    for seg in plan.segments or []:  # a hand-broken plan may have none (the report lists the violation)
        ax.barh(0, seg.end_s - seg.start_s, left=seg.start_s, color=colours.get(seg.kind.value, "0.5"), height=0.6)
        if seg.start_s > prev_end + 1e-6:
            ax.barh(0, seg.start_s - prev_end, left=prev_end, color="white", ec="k", hatch="///", height=0.6)
        prev_end = seg.end_s
    act_col = {"release": "tab:gray", "park": "tab:olive", "sad-step": "tab:purple", "pkm-rotation": "tab:pink",
               "approach": "tab:olive", "engage": "tab:gray"}
    n_ag = plan.fixture.agents
    for mv in plan.fixture_actions or []:
        y = 1 + mv.agent
        for a in mv.actions:
            ax.barh(y, a.end_s - a.start_s, left=a.start_s, color=act_col.get(a.name, "0.5"), height=0.35)
    for s in plan.supports:
        y = 1 + s.agent
        col = AGENT_COLOURS[s.agent % len(AGENT_COLOURS)]
        ax.barh(y + 0.3, s.released_s - s.engaged_s, left=s.engaged_s, color=col, height=0.2, alpha=0.8)
    ax.set_yticks(range(n_ag + 1), ["robot"] + [f"agent {a + 1}" for a in range(n_ag)])
    handles = [Patch(color=col, label=name) for name, col in [
        ("stroke", colours["stroke"]), ("transfer", colours["transfer"]), ("home move", colours["home-move"]),
        ("base step", act_col["sad-step"]), ("PKM rotation", act_col["pkm-rotation"]),
        ("release / engage", act_col["release"]), ("park / approach", act_col["park"])]]
    handles.append(Patch(fc="white", ec="k", hatch="///", label="robot waits"))
    handles += [Patch(color=AGENT_COLOURS[a % len(AGENT_COLOURS)], alpha=0.8, label=f"head of agent {a + 1} engaged")
                for a in range(n_ag)]
    ax.legend(handles=handles, fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.1))
    ax.invert_yaxis()
    ax.set_xlabel("t [s]")
    ax.set_title(f"time plan: makespan {plan.makespan_s:.2f} s, robot idle {plan.robot_idle_s:.2f} s")
    return _save(fig, out)


def solver_evidence(plan: PlanFile, out: Path) -> Path:
    """IPOPT convergence, per-waypoint residuals and margins, eta usage, SARSA curves, robot waits."""
    d = plan.diagnostics
    nlp = d.nlp
    fig, axes = plt.subplots(2, 3, figsize=(FIG_SIZE_IN[0] * 1.2, FIG_SIZE_IN[1]))
    ax = axes[0, 0]
    h = nlp.history or {}
    if h.get("inf_pr"):
        ax.semilogy(np.maximum(h["inf_pr"], 1e-16), label="primal infeasibility")
        ax.semilogy(np.maximum(h["inf_du"], 1e-16), label="dual infeasibility")
        ax.legend(fontsize=7)
    ax.set_title(f"IPOPT: {nlp.solver_status}, {nlp.iterations} iterations", fontsize=9)
    ax.set_xlabel("iteration")
    pw = nlp.per_waypoint or {}
    ax = axes[0, 1]
    if pw.get("residual_mm"):
        ax.semilogy(np.maximum(pw["residual_mm"], 1e-16), ".", ms=2, label="TCP residual [mm]")
        ax.semilogy(np.maximum(pw["axis_error_rad"], 1e-16), ".", ms=2, label="axis error [rad]")
        ax.legend(fontsize=7)
    ax.set_title("per waypoint: residuals", fontsize=9)
    ax.set_xlabel("waypoint")
    ax = axes[0, 2]
    if pw.get("limit_margin_rad"):
        ax.plot(pw["limit_margin_rad"], lw=0.8, label="smallest joint-limit margin [rad]")
        ax.plot(range(1, len(pw["eta_usage"]) + 1), pw["eta_usage"], lw=0.8, label="largest step / eta")
        ax.axhline(1.0, c="r", lw=0.6, ls=":")
        ax.legend(fontsize=7)
    ax.set_title("per waypoint: limit margin, eta usage", fontsize=9)
    ax.set_xlabel("waypoint")
    ax = axes[1, 0]
    for m in d.sarsa[:12]:
        line, = ax.plot(m.curve, lw=0.8)
        ax.axhline(-m.optimum_s, color=line.get_color(), lw=0.5, ls=":")
    ax.set_title("SARSA return per episode (dotted: minus the optimum)", fontsize=9)
    ax.set_xlabel("episode")
    ax.set_ylabel("return [s]")
    ax = axes[1, 1]
    gaps = [m.gap_s for m in d.sarsa]
    if gaps:
        ax.bar(range(1, len(gaps) + 1), gaps)
        if not any(abs(g) > 1e-9 for g in gaps):
            ax.text(0.5, 0.5, f"all {len(gaps)} moves at the exact optimum", transform=ax.transAxes,
                    ha="center", va="center")
    ax.set_title(f"SARSA gap to the optimum per move ({sum(1 for g in gaps if abs(g) > 1e-9)} nonzero)", fontsize=9)
    ax.set_xlabel("move")
    ax.set_ylabel("gap [s]")
    ax = axes[1, 2]
    waits = d.time_plan.waits or []
    segs = plan.segments
    shown = [(segs[w.before_segment].start_s, w.wait_s) for w in waits if segs and 0 <= w.before_segment < len(segs)]
    if shown:  # waits before segments a hand-broken plan no longer has are left out (the report lists them)
        ax.bar([a for a, _ in shown], [b for _, b in shown], width=max(1.0, plan.makespan_s / 100), align="edge")
    ax.set_xlim(0.0, plan.makespan_s)
    ax.set_title(f"robot waits for the fixture: {plan.robot_idle_s:.1f} s in all", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("wait [s]")
    return _save(fig, out)


# --- clearance ----------------------------------------------------------------------------------

#: Colours of the robot's bodies in the clearance figures (the closest body is drawn in red).
BODY_COLOURS = ("0.55", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                "tab:cyan", "tab:blue", "gold")
#: Points kept of the clearance curve (window minima, so no minimum is lost) [-].
CLEARANCE_SAMPLES = 4000
#: Half width of the close-up around the closest point [mm].
CLOSE_UP_MM = 160.0
#: Points this close to the outline count as on the sheet in the elevation's section [mm].
EDGE_TOL_MM = 1.0


def _no_bodies(out: Path, size: tuple[float, float], what: str) -> Path:
    fig, ax = plt.subplots(figsize=size)
    ax.text(0.5, 0.5, f"{what}: the plan file has no collision bodies (robot.bodies) or no sheet",
            ha="center", va="center", transform=ax.transAxes)
    ax.set_axis_off()
    return _save(fig, out)


def _body_colour(plan: PlanFile, name: str) -> str:
    """One colour per body, the same in both clearance figures (by the body's place in the file)."""
    names = [b.name for b in plan.robot.bodies or []]
    return BODY_COLOURS[names.index(name) % len(BODY_COLOURS)] if name in names else "0.5"


def has_bodies(plan: PlanFile) -> bool:
    """True when the plan carries collision bodies and a sheet (the clearance figures need both)."""
    return bool(plan.robot.bodies) and plan.sheet is not None


def _strokes(plan: PlanFile) -> list[tuple[float, float]]:
    return [(h.drill_start_s, h.drill_end_s) for h in plan.holes]


def clearance_pose(plan: PlanFile, out: Path, curve: Any = None) -> Path:
    """The arm's bodies over the sheet at the moment of least clearance: a side elevation in the
    vertical plane through the base axis and the TCP, a close-up of it around the closest point,
    and the view from above."""
    from coordplan.report import clearance as C

    size = (FIG_SIZE_IN[0] * 1.2, FIG_SIZE_IN[1])
    if not has_bodies(plan):
        return _no_bodies(out, size, "least clearance")
    curve = curve if curve is not None else C.clearance_curve(plan)
    least = C.least_clearance(plan, curve)
    ps = C.pose(plan, least["time_s"])
    sheet = plan.sheet
    assert sheet is not None  # has_bodies(plan)
    need = C.required_clearance_mm(plan)
    base, tcp = ps["base"], ps["tcp"]
    e = tcp[:2] - base[:2]
    e = e / np.linalg.norm(e) if np.linalg.norm(e) > 1e-6 else np.array([1.0, 0.0])
    elev = np.array([[e[0], e[1], 0.0], [0.0, 0.0, 1.0]])  # (s, z): s along base -> TCP from the base axis
    top = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

    def to_s(P: np.ndarray) -> np.ndarray:
        P = np.atleast_2d(P)
        return np.column_stack([(P[:, :2] - base[:2]) @ e, P[:, 2]])

    # The body that realises the least clearance, and its point and the sheet's below it.
    items = ps["bodies"]
    names = [it["body"].name for it in items]
    hot = least["body"] if least["body"] in names else None
    hot_item = items[names.index(hot)] if hot else None
    if hot_item is not None and "over_sheet" in hot_item:
        over = np.isfinite(hot_item["over_sheet"])
        p_body = hot_item["over_sheet_point"] if over else hot_item["anywhere_point"]
        gap_here = hot_item["over_sheet"] if over else hot_item["anywhere"]
    else:
        p_body, gap_here = tcp, math.nan
    p_sheet = np.array([p_body[0], p_body[1], float(C.surface_height(sheet, p_body[0], p_body[1]))])
    outline = np.asarray(sheet.outline, dtype=float)
    on_edge = bool(_dist_to_outline(p_body[None, :2], outline)[0] < 1e-3)

    fig = plt.figure(figsize=size)
    gs = fig.add_gridspec(1, 3, width_ratios=[4.2, 2.6, 3.6])
    a_el, a_zoom, a_top = fig.add_subplot(gs[0]), fig.add_subplot(gs[1]), fig.add_subplot(gs[2])

    # The sheet in elevation: its silhouette (light), its section in the plane (the surface line),
    # the required clearance above the section (dashed).
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 40))
    gpts = np.column_stack([gx.ravel(), gy.ravel()])
    gpts = gpts[C.inside(outline, gpts[:, 0], gpts[:, 1])]
    bnd = np.vstack([np.linspace(outline[i], outline[(i + 1) % len(outline)], 50) for i in range(len(outline))])
    spts = np.vstack([gpts, bnd])
    zt = C.surface_height(sheet, spts[:, 0], spts[:, 1])
    th = sheet.thickness_mm
    sil = np.vstack([to_s(np.column_stack([spts, zt])), to_s(np.column_stack([spts, zt - th]))])
    # The section is taken by the vertical plane through the closest point parallel to the
    # elevation's plane (the same projection), so the surface line is the one under that point.
    s_line = np.linspace(-3000.0, 3000.0, 6001)
    off = p_body[:2] - base[:2] - float((p_body[:2] - base[:2]) @ e) * e
    line_xy = base[:2] + off + s_line[:, None] * e
    ins = C.inside(outline, line_xy[:, 0], line_xy[:, 1]) | (_dist_to_outline(line_xy, outline) < EDGE_TOL_MM)
    z_line = np.where(ins, C.surface_height(sheet, line_xy[:, 0], line_xy[:, 1]), np.nan)
    for ax in (a_el, a_zoom):
        ax.add_patch(Polygon(C.hull(sil), closed=True, fc="0.9", ec="0.75", lw=0.6, zorder=1))
        ax.plot(s_line, z_line, c="k", lw=1.6, zorder=3)
        ax.plot(s_line, z_line + need, c="tab:red", lw=1.0, ls="--", zorder=3)
    a_el.plot([], [], c="k", lw=1.6, label="sheet surface under the closest point")
    a_el.add_patch(Polygon(np.zeros((3, 2)), fc="0.9", ec="0.75", label="sheet (all of it, projected)"))
    a_el.plot([], [], c="tab:red", lw=1.0, ls="--", label=f"required clearance {need:g} mm above the surface")

    # Engaged heads (cups) at this moment.
    side, hh = plan.fixture.head_side_mm, plan.fixture.head_height_mm
    for s_ in plan.supports:
        if not (s_.engaged_s <= ps["t"] <= s_.released_s):
            continue
        col = AGENT_COLOURS[s_.agent % len(AGENT_COLOURS)]
        h = np.asarray(s_.head_position, dtype=float)
        yaw = s_.head_yaw_rad
        R = side / math.sqrt(3.0)
        cup = np.array([[h[0] + R * math.cos(yaw + k * 2 * math.pi / 3), h[1] + R * math.sin(yaw + k * 2 * math.pi / 3)]
                        for k in range(3)])
        kw: dict[str, Any] = dict(closed=True, fc="none", ec=col, hatch="////", lw=1.0, zorder=2)
        a_top.add_patch(Polygon(cup, **kw))
        prism = np.vstack([np.column_stack([cup, np.full(3, h[2])]), np.column_stack([cup, np.full(3, h[2] - hh)])])
        for ax in (a_el, a_zoom):
            ax.add_patch(Polygon(C.hull(to_s(prism)), **kw))
        a_el.add_patch(Polygon(np.zeros((3, 2)), label=f"head of agent {s_.agent + 1} (engaged, under the sheet)", **kw))

    # The sheet from above, the pins, the holes.
    a_top.add_patch(Polygon(outline, closed=True, fc="0.92", ec="0.3", lw=1.0, zorder=1))
    pins = np.array([p.xy for p in plan.bench.pins])
    a_top.scatter(pins[:, 0], pins[:, 1], s=10, c="0.65", zorder=1)
    H = np.array([hh_.position for hh_ in plan.holes])
    a_top.plot(H[:, 0], H[:, 1], "k.", ms=3, zorder=2)
    a_top.plot(*(base[:2] + np.array([[-3000.0], [3000.0]]) * e).T, c="0.4", lw=0.7, ls="-.", zorder=2)

    # The bodies: outlines in both projections, drawn lowest first (from above the highest is on top).
    order = sorted(range(len(items)), key=lambda i: float(items[i]["a"][2] + items[i]["b"][2]))
    for i in order:
        it = items[i]
        b = it["body"]
        is_hot = b.name == hot
        col = "tab:red" if is_hot else ("0.55" if b.frame == 0 else _body_colour(plan, b.name))
        kw = dict(closed=True, fc=col, ec="darkred" if is_hot else "0.2", alpha=0.55 if not is_hot else 0.75,
                  lw=1.4 if is_hot else 0.6, zorder=5 + (10 if is_hot else 0))
        if b.frame == 0:  # the fixed base at the ceiling: outline only, so the arm under it shows
            kw.update(fill=False, ec="0.35", ls="--", lw=0.9, alpha=1.0, zorder=4)
        el = C.projected_outline(b, it["a"], it["b"], elev)
        el[:, 0] -= float(base[:2] @ e)
        for ax in (a_el, a_zoom):
            ax.add_patch(Polygon(el, **kw))
        a_top.add_patch(Polygon(C.projected_outline(b, it["a"], it["b"], top), **kw))
        label = b.name.replace("_", " ") + (" (fixed)" if b.frame == 0 else "") + (" (cutting)" if b.cutting else "")
        if b.frame == 0:
            a_top.plot([], [], c="0.35", ls="--", lw=0.9, label=label)
        else:
            a_top.plot([], [], c=col, lw=6, alpha=0.6, label=label)
    tcp_s = to_s(tcp)[0]
    for ax in (a_el, a_zoom):
        ax.plot(*tcp_s, "k+", ms=8, zorder=30)
    a_top.plot(tcp[0], tcp[1], "k+", ms=8, zorder=30)

    # The closest point: body point, the sheet below it, the value.
    pb, pq = to_s(p_body)[0], to_s(p_sheet)[0]
    for ax in (a_el, a_zoom):
        ax.annotate("", xy=pq, xytext=pb, arrowprops=dict(arrowstyle="<->", color="darkred", lw=1.2), zorder=40)
        ax.plot(*pb, "o", c="darkred", ms=3, zorder=41)
    a_top.plot(p_body[0], p_body[1], "o", mfc="none", mec="darkred", ms=12, mew=1.5, zorder=41)
    a_zoom.annotate(f"{gap_here:.1f} mm high", pb, xytext=(6, 4), textcoords="offset points", fontsize=8, color="darkred",
                    zorder=42)

    # Limits.
    all_el = np.vstack([to_s(np.vstack([it["a"], it["b"]])) for it in items])
    rmax = max(it["body"].radius for it in items)
    sil_s = C.hull(sil)
    s0 = min(all_el[:, 0].min() - rmax, sil_s[:, 0].min()) - 40.0
    s1 = max(all_el[:, 0].max() + rmax, sil_s[:, 0].max()) + 40.0
    z0, z1 = sil_s[:, 1].min() - 120.0, all_el[:, 1].max() + rmax
    a_el.set_xlim(max(s0, -1500.0), min(s1, 3000.0))
    a_el.set_ylim(z0, z1 + 60)
    a_el.set_aspect("equal", adjustable="box")
    a_zoom.set_xlim(pb[0] - CLOSE_UP_MM * 0.75, pb[0] + CLOSE_UP_MM * 0.75)
    a_zoom.set_ylim(pq[1] - CLOSE_UP_MM * 0.6, pq[1] + CLOSE_UP_MM * 1.4)
    a_zoom.set_aspect("equal", adjustable="box")
    fp = np.vstack([C.projected_outline(it["body"], it["a"], it["b"], top) for it in items] + [outline])
    a_top.set_xlim(fp[:, 0].min() - 60, fp[:, 0].max() + 60)
    a_top.set_ylim(fp[:, 1].min() - 60, fp[:, 1].max() + 60)
    a_top.set_aspect("equal", adjustable="box")

    a_el.set_xlabel("s: horizontal distance from the base axis towards the TCP [mm]")
    a_el.set_ylabel("z [mm]")
    a_el.set_title("side elevation: vertical plane through the base axis and the TCP", fontsize=9)
    a_zoom.set_xlabel("s [mm]")
    a_zoom.set_title("close-up at the closest point", fontsize=9)
    a_top.set_xlabel("x [mm]")
    a_top.set_ylabel("y [mm]")
    a_top.set_title("from above (dash-dot: the elevation's plane)", fontsize=9)
    a_el.legend(loc="upper right", fontsize=6.5, framealpha=0.85)
    a_top.legend(loc="upper left", fontsize=6, framealpha=0.85, ncol=2)
    where = " at its edge" if on_edge else ""
    src = ("the validator's record, coal's distance" if least["source"] == "validator" else
           "the independent check, height above the sheet from the DH table")
    fig.suptitle(f"least clearance: {least['min_mm']:.2f} mm at t = {least['time_s']:.3f} s, "
                 f"{str(least['body']).replace('_', ' ')} to the {least['obstacle']}{where}; {src}; "
                 f"required {need:g} mm", fontsize=10)
    rec = least["record"]
    if least["source"] == "independent" and rec is not None:
        fig.text(0.5, 0.005, f"the validator's record ({rec.min_mm:.2f} mm at {rec.time_s:.3f} s, "
                 f"{rec.body} to the {rec.obstacle}) is above this: it is not the plan's least clearance",
                 ha="center", va="bottom", fontsize=8, color="darkred")
    fig.tight_layout(rect=(0, 0.03, 1, 0.95))
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


def _dist_to_outline(P: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """Horizontal distance of points P (n, 2) to the outline's edges [mm]."""
    best = np.full(len(P), np.inf)
    for i in range(len(outline)):
        a, b = outline[i], outline[(i + 1) % len(outline)]
        d = b - a
        L2 = float(d @ d)
        s = np.zeros(len(P)) if L2 <= 0 else np.clip((P - a) @ d / L2, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(P - (a + s[:, None] * d), axis=1))
    return best


def clearance_time(plan: PlanFile, out: Path, curve: Any = None) -> Path:
    """Clearance against time: every sample's smallest height of an arm body above the sheet
    (window minima kept), the required clearance, strokes shaded, which body is lowest."""
    from coordplan.report import clearance as C

    if not has_bodies(plan):
        return _no_bodies(out, FIG_SIZE_IN, "clearance against time")
    curve = curve if curve is not None else C.clearance_curve(plan)
    need = C.required_clearance_mm(plan)
    fig, (ax, strip) = plt.subplots(2, 1, figsize=FIG_SIZE_IN, sharex=True, gridspec_kw={"height_ratios": [5, 1]})
    for a, b in _strokes(plan):
        ax.axvspan(a, b, color="0.88", lw=0)
    idx = C.decimate_min(curve.over_sheet, CLEARANCE_SAMPLES)
    ida = C.decimate_min(curve.anywhere, CLEARANCE_SAMPLES)
    y = np.where(np.isfinite(curve.over_sheet[idx]), curve.over_sheet[idx], np.nan)
    ya = curve.anywhere[ida]
    positive = bool(np.nanmin(np.r_[y, ya, [np.inf]]) > 0.5)
    ax.plot(curve.t[ida], ya, c="0.6", lw=0.7, label="lowest body above the surface extended beyond the sheet "
            "(the planner's rule)")
    ax.plot(curve.t[idx], y, c="k", lw=1.0, label="lowest body above the sheet (points over its outline)")
    ax.axhline(need, c="tab:red", ls="--", lw=1.0, label=f"required clearance {need:g} mm")
    g, tg, bg = curve.minimum("over_sheet")
    if math.isfinite(g):
        ax.plot(tg, g, "o", mfc="none", mec="k", ms=9, mew=1.4,
                label=f"least: {g:.2f} mm at {tg:.3f} s ({bg.replace('_', ' ')})")
    rec = plan.clearance
    if rec is not None:
        ax.plot(rec.time_s, rec.min_mm, "x", c="tab:blue", ms=9, mew=1.6,
                label=f"validator's record (coal distance): {rec.min_mm:.2f} mm at {rec.time_s:.3f} s "
                      f"({rec.body.replace('_', ' ')} to the {rec.obstacle})")
    ax.plot([], [], c="0.88", lw=6, label="strokes (the bit is exempt; the spindle is not)")
    if positive:
        from matplotlib.ticker import FuncFormatter

        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "125" else "")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(plain)
    ax.set_ylabel("height above the sheet [mm]" + (" (log)" if positive else ""))
    ax.legend(fontsize=7, loc="upper center", framealpha=0.85)
    ax.set_title(f"clearance against time, every sample from the plan's DH table "
                 f"({len(curve.t)} samples; sheet slope up to {math.degrees(curve.slope_rad):.1f} deg)", fontsize=10)
    # Which body is lowest over the sheet, as a strip of runs (every sample, not the thinned ones).
    who = curve.over_body
    if len(who):
        cut = np.r_[0, np.nonzero(np.diff(who))[0] + 1, len(who)]
        t_end = np.r_[curve.t[1:], curve.t[-1]]
        for j, name in enumerate(curve.names):
            runs = [(float(curve.t[a]), float(t_end[b - 1] - curve.t[a])) for a, b in zip(cut[:-1], cut[1:]) if who[a] == j]
            if runs:
                strip.broken_barh(runs, (0.0, 1.0), color=_body_colour(plan, name), lw=0, label=name.replace("_", " "))
    handles, _ = strip.get_legend_handles_labels()
    if (curve.over_body < 0).any():
        handles.append(Patch(fc="white", ec="0.5", label="none over the sheet"))
    strip.set_yticks([])
    strip.set_ylabel("lowest", fontsize=8)
    strip.set_xlabel("t [s]")
    strip.set_xlim(0.0, float(curve.t[-1]) if len(curve.t) else 1.0)
    strip.legend(handles=handles, fontsize=6, ncol=8, loc="upper center", bbox_to_anchor=(0.5, -0.55), frameon=False)
    return _save(fig, out)
