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
#: The sheet stage: the default sheet's far edge (y) candidates with today's base [mm] (the sheet's
#: other edges stay; its far corners are what today's base misses).
FAR_EDGES_MM = (1700.0, 1680.0, 1660.0, 1640.0, 1620.0)
#: The sheet the study starts from: the default sheet before issue 28, 1200 x 1000 mm [mm].
STUDY_OUTLINE_MM = [[650.0, 700.0], [1850.0, 700.0], [1850.0, 1700.0], [650.0, 1700.0]]
#: The reference jobs planned at a base pose by ``--references`` (the paper's patterns and MRROC's).
REFERENCES = ("mrroc_m3", "mrroc_50x100", "paper_close_even", "paper_close_uneven", "paper_sparse")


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


def write_candidate(folder: Path, data: dict, x: float, y: float, z: float, yaw: float,
                    far_edge: float | None = None) -> Path:
    """The default workcell with the base at (x, y, z) mm, yawed ``yaw`` deg (and the sheet's far
    edge at ``far_edge`` mm when given), as a file."""
    d = tomllib.loads(tomli_w.dumps(data))
    d["robot"]["base_position_mm"] = [x, y, z]
    rpy = list(d["robot"]["base_rpy_deg"])
    d["robot"]["base_rpy_deg"] = [rpy[0], rpy[1], yaw]
    tag = ""
    if far_edge is not None:
        ys = [v[1] for v in d["sheet"]["outline_mm"]]
        d["sheet"]["outline_mm"] = [[v[0], far_edge if v[1] == max(ys) else v[1]] for v in d["sheet"]["outline_mm"]]
        tag = f"_far{far_edge:.0f}"
    path = folder / f"base_{x:.0f}_{y:.0f}_{z:.0f}_{yaw:.0f}{tag}.toml"
    path.write_text(tomli_w.dumps(d))
    return path


def plan_references(workcell: Path) -> list[tuple[str, str, str, str]]:
    """The reference jobs planned with ``workcell`` in both modes (the CLI): (job, mode, makespan s
    or "refused", the refusal's line)."""
    import json
    import subprocess

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for job in REFERENCES:
            for mode in ("fast", "paper"):
                d = Path(tmp) / f"{job}-{mode}"
                p = subprocess.run([sys.executable, "-m", "coordplan", "plan", str(ROOT / "problems" / f"{job}.toml"),
                                    "--workcell", str(workcell), "--out", str(d), "--mode", mode, "--quiet"],
                                   capture_output=True, text=True, cwd=ROOT)
                if p.returncode == 0:
                    ms = json.loads((d / "plan.json").read_text())["makespan_s"]
                    out.append((job, mode, f"{ms:.2f}", ""))
                else:
                    line = (p.stderr.strip().splitlines() or [""])[-1]
                    out.append((job, mode, "refused", line.split(".toml: ", 1)[-1]))
                print(job, mode, *out[-1][2:], flush=True)
    return out


def margin_of(path: Path) -> float:
    """The workcell's edge margin [mm] (process.edge_margin_mm)."""
    return load_workcell(path).process.edge_margin


def run_map(path: Path, spacing: float, margin: float | None) -> ReachMap:
    """The map at ``spacing`` over the sheet less ``margin`` (None: the whole sheet)."""
    stride = max(1, round(100.0 / spacing))
    return reach_map(path, ReachSettings(spacing_mm=spacing, margin_mm=margin, island_stride=stride))


def draw(maps: list[tuple[str, ReachMap, np.ndarray]], margin: float, out: Path) -> None:
    """The maps side by side: reachable points green, unreachable red, the margin's line dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    fig, axes = plt.subplots(1, len(maps), figsize=(6.0 * len(maps), 5.2), squeeze=False)
    for ax, (title, m, outline) in zip(axes[0], maps):
        inner = np.asarray(shapely.Polygon(outline).buffer(-margin).exterior.coords)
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
    ap.add_argument("--base-csv", type=Path, default=None,
                    help="take the base stage's rows from an earlier run's CSV instead of mapping them again")
    ap.add_argument("--references", type=float, nargs=4, action="append", default=[],
                    metavar=("X", "Y", "Z", "YAW"), help="also plan the reference jobs with the base there (repeatable)")
    args = ap.parse_args()

    data = tomllib.loads(WORKCELL.read_text())
    data["sheet"]["outline_mm"] = STUDY_OUTLINE_MM
    margin = margin_of(WORKCELL)
    outline = np.asarray(STUDY_OUTLINE_MM, dtype=float)
    t0 = time.perf_counter()
    rows: list[Row] = []
    sheet_rows: list[tuple[float, float]] = []
    refs: list[tuple[tuple[float, ...], list[tuple[str, str, str, str]]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.base_csv is not None:
            with args.base_csv.open() as f:
                for d in csv.DictReader(f):
                    opt = {k: (float(d[k]) if d[k] else None) for k in ("fine_share", "whole_share", "fine_s")}
                    rows.append(Row(float(d["x_mm"]), float(d["y_mm"]), float(d["z_mm"]), float(d["yaw_deg"]),
                                    float(d["coarse_share"]), float(d["coarse_s"]), **opt))
        for x, y, z, yaw in ([] if rows else itertools.product(XS_MM, YS_MM, ZS_MM, YAWS_DEG)):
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
        for r in ([] if args.base_csv is not None else finals):
            p = write_candidate(folder, data, r.x, r.y, r.z, r.yaw)
            mi = run_map(p, args.fine_mm, margin)
            mw = run_map(p, args.fine_mm, None)
            fine[(r.x, r.y, r.z, r.yaw)] = (mi, mw)
            k = rows.index(r)
            rows[k] = Row(r.x, r.y, r.z, r.yaw, r.coarse_share, r.coarse_s, mi.share, mw.share, mi.time_s + mw.time_s)
            print(f"fine ({r.x:g}, {r.y:g}, {r.z:g}): margin {mi.share:.4f}, whole {mw.share:.4f}", flush=True)
        reaching = [r for r in rows if r.fine_share is not None and r.fine_share >= 1.0]
        # Best base: reaches every 25 mm point less the margin; then the most of the whole sheet
        # (slack at the margin's line); then the nearest today's pose (the reference makespans).
        reaching.sort(key=lambda r: (-(r.whole_share or 0.0), math.dist((r.x, r.y, r.z), cur[:3])))
        best = reaching[0] if reaching else None
        before = run_map(write_candidate(folder, data, *cur), args.fine_mm, None)
        if best is not None and (best.x, best.y, best.z, best.yaw) not in fine:
            bw = run_map(write_candidate(folder, data, best.x, best.y, best.z, best.yaw), args.fine_mm, None)
            fine[(best.x, best.y, best.z, best.yaw)] = (bw, bw)
        # The sheet stage: today's base, the sheet's far edge pulled in until every point less the
        # margin has a pose (the largest such sheet).
        sheet_maps: dict[float, ReachMap] = {}
        for far in FAR_EDGES_MM:
            m = run_map(write_candidate(folder, data, cur[0], cur[1], cur[2], cur[3], far_edge=far), args.fine_mm, margin)
            sheet_rows.append((far, m.share))
            sheet_maps[far] = m
            print(f"sheet far edge {far:g}: {m.share:.4f} less the margin", flush=True)
        # The chosen sheet: one step below the largest fully reached one. A cell-centred grid's last
        # row lies up to half a spacing inside the margin's line (17.5 mm at 25 mm from y = 1640),
        # untested; the next smaller sheet's margin line lies inside the rows that were reached.
        full_edges = [far for far, share in sheet_rows if share >= 1.0]
        sheet = full_edges[1] if len(full_edges) > 1 else None
        for pose in args.references:
            refs.append((tuple(pose), plan_references(write_candidate(folder, data, *pose))))
        if args.figure:
            panels = [(f"before: base ({cur[0]:g}, {cur[1]:g}, {cur[2]:g}) mm, yaw {cur[3]:g} deg;\n"
                       f"{before.share:.1%} of the 1200 x 1000 mm sheet", before, outline)]
            if best is not None:
                bw = fine[(best.x, best.y, best.z, best.yaw)][1]
                panels.append((f"base moved to ({best.x:g}, {best.y:g}, {best.z:g}) mm;\n"
                               f"{bw.share:.1%} of the sheet (not taken: see docs/conventions.md)", bw, outline))
            if sheet is not None:
                pa = write_candidate(folder, data, cur[0], cur[1], cur[2], cur[3], far_edge=sheet)
                after = run_map(pa, args.fine_mm, None)
                panels.append((f"after: today's base, the sheet's far edge at y = {sheet:g} mm;\n"
                               f"{after.share:.1%} of the sheet, "
                               f"{sheet_maps[sheet].share:.0%} less its margin", after,
                               np.asarray(load_workcell(pa).sheet.outline, dtype=float)))
            draw(panels, margin, args.figure)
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
        f"`python benchmarks/base_pose.py`: {len(rows)} base candidates, the sheet less its {margin:g} mm edge margin "
        f"on a {args.coarse_mm:g} mm grid, then the fully reaching ones nearest today's pose ({len(finals)}) on a "
        f"{args.fine_mm:g} mm grid (less the margin, and the whole sheet); then today's base with the sheet's far "
        f"edge pulled in. Wall time {total:.0f} s.",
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
    lines += ["", f"Best base (reaches the most): {'none' if best is None else (best.x, best.y, best.z, best.yaw)}", "",
              "Today's base, the sheet's far edge pulled in:", "", "| far edge y mm | share less margin |", "|---:|---:|"]
    lines += [f"| {far:g} | {share:.4f} |" for far, share in sheet_rows]
    lines += ["", f"Largest sheet fully reached from today's base: far edge y = {max(full_edges, default=None)} mm; "
              f"chosen (one step of slack): {sheet} mm", ""]
    for pose, res in refs:
        lines += [f"Reference jobs with the base at {pose}:", "", "| job | mode | makespan s | refusal |", "|---|---|---:|---|"]
        lines += [f"| {j} | {m} | {ms} | {ln} |" for j, m, ms, ln in res] + [""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines[-12:]))


if __name__ == "__main__":
    main()
