"""The report's figures (matplotlib, Agg backend: no display needed). Each returns a PNG path."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch, Polygon  # noqa: E402

from coordplan.plan.validate import _tcp, model_from_plan  # noqa: E402

#: Figure size [in] and resolution [dpi] of every PNG: 1200 x 720 pixels.
FIG_SIZE_IN = (10.0, 6.0)
DPI = 120
AGENT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
#: Samples of the TCP path drawn (the trajectory is thinned to this many) [-].
TCP_SAMPLES = 4000


def tcp_path(plan: dict[str, Any], max_samples: int = TCP_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """(t, TCP positions) over the trajectory, thinned to ``max_samples`` [s, mm]."""
    t = np.asarray(plan["robot"]["trajectory"]["t"])
    Q = np.asarray(plan["robot"]["trajectory"]["q"])
    step = max(1, len(t) // max_samples)
    idx = np.r_[np.arange(0, len(t), step), len(t) - 1]
    model, fid = model_from_plan(plan["robot"])
    P, _ = _tcp(model, fid, Q[idx])
    return t[idx], P


def _save(fig, path: Path) -> Path:  # noqa: ANN001
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def bench_view(plan: dict[str, Any], out: Path) -> Path:
    """The bench from above: pins, sheet, holes in order, TCP path, heads and their bases (paper Fig. 4)."""
    fig, ax = plt.subplots(figsize=FIG_SIZE_IN)
    pins = {(p["row"], p["col"]): p["xy"] for p in plan["bench"]["pins"]}
    xy = np.array(list(pins.values()))
    ax.scatter(xy[:, 0], xy[:, 1], s=14, c="0.6", marker="o", label="docking pins", zorder=1)
    if "sheet" in plan:
        ax.add_patch(Polygon(np.array(plan["sheet"]["outline"]), closed=True, fill=True, fc="0.93", ec="0.4",
                             lw=1.0, label="sheet", zorder=0))
    _, P = tcp_path(plan)
    ax.plot(P[:, 0], P[:, 1], "-", c="0.25", lw=0.8, label="TCP path", zorder=2)
    H = np.array([h["position"] for h in plan["holes"]])
    ax.plot(H[:, 0], H[:, 1], "k.", ms=5, zorder=3)
    for i, h in enumerate(plan["holes"]):
        if len(plan["holes"]) <= 60 or i % max(1, len(plan["holes"]) // 30) == 0:
            ax.annotate(h["id"], h["position"][:2], fontsize=6, xytext=(2, 2), textcoords="offset points")
    side = float(plan["fixture"].get("head_side_mm", 100.0))
    r = side / math.sqrt(3.0)
    for s in plan["supports"]:
        col = AGENT_COLOURS[s["agent"] % len(AGENT_COLOURS)]
        c = np.array(s["head_position"][:2])
        tri = np.array([c + r * np.array([math.cos(a), math.sin(a)]) for a in (math.pi / 2 + k * 2 * math.pi / 3 for k in range(3))])
        ax.add_patch(Polygon(tri, closed=True, fc=col, ec=col, alpha=0.35, zorder=4))
        base = np.array([pins[tuple(p)] for p in s["base_pins"]])
        ax.add_patch(Polygon(base, closed=True, fill=False, ec=col, lw=1.2, ls="--", zorder=4))
        bc = base.mean(axis=0)
        ax.plot([bc[0], c[0]], [bc[1], c[1]], c=col, lw=0.6, alpha=0.7, zorder=4)
        ax.annotate(str(s["index"] + 1), c, fontsize=7, color=col, ha="center", va="center", zorder=5)
    for a in range(int(plan["fixture"]["agents"])):
        ax.plot([], [], c=AGENT_COLOURS[a % len(AGENT_COLOURS)], lw=6, alpha=0.5, label=f"agent {a + 1}: heads, bases (dashed)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"{plan['problem']['name']}: bench from above, {len(plan['holes'])} holes, {len(plan['supports'])} supports")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return _save(fig, out)


def joints_and_tcp(plan: dict[str, Any], out: Path) -> Path:
    """Joint angles with their limits, and TCP x, y, z against time (paper Fig. 5a)."""
    t = np.asarray(plan["robot"]["trajectory"]["t"])
    Q = np.asarray(plan["robot"]["trajectory"]["q"])
    step = max(1, len(t) // TCP_SAMPLES)
    lim = np.asarray(plan["robot"]["joint_limits"])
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


def coordination(plan: dict[str, Any], out: Path) -> Path:
    """TCP x, y and the engaged heads' x, y against time, drilling shaded (paper Fig. 5b)."""
    fig, axes = plt.subplots(2, 1, figsize=FIG_SIZE_IN, sharex=True)
    tt, P = tcp_path(plan)
    for k, ax in enumerate(axes):
        ax.plot(tt, P[:, k], c="k", lw=1.0, label=f"TCP {'xy'[k]}")
        for h in plan["holes"]:
            ax.axvspan(h["drill_start_s"], h["drill_end_s"], color="0.85", lw=0)
        for s in plan["supports"]:
            col = AGENT_COLOURS[s["agent"] % len(AGENT_COLOURS)]
            ax.plot([s["engaged_s"], s["released_s"]], [s["head_position"][k]] * 2, c=col, lw=2.5)
        ax.set_ylabel(f"{'xy'[k]} [mm]")
    for a in range(int(plan["fixture"]["agents"])):
        axes[0].plot([], [], c=AGENT_COLOURS[a % len(AGENT_COLOURS)], lw=2.5, label=f"head of agent {a + 1} (engaged)")
    axes[0].plot([], [], c="0.85", lw=6, label="drilling")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].set_xlabel("t [s]")
    axes[0].set_title("coordination: TCP and engaged heads against time")
    return _save(fig, out)


def gantt(plan: dict[str, Any], out: Path) -> Path:
    """Robot segments (and waits) and every agent's actions and supports over time."""
    fig, ax = plt.subplots(figsize=FIG_SIZE_IN)
    colours = {"home-move": "0.6", "transfer": "tab:cyan", "stroke": "tab:red"}
    segs = plan["segments"]
    prev_end = 0.0
    for s in segs:
        ax.barh(0, s["end_s"] - s["start_s"], left=s["start_s"], color=colours.get(s["kind"], "0.5"), height=0.6)
        if s["start_s"] > prev_end + 1e-6:
            ax.barh(0, s["start_s"] - prev_end, left=prev_end, color="white", ec="k", hatch="///", height=0.6)
        prev_end = s["end_s"]
    act_col = {"release": "tab:gray", "park": "tab:olive", "sad-step": "tab:purple", "pkm-rotation": "tab:pink",
               "approach": "tab:olive", "engage": "tab:gray"}
    n_ag = int(plan["fixture"]["agents"])
    for mv in plan.get("fixture_actions", []):
        y = 1 + mv["agent"]
        for a in mv["actions"]:
            ax.barh(y, a["end_s"] - a["start_s"], left=a["start_s"], color=act_col.get(a["name"], "0.5"), height=0.35)
    for s in plan["supports"]:
        y = 1 + s["agent"]
        col = AGENT_COLOURS[s["agent"] % len(AGENT_COLOURS)]
        ax.barh(y + 0.3, s["released_s"] - s["engaged_s"], left=s["engaged_s"], color=col, height=0.2, alpha=0.8)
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
    ax.set_title(f"time plan: makespan {plan['makespan_s']:.2f} s, robot idle {plan['robot_idle_s']:.2f} s")
    return _save(fig, out)


def solver_evidence(plan: dict[str, Any], out: Path) -> Path:
    """IPOPT convergence, per-waypoint residuals and margins, eta usage, SARSA curves, robot waits."""
    d = plan["diagnostics"]
    nlp = d["nlp"]
    fig, axes = plt.subplots(2, 3, figsize=(FIG_SIZE_IN[0] * 1.2, FIG_SIZE_IN[1]))
    ax = axes[0, 0]
    h = nlp.get("history", {})
    if h.get("inf_pr"):
        ax.semilogy(np.maximum(h["inf_pr"], 1e-16), label="primal infeasibility")
        ax.semilogy(np.maximum(h["inf_du"], 1e-16), label="dual infeasibility")
        ax.legend(fontsize=7)
    ax.set_title(f"IPOPT: {nlp['solver_status']}, {nlp['iterations']} iterations", fontsize=9)
    ax.set_xlabel("iteration")
    pw = nlp.get("per_waypoint", {})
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
    for m in d.get("sarsa", [])[:12]:
        line, = ax.plot(m["curve"], lw=0.8)
        ax.axhline(-m["optimum_s"], color=line.get_color(), lw=0.5, ls=":")
    ax.set_title("SARSA return per episode (dotted: minus the optimum)", fontsize=9)
    ax.set_xlabel("episode")
    ax.set_ylabel("return [s]")
    ax = axes[1, 1]
    gaps = [m["gap_s"] for m in d.get("sarsa", [])]
    if gaps:
        ax.bar(range(1, len(gaps) + 1), gaps)
        if not any(abs(g) > 1e-9 for g in gaps):
            ax.text(0.5, 0.5, f"all {len(gaps)} moves at the exact optimum", transform=ax.transAxes,
                    ha="center", va="center")
    ax.set_title(f"SARSA gap to the optimum per move ({sum(1 for g in gaps if abs(g) > 1e-9)} nonzero)", fontsize=9)
    ax.set_xlabel("move")
    ax.set_ylabel("gap [s]")
    ax = axes[1, 2]
    waits = d["time_plan"].get("waits", [])
    segs = plan["segments"]
    if waits:
        ts = [segs[w["before_segment"]]["start_s"] for w in waits]
        ax.bar(ts, [w["wait_s"] for w in waits], width=max(1.0, plan["makespan_s"] / 100), align="edge")
    ax.set_xlim(0.0, plan["makespan_s"])
    ax.set_title(f"robot waits for the fixture: {plan['robot_idle_s']:.1f} s in all", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("wait [s]")
    return _save(fig, out)
