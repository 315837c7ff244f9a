"""The default cell's robot base pose (issue 28, item 1): which base positions (x, y, height; yaw)
reach the whole default sheet less its edge margin with every arm body clear.

Each candidate is the default workcell with ``robot.base_position_mm`` / ``robot.base_rpy_deg``
replaced, written to a file of its own; its reachability map (coordplan.plant.reach: the screen's
per-point test, drill along the normal, roll free, every arm body above the planner's floor) is
computed over the sheet less ``process.edge_margin_mm`` (60 mm: a supporting head's centre stays
that far inside the edge, so the random jobs of issue 28 keep their holes there too).

Two stages: every candidate on a coarse grid of sheet points (``--coarse-mm``, 50 mm), then the
candidates that reach every coarse point on the 25 mm grid (``--fine-mm``) both over the sheet less
its margin and over the whole sheet (the slack: how much beyond the margin the pose still reaches).
The table and the chosen pose go to ``--out`` (markdown) and ``--csv``; ``--figure`` draws the maps of
the current pose and of the chosen one side by side.

    python benchmarks/base_pose.py [--out benchmarks/results/base_pose.md] [--figure docs/base_pose.png]
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.plant.reach import ReachMap, ReachSettings, reach_map  # noqa: E402
from coordplan.problem import load_workcell  # noqa: E402

WORKCELL = ROOT / "problems" / "workcell_default.toml"
#: The candidate grid (assumption: around today's (1250, 550, 2900) mm: x over the sheet's middle
#: +-50 mm, y from today's to 300 mm further over the sheet, the height +-100 mm; the sheet's far
#: corners are what today's pose misses, so nothing nearer the front edge is tried) [mm], [deg].
XS_MM = (1200.0, 1250.0, 1300.0)
YS_MM = (550.0, 650.0, 750.0, 850.0)
ZS_MM = (2800.0, 2900.0, 3000.0)
YAWS_DEG = (-90.0,)


@dataclass(frozen=True)
class Row:
    """One candidate's result."""

    x: float
    y: float
    z: float
    yaw: float
    coarse_share: float
    coarse_s: float
    fine_share: float | None = None
    whole_share: float | None = None
    fine_s: float | None = None


def write_candidate(folder: Path, data: dict, x: float, y: float, z: float, yaw: float) -> Path:
    """The default workcell with the base at (x, y, z) mm, yawed ``yaw`` deg, as a file."""
    d = tomllib.loads(tomli_w.dumps(data))
    d["robot"]["base_position_mm"] = [x, y, z]
    rpy = list(d["robot"]["base_rpy_deg"])
    d["robot"]["base_rpy_deg"] = [rpy[0], rpy[1], yaw]
    path = folder / f"base_{x:.0f}_{y:.0f}_{z:.0f}_{yaw:.0f}.toml"
    path.write_text(tomli_w.dumps(d))
    return path


def margin_of(path: Path) -> float:
    """The workcell's edge margin [mm] (process.edge_margin_mm)."""
    return load_workcell(path).process.edge_margin


def run_map(path: Path, spacing: float, margin: float | None) -> ReachMap:
    """The map at ``spacing`` over the sheet less ``margin`` (None: the whole sheet)."""
    stride = max(1, round(100.0 / spacing))
    return reach_map(path, ReachSettings(spacing_mm=spacing, margin_mm=margin, island_stride=stride))


def draw(maps: list[tuple[str, ReachMap]], margin: float, outline: np.ndarray, out: Path) -> None:
    """The maps side by side: reachable points green, unreachable red, the margin's line dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    fig, axes = plt.subplots(1, len(maps), figsize=(6.0 * len(maps), 5.2), squeeze=False)
    inner = np.asarray(shapely.Polygon(outline).buffer(-margin).exterior.coords)
    for ax, (title, m) in zip(axes[0], maps):
        X, Y = np.meshgrid(m.xs, m.ys)
        ok, bad = m.inside & m.reachable, m.inside & ~m.reachable
        ax.scatter(X[ok], Y[ok], s=6, c="tab:green", label="pose found")
        ax.scatter(X[bad], Y[bad], s=14, c="tab:red", marker="x", label="no clear pose")
        ax.plot(*np.vstack([outline, outline[:1]]).T, "k-", lw=1.0, label="sheet")
        ax.plot(inner[:, 0], inner[:, 1], "k--", lw=0.8, label=f"{margin:g} mm edge margin")
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.invert_xaxis()
    axes[0][0].legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse-mm", type=float, default=50.0)
    ap.add_argument("--fine-mm", type=float, default=25.0)
    ap.add_argument("--finalists", type=int, default=12, help="most finalists mapped at --fine-mm")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "base_pose.md")
    ap.add_argument("--csv", type=Path, default=ROOT / "benchmarks" / "results" / "base_pose.csv")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "base_pose.png")
    ap.add_argument("--current", type=float, nargs=4, default=(1250.0, 550.0, 2900.0, -90.0),
                    metavar=("X", "Y", "Z", "YAW"), help="the pose before the study (the figure's left map)")
    args = ap.parse_args()

    data = tomllib.loads(WORKCELL.read_text())
    margin = margin_of(WORKCELL)
    outline = np.asarray(load_workcell(WORKCELL).sheet.outline, dtype=float)
    t0 = time.perf_counter()
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for x, y, z, yaw in itertools.product(XS_MM, YS_MM, ZS_MM, YAWS_DEG):
            p = write_candidate(folder, data, x, y, z, yaw)
            m = run_map(p, args.coarse_mm, margin)
            rows.append(Row(x, y, z, yaw, m.share, m.time_s))
            print(f"coarse ({x:g}, {y:g}, {z:g}) yaw {yaw:g}: {m.share:.3f} in {m.time_s:.1f} s", flush=True)
        cur = tuple(args.current)
        full = [r for r in rows if r.coarse_share >= 1.0]
        # Finalists: the fully reaching coarse candidates nearest today's pose first.
        full.sort(key=lambda r: math.dist((r.x, r.y, r.z), cur[:3]))
        finals = full[: args.finalists]
        fine: dict[tuple[float, ...], tuple[ReachMap, ReachMap]] = {}
        for r in finals:
            p = write_candidate(folder, data, r.x, r.y, r.z, r.yaw)
            mi = run_map(p, args.fine_mm, margin)
            mw = run_map(p, args.fine_mm, None)
            fine[(r.x, r.y, r.z, r.yaw)] = (mi, mw)
            k = rows.index(r)
            rows[k] = Row(r.x, r.y, r.z, r.yaw, r.coarse_share, r.coarse_s, mi.share, mw.share, mi.time_s + mw.time_s)
            print(f"fine ({r.x:g}, {r.y:g}, {r.z:g}): margin {mi.share:.4f}, whole {mw.share:.4f}", flush=True)
        reaching = [r for r in rows if r.fine_share is not None and r.fine_share >= 1.0]
        # Chosen: reaches every 25 mm point less the margin; then the most of the whole sheet (slack
        # at the margin's line); then the nearest today's pose (the reference makespans).
        reaching.sort(key=lambda r: (-(r.whole_share or 0.0), math.dist((r.x, r.y, r.z), cur[:3])))
        chosen = reaching[0] if reaching else None
        pc = write_candidate(folder, data, *cur)
        before = run_map(pc, args.fine_mm, None)
        if chosen is not None and args.figure:
            after = fine[(chosen.x, chosen.y, chosen.z, chosen.yaw)][1]
            draw([(f"before: base ({cur[0]:g}, {cur[1]:g}, {cur[2]:g}) mm, yaw {cur[3]:g} deg; "
                   f"{before.share:.1%} of the sheet", before),
                  (f"after: base ({chosen.x:g}, {chosen.y:g}, {chosen.z:g}) mm, yaw {chosen.yaw:g} deg; "
                   f"{after.share:.1%} of the sheet", after)], margin, outline, args.figure)
    total = time.perf_counter() - t0

    args.csv.parent.mkdir(parents=True, exist_ok=True)
    with args.csv.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["x_mm", "y_mm", "z_mm", "yaw_deg", "coarse_share", "coarse_s", "fine_share", "whole_share", "fine_s"])
        for r in rows:
            w.writerow([r.x, r.y, r.z, r.yaw, f"{r.coarse_share:.4f}", f"{r.coarse_s:.2f}",
                        "" if r.fine_share is None else f"{r.fine_share:.4f}",
                        "" if r.whole_share is None else f"{r.whole_share:.4f}",
                        "" if r.fine_s is None else f"{r.fine_s:.2f}"])
    lines = [
        "# Base pose study (issue 28, item 1)",
        "",
        f"`python benchmarks/base_pose.py`: {len(rows)} candidates, the sheet less its {margin:g} mm edge margin "
        f"on a {args.coarse_mm:g} mm grid, then the fully reaching ones nearest today's pose ({len(finals)}) on a "
        f"{args.fine_mm:g} mm grid (less the margin, and the whole sheet). Wall time {total:.0f} s.",
        "",
        f"Today's pose ({cur[0]:g}, {cur[1]:g}, {cur[2]:g}) mm, yaw {cur[3]:g} deg: {before.share:.1%} of the whole "
        f"sheet at {args.fine_mm:g} mm.",
        "",
        "| x mm | y mm | z mm | yaw deg | share, coarse, less margin | share, fine, less margin | share, fine, whole sheet |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r.x:g} | {r.y:g} | {r.z:g} | {r.yaw:g} | {r.coarse_share:.3f} | "
                     f"{'' if r.fine_share is None else f'{r.fine_share:.4f}'} | "
                     f"{'' if r.whole_share is None else f'{r.whole_share:.4f}'} |")
    lines += ["", f"Chosen: {'none reaches all of it' if chosen is None else (chosen.x, chosen.y, chosen.z, chosen.yaw)}", ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines[-2:]))


if __name__ == "__main__":
    main()
