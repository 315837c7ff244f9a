"""A short human-readable summary of a problem (what ``coordplan check`` prints)."""

from __future__ import annotations

import math

from coordplan.problem.job import Problem
from coordplan.problem.workcell import Workcell


def _path_length(problem: Problem) -> float:
    hs = problem.job.holes
    return sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(hs, hs[1:]))


def summary(problem: Problem) -> str:
    """Multi-line summary: job, holes, extent, path length, workcell highlights (mm, s, deg)."""
    wc = problem.workcell
    hs = problem.job.holes
    xs = [h.x for h in hs]
    ys = [h.y for h in hs]
    gaps = [math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(hs, hs[1:])]
    p = wc.process
    lines = [
        f"problem   {problem.name}  ({problem.source or 'in code'})",
        f"workcell  {wc.name}: {wc.robot.name} at {tuple(round(v, 1) for v in wc.robot.base_position)} mm, "
        f"{wc.bench.rows}x{wc.bench.cols} pins at {wc.bench.pitch:g} mm, {wc.fixture.agents} agents",
        f"holes     {len(hs)}  x {min(xs):.1f}..{max(xs):.1f} mm  y {min(ys):.1f}..{max(ys):.1f} mm",
        f"path      {_path_length(problem):.1f} mm hole to hole"
        + (f", spacing {min(gaps):.1f}..{max(gaps):.1f} mm" if gaps else ""),
        f"sheet     {len(problem.sheet.outline)}-gon, area {abs(problem.sheet.signed_area) / 1e6:.3f} m^2, "
        f"top at z = {problem.sheet.height:g} mm, {problem.sheet.thickness:g} mm thick",
        f"process   feed {p.tool_feed:g} mm/s, {p.time_per_hole:.2f} s per hole, "
        f"support {p.safe_d:g}..{p.max_support_d:g} mm from the drill",
    ]
    return "\n".join(lines)


def workcell_summary(wc: Workcell) -> str:
    """Multi-line summary of a workcell alone."""
    r, b, f, p = wc.robot, wc.bench, wc.fixture, wc.process
    lim = ", ".join(f"[{math.degrees(lo):g}, {math.degrees(hi):g}]" for lo, hi in zip(r.lower_effective, r.upper))
    return "\n".join([
        f"workcell  {wc.name}",
        f"robot     {r.name} base at {tuple(round(v, 1) for v in r.base_position)} mm, limits (deg) {lim}",
        f"bench     {b.rows}x{b.cols} pins, pitch {b.pitch:g} mm, pin (1,1) at {b.origin} mm",
        f"fixture   {f.agents} agents, head reach {f.reach_min:g}..{f.reach_max:g} mm from the base centre",
        f"process   feed {p.tool_feed:g} mm/s, {p.time_per_hole:.2f} s per hole, "
        f"support {p.safe_d:g}..{p.max_support_d:g} mm from the drill",
    ])
