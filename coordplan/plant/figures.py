"""The study's figures (matplotlib, Agg): a variant's reachability map with the jobs' holes, and
the total makespan and jobs planned per variant."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coordplan.atomic import writing  # noqa: E402
from coordplan.plant.reach import ReachMap  # noqa: E402

#: Figure resolution [dots per inch] (assumption: readable on a screen, small files).
DPI = 110


def reach_figure(path: Path, rmap: ReachMap, title: str, holes: list[tuple[float, float, bool]],
                 base_xy: tuple[float, float] | None = None) -> Path:
    """The map (reachable points green, unreachable grey, off the sheet white), with the holes
    (reachable: dots, unreachable: red crosses) and the robot's base axis."""
    img = np.full(rmap.inside.shape + (3,), 1.0)
    img[rmap.inside] = (0.80, 0.80, 0.80)
    img[rmap.reachable] = (0.55, 0.80, 0.55)
    h = (rmap.xs[1] - rmap.xs[0]) / 2.0 if len(rmap.xs) > 1 else 12.5
    extent = (rmap.xs[0] - h, rmap.xs[-1] + h, rmap.ys[0] - h, rmap.ys[-1] + h)
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
    ok = [(x, y) for x, y, r in holes if r]
    bad = [(x, y) for x, y, r in holes if not r]
    if ok:
        ax.plot(*zip(*ok), ".", color="k", ms=3, label=f"holes reachable ({len(ok)})")
    if bad:
        ax.plot(*zip(*bad), "x", color="#c00", ms=7, mew=2, label=f"holes out of reach ({len(bad)})")
    if base_xy is not None:
        ax.plot([base_xy[0]], [base_xy[1]], "^", color="#236", ms=10, label="robot base axis")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"{title}\nreachable {100 * rmap.share:.1f} % of {rmap.points} points")
    ax.set_aspect("equal")
    if ok or bad or base_xy is not None:
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    with writing(path) as tmp:
        fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    return path


def study_figure(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Total makespan of each variant (bars; hatched where not every job planned), with its jobs
    planned."""
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(rows) + 2.0), 4.0))
    names = [r["variant"] for r in rows]
    vals = [r["total_makespan_s"] or 0.0 for r in rows]
    bars = ax.bar(names, vals, color=["#4a7" if r["all_planned"] else "#ccc" for r in rows])
    for b, r in zip(bars, rows):
        if not r["all_planned"]:
            b.set_hatch("//")
        ax.annotate(f"{r['planned']}/{r['jobs']}", (b.get_x() + b.get_width() / 2, b.get_height()),
                    ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("total makespan of the planned jobs [s]")
    ax.set_title("Layout study: total makespan (jobs planned above each bar)")
    fig.tight_layout()
    with writing(path) as tmp:
        fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    return path


__all__ = ["reach_figure", "study_figure"]
