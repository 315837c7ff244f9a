"""The benchmark summary (Markdown, medians) with the side-by-side comparisons and the scaling fit."""

from __future__ import annotations

import math
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from coordplan.bench.cases import PAPER_SARSA_S, REAL_PLANNER_SPAN_S
from coordplan.bench.runner import median
from coordplan.report.tables import markdown_table


def _group(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    g: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        g[(r["case"], r["mode"], r["stage"])].append(r)
    return g


def _med(rs: list[dict[str, Any]], key: str | None = None) -> float:
    if key is None:
        return median([r["seconds"] for r in rs])
    vals = [r["figures"][key] for r in rs if isinstance(r["figures"].get(key), (int, float))]
    return median([float(v) for v in vals])


def fit_exponent(ns: list[float], ts: list[float]) -> float:
    """Slope of log t against log n (nan with fewer than 2 points)."""
    pts = [(n, t) for n, t in zip(ns, ts) if n > 0 and t > 0 and math.isfinite(t)]
    if len(pts) < 2:
        return math.nan
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def summarise(rows: list[dict[str, Any]], machine: dict[str, Any], plot: Path | None = None) -> str:
    """The Markdown summary of every row measured so far."""
    g = _group(rows)
    cases = sorted({r["case"] for r in rows}, key=lambda c: (c.startswith("scale_"), c))
    modes = sorted({r["mode"] for r in rows})
    holes = {r["case"]: r["holes"] for r in rows}
    reps = max((r["repeat"] for r in rows), default=0) + 1
    v = machine.get("versions", {})
    out = [
        f"Measured {time.strftime('%Y-%m-%d')} on {machine.get('cpu')} ({machine.get('cores')} cores), "
        f"Python {machine.get('python')}; " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".",
        f"Medians over up to {reps} repeats; every stage of a case ran in the same process, one after the other.",
        "",
        "## Per problem and mode",
        "",
    ]
    table: list[list[Any]] = []
    refusals: list[str] = []
    for c in cases:
        for m in modes:
            p = g.get((c, m, "plan"))
            if not p:
                e = g.get((c, m, "error"))
                if e:
                    refusals.append(f"- {c}, {m}: {e[0]['figures']['error']}")
                    table.append([c, holes[c], m, "refused (below)"])
                continue
            table.append([c, holes[c], m, f"{_med(p, 'makespan_s'):.2f}", f"{_med(p, 'drilling_span_s'):.2f}",
                         f"{_med(p, 'robot_idle_s'):.2f}", f"{_med(p, 'supports'):.0f}", f"{_med(p, 'base_steps'):.0f}",
                         f"{_med(g[(c, m, 'nlp')]):.3f}", f"{_med(g[(c, m, 'timing')]):.3f}",
                         f"{_med(g[(c, m, 'fixture:program')]):.3f}", f"{_med(g[(c, m, 'time_plan:program')]):.3f}",
                         f"{_med(p):.3f}"])
    out += markdown_table(["case", "holes", "mode", "makespan s", "drilling span s", "robot idle s", "supports",
                           "base steps", "NLP s", "timing s", "fixture s", "time plan s", "plan s"], table)
    if refusals:
        out += ["", "Refused in this run:", "", *refusals]
    m0 = modes[0] if modes else "paper"
    out += ["", "## Whole-path NLP against the paper's per-waypoint IK", ""]
    table = []
    for c in cases:
        mb = next((m for m in modes if (c, m, "baseline") in g), m0)
        nl = g.get((c, mb, "nlp"))
        bl = g.get((c, mb, "baseline"))
        if not nl or not bl:
            continue
        w = nl[0]["figures"]["waypoints"]
        table.append([c, w, nl[0]["figures"]["status"], f"{_med(nl):.3f}", f"{1e3 * _med(nl) / w:.2f}",
                     f"{_med(nl, 'joint_travel_rad'):.2f}", f"{_med(nl, 'max_step_rad'):.3f}", bl[0]["figures"]["status"],
                     f"{_med(bl):.3f}", f"{1e3 * _med(bl) / w:.2f}", f"{_med(bl, 'joint_travel_rad'):.2f}",
                     f"{_med(bl, 'max_step_rad'):.3f}", f"{math.degrees(_med(bl, 'max_axis_error_rad')):.1f}"])
    out += markdown_table(["case", "waypoints", "NLP status", "NLP s", "NLP ms/waypoint", "NLP joint travel rad",
                           "NLP max step rad", "baseline status", "baseline s", "baseline ms/waypoint",
                           "baseline joint travel rad", "baseline max step rad", "baseline axis error deg"], table)
    out += ["", "## Robot timing (TOPP-RA, Ruckig) against the NLP", ""]
    table = []
    for c in cases:
        for m in modes:
            tm = g.get((c, m, "timing"))
            nl = g.get((c, m, "nlp"))
            if not tm or not nl:
                continue
            per = tm[0]["figures"].get("per_segment_ms", {})
            cnt = tm[0]["figures"].get("methods", {})
            per_s = "; ".join(f"{k} {v:.2f} (x{cnt.get(k, 0)})" for k, v in sorted(per.items()))
            table.append([c, m, f"{_med(tm, 'robot_motion_s'):.2f}", f"{_med(tm):.3f}", f"{_med(tm, 'toppra_s'):.3f}",
                         f"{_med(tm, 'ruckig_s'):.3f}", f"{_med(tm, 'feed_check_s'):.3f}", per_s, f"{_med(nl):.3f}"])
    out += markdown_table(["case", "mode", "robot motion alone s", "timing s", "TOPP-RA s", "Ruckig s", "feed checks s",
                           "ms per segment by method", "NLP s"], table)
    out += ["", "## SARSA against the exact shortest path", "",
            "The plan's base moves are SARSA's own paths (warm start: Q = minus an admissible lower bound, "
            "epsilon 0); Dijkstra referees. Cold: every move learned again as the paper ran it (Q = 0, "
            "epsilon-greedy; alpha, gamma, epsilon in the cold row's figures), stopped when the greedy path "
            "has stayed the same for 100 episodes.", ""]
    table = []
    for c in cases:
        f = g.get((c, m0, "fixture:program"))
        if not f or "sarsa_moves" not in f[0]["figures"]:
            continue
        per = [x for r in f for x in r["figures"]["sarsa_per_move_ms"]]
        eps = [x for x in f[0]["figures"].get("sarsa_episodes", [])]
        paper = PAPER_SARSA_S.get(c)
        cold = g.get((c, m0, "sarsa:cold"))
        if cold:
            cf = cold[0]["figures"]
            cper = [x for r in cold for x in r["figures"]["per_move_s"]]
            cold_cells = [f"{median([float(e) for e in cf['episodes']]):.0f}; "
                          f"{median([float(e) for e in cf['settled_after']]):.0f}", f"{median(cper):.3f}",
                          f"{_med(cold):.3f}", cf["nonzero_gaps"], f"{cf['max_gap_s']:.3f}", cf["unsettled"]]
        else:
            cold_cells = ["-"] * 6
        table.append([c, f[0]["figures"]["sarsa_moves"], f[0]["figures"]["sarsa_nonzero_gaps"],
                     f"{f[0]['figures']['sarsa_max_gap_s']:.3f}", f"{median([float(e) for e in eps]):.0f}",
                     f"{median(per):.2f}", f[0]["figures"].get("sarsa_fallbacks", 0), *cold_cells,
                     paper if paper else "-"])
    out += markdown_table(["case", "moves with base steps", "warm: nonzero gaps", "warm: largest gap s",
                           "warm: episodes per move (median)", "warm: ms/move (median)", "warm: fallbacks",
                           "cold: episodes per move (median; settled after)", "cold: s per move (median)",
                           "cold: s per problem", "cold: nonzero gaps", "cold: largest gap s", "cold: unsettled",
                           "paper's learning time s"], table)
    out += ["", "## Base goals: the paper's Eq. 6-8 as written against the default rule", "",
            "Both on the program's supports; `goal-paper`: the square's area test on the base's position, "
            "Eq. 8's corner distances to C_cd (the other agents' base centres), nearest the head "
            "(docs/fixture.md).", ""]
    table = []
    for c in cases:
        for m in modes:
            fd, fq = g.get((c, m, "fixture:program")), g.get((c, m, "fixture:goal-paper"))
            td, tq = g.get((c, m, "time_plan:program")), g.get((c, m, "time_plan:goal-paper"))
            if not (fd and fq and td):
                continue
            if "refused" in fq[0]["figures"]:
                table.append([c, m, f"{_med(td, 'makespan_s'):.1f} / refused: {fq[0]['figures']['refused']}"])
                continue
            if not (td and tq):
                continue
            table.append([c, m, f"{_med(td, 'makespan_s'):.1f} / {_med(tq, 'makespan_s'):.1f}",
                         f"{_med(td, 'robot_idle_s'):.1f} / {_med(tq, 'robot_idle_s'):.1f}",
                         f"{_med(fd, 'locomotion_s'):.1f} / {_med(fq, 'locomotion_s'):.1f}",
                         f"{_med(fd, 'base_moves'):.0f} / {_med(fq, 'base_moves'):.0f}",
                         f"{_med(fd, 'base_steps'):.0f} / {_med(fq, 'base_steps'):.0f}"])
    out += markdown_table(["case", "mode", "makespan s (default / paper)", "robot idle s", "locomotion s",
                           "moves with base steps", "base steps"], table)
    out += ["", "## The Eq. 5 support rule against the constrained program", ""]
    table = []
    for c in cases:
        for m in modes:
            fp, fe = g.get((c, m, "fixture:program")), g.get((c, m, "fixture:eq5"))
            tp, te = g.get((c, m, "time_plan:program")), g.get((c, m, "time_plan:eq5"))
            if not (fp and fe and tp and te):
                continue
            table.append([c, m, f"{_med(fp, 'supports'):.0f} / {_med(fe, 'supports'):.0f}",
                         f"{_med(fp, 'locomotion_s'):.1f} / {_med(fe, 'locomotion_s'):.1f}",
                         f"{_med(tp, 'robot_idle_s'):.1f} / {_med(te, 'robot_idle_s'):.1f}",
                         f"{_med(tp, 'makespan_s'):.1f} / {_med(te, 'makespan_s'):.1f}", f"{_med(fp, 'placement_s'):.3f}"])
    out += markdown_table(["case", "mode", "supports (program / Eq. 5)", "locomotion s", "robot waiting s",
                           "makespan s", "placement s (program)"], table)
    if "paper" in modes and "fast" in modes:
        out += ["", "## Paper mode against fast mode", ""]
        table = []
        for c in cases:
            pp, pf = g.get((c, "paper", "plan")), g.get((c, "fast", "plan"))
            tp, tf = g.get((c, "paper", "timing")), g.get((c, "fast", "timing"))
            if not (pp and pf and tp and tf):
                continue
            table.append([c, f"{_med(pp, 'makespan_s'):.1f} / {_med(pf, 'makespan_s'):.1f}",
                         f"{_med(pp, 'drilling_span_s'):.1f} / {_med(pf, 'drilling_span_s'):.1f}",
                         f"{_med(pp, 'robot_idle_s'):.1f} / {_med(pf, 'robot_idle_s'):.1f}",
                         f"{_med(tp, 'robot_motion_s'):.1f} / {_med(tf, 'robot_motion_s'):.1f}"])
        out += markdown_table(["case", "makespan s (paper / fast)", "drilling span s", "robot idle s",
                               "robot motion alone s"], table)
    real = [c for c in cases if c in REAL_PLANNER_SPAN_S]
    if real:
        out += ["", "## The real SwarmItFIX jobs against the real planner", ""]
        table = []
        for c in real:
            pp, pf = g.get((c, "paper", "plan")), g.get((c, "fast", "plan"))
            sp = _med(pp, "drilling_span_s") if pp else math.nan
            sf = _med(pf, "drilling_span_s") if pf else math.nan
            table.append([c, REAL_PLANNER_SPAN_S[c], f"{sp:.3f}", f"{sf:.3f}", f"{sf / REAL_PLANNER_SPAN_S[c]:.2f}"])
        out += markdown_table(["case", "real planner span s (first and last holes unsupported)",
                               "coordplan paper mode span s", "coordplan fast mode span s", "fast / real"], table)
    scal = sorted((c for c in cases if c.startswith("scale_") and "[" not in c), key=lambda c: holes[c])
    if len(scal) >= 2:
        out += ["", "## Scaling", ""]
        table = []
        curves = {}
        for stage, label in (("nlp", "NLP (build + seed + solve)"), ("timing", "timing"),
                             ("fixture:program", "fixture"), ("time_plan:program", "time plan"), ("plan", "whole plan")):
            ts = [_med(g.get((c, m0, stage), [])) for c in scal]
            ns = [holes[c] for c in scal]
            curves[label] = (ns, ts)
            table.append([label, *(f"{t:.3f}" for t in ts), f"{fit_exponent(ns, ts):.2f}"])
        out += markdown_table(["stage", *(f"{holes[c]} holes" for c in scal), "exponent"], table)
        if plot is not None:
            _plot(curves, plot)
            out += ["", f"![scaling]({plot.name})"]
    return "\n".join(out) + "\n"


def _plot(curves: dict[str, tuple[list[float], list[float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for label, (ns, ts) in curves.items():
        ax.loglog(ns, ts, marker="o", label=label)
    ax.set_xlabel("holes")
    ax.set_ylabel("time [s] (median)")
    ax.set_title("coordplan: time per stage against the number of holes")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
