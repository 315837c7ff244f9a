"""Random-jobs benchmark (issue 28, item 6): seeded random hole tables over the whole default sheet
less its edge margin, checked and planned as a user would (the CLI), in both modes, in the default
cell and in seeded variants of it whose robot base is moved.

Each job: 4-30 holes (uniform), uniform over the sheet less ``process.edge_margin_mm`` (60 mm), at
least 40 mm apart, in the random order drawn (coordplan.bench.cases.random_holes; the job lets the
planner order them, as a job file does by default). For each job and mode:

- ``coordplan check JOB`` (exit 0: accepted; 2: refused with one line);
- ``coordplan plan JOB --out DIR --mode MODE`` in its own process, killed after ``--time-limit``
  seconds: ``planned`` (exit 0: the plan was validated before it was written), ``refused`` (exit 2,
  its one line), ``crashed`` (any other exit, or a traceback on standard error), ``time-out``;
- the wall time of the plan command (its process start included).

A refusal is classified by its line (:func:`reason`): the planner's own ("plan invalid": its own
validator rejected the trajectory it made; "eta too tight"; the whole-path NLP infeasible) or the
cell's ("no pose for a hole": a hole no collision-free drill pose reaches, which ``check`` names
too). Variants: the base moved by up to ``--move-xy`` mm horizontally (seeded direction and
distance) and ``--move-z`` mm vertically; there a job counts only when ``check`` accepts it.

Jobs run ``--workers`` at a time (each a process of its own: the per-job time limit kills it). The
table goes to ``--out`` (markdown) and every row to ``--csv``.

    python benchmarks/random_jobs.py [--jobs 40] [--variants 3] [--variant-jobs 10] [--workers 2]

A long run in pieces: ``--first K`` starts at the default cell's job K (0-based; the jobs before it
are the same tables, left out) and ``--until L`` stops before job L, so ``--jobs 1000 --first 0``
stopped after job 300 and ``--jobs 1000 --first 300`` later are one run of the same 1000 tables (the page from both logs: ``--from-log``,
which keeps the later row of a job-mode logged twice). Run the pieces with the same ``--jobs``,
``--seed`` and ``--variants 0`` (the variants' bases are drawn after the job sizes, and they ignore
``--first``), one job at a time (``--workers 1``: the jobs end in order, so the first not in the log
is where the next piece starts), each with its own ``--out``, ``--csv`` and log.
``--pause-file PATH``: while PATH exists no new job or mode starts (the one under way finishes), so
a timing benchmark can have the machine without a job's time limit running out while it waits.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coordplan.bench.cases import RANDOM_MIN_SPACING_MM, random_holes  # noqa: E402
from coordplan.problem import load_workcell  # noqa: E402

WORKCELL = ROOT / "problems" / "workcell_default.toml"
#: Holes per job: uniform in this range (issue 28) [-].
MIN_HOLES, MAX_HOLES = 4, 30
#: Per-job time limit of the plan command [s] (assumption: the issue's 300 s, less on this
#: machine so that a stuck job does not eat the run; a job over it counts as ``time-out``).
TIME_LIMIT_S = 240.0
#: Base moves of the variants (issue 28's targets): up to this far horizontally, vertically [mm].
MOVE_XY_MM, MOVE_Z_MM = 200.0, 150.0
#: How often a paused run looks for its pause file again [s] (assumption: a job takes seconds).
PAUSE_POLL_S = 2.0
#: Refusal classes, first match wins: (label, pattern of the one line).
REASONS = (
    ("plan invalid (the planner's own validator)", r"plan invalid"),
    ("eta too tight (the planner's own)", r"eta = .* too tight"),
    ("NLP infeasible (the planner's own)", r"infeasib|ipopt|restoration"),
    ("transfer not clear (the planner's own)", r"^transfer between"),
    ("a hole walled off from home (the reach walk, check's and plan's)",
     r"no collision-free joint-space way from home"),
    ("no pose for a hole (the cell's reach)",
     r"no collision-free pose|cannot be normal|out of the robot's reach|no pose"),
    ("the process physics (deflection, normality, a cup)", r"physics\.tolerances|cup cannot hold|the sheet deflects"),
    ("no support for a hole", r"support|head"),
)


@dataclass(frozen=True)
class Row:
    """One job in one mode in one cell."""

    cell: str
    job: str
    holes: int
    mode: str
    check: str
    check_line: str
    outcome: str
    line: str
    wall_s: float

    @property
    def reason(self) -> str:
        return reason(self.line) if self.outcome == "refused" else ""


def reason(line: str) -> str:
    """The refusal class of a one-line refusal (REASONS), ``other`` when none matches."""
    for label, pat in REASONS:
        if re.search(pat, line, re.IGNORECASE):
            return label
    return "other"


def write_job(folder: Path, name: str, seed: int, n: int, outline: list[tuple[float, float]],
              margin: float, workcell: Path) -> Path:
    """A random job file naming ``workcell``."""
    holes = random_holes(seed, n, outline, RANDOM_MIN_SPACING_MM, margin)
    data = {"name": name, "workcell": str(workcell),
            "holes": [{"id": h.id, "x_mm": h.x, "y_mm": h.y} for h in holes]}
    path = folder / f"{name}.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def write_variant(folder: Path, k: int, rng: np.random.Generator, move_xy: float, move_z: float) -> tuple[Path, str]:
    """The default workcell with its base moved (seeded): direction uniform, horizontal distance
    uniform in [0, move_xy], vertical uniform in [-move_z, move_z]."""
    data = tomllib.loads(WORKCELL.read_text())
    ang, r, dz = rng.uniform(0, 2 * math.pi), rng.uniform(0, move_xy), rng.uniform(-move_z, move_z)
    dx, dy = round(r * math.cos(ang), 1), round(r * math.sin(ang), 1)
    x, y, z = data["robot"]["base_position_mm"]
    data["robot"]["base_position_mm"] = [x + dx, y + dy, z + round(dz, 1)]
    # The bench's relative paths stay valid: every path in the workcell is resolved against it.
    path = folder / f"variant{k}.toml"
    path.write_text(tomli_w.dumps(data))
    return path, f"base moved ({dx:+.0f}, {dy:+.0f}, {dz:+.0f}) mm"


def one_line(stderr: str) -> str:
    """The last non-empty line of a command's standard error, less its ``coordplan CMD: error: FILE: ``
    prefix (the job files are temporary)."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    last = lines[-1] if lines else ""
    return re.sub(r"^coordplan \S+: error: \S+\.toml: ", "", last)


def run_check(job: Path) -> tuple[str, str]:
    """``coordplan check JOB``: (accepted | refused | crashed, its line)."""
    p = subprocess.run([sys.executable, "-m", "coordplan", "check", str(job)], capture_output=True, text=True,
                       cwd=ROOT, timeout=600)
    if p.returncode == 0:
        return "accepted", ""
    kind = "refused" if p.returncode == 2 and "Traceback" not in p.stderr else "crashed"
    return kind, one_line(p.stderr)


def run_plan(job: Path, mode: str, out: Path, limit: float) -> tuple[str, str, float]:
    """``coordplan plan JOB --mode MODE`` in its own process: (outcome, its line, wall time [s])."""
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "coordplan", "plan", str(job), "--out", str(out), "--mode", mode, "--quiet"]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=limit)
    except subprocess.TimeoutExpired:
        return "time-out", f"not planned within {limit:g} s", time.perf_counter() - t0
    wall = time.perf_counter() - t0
    if p.returncode == 0:
        return "planned", "", wall
    if p.returncode == 2 and "Traceback" not in p.stderr:
        return "refused", one_line(p.stderr), wall
    return "crashed", f"exit {p.returncode}: {one_line(p.stderr)}", wall


def table(rows: list[Row], title: str) -> list[str]:
    """The summary table of one cell: per mode, jobs, planned, refused by reason, crashed, time-outs,
    wall time (median, max)."""
    out = [f"### {title}", "",
           "| mode | jobs | accepted by check | planned | planned of accepted | refused (reason: count) | crashed | time-out | wall s median | wall s max |",
           "|---|---:|---:|---:|---:|---|---:|---:|---:|---:|"]
    for mode in sorted({r.mode for r in rows}):
        rs = [r for r in rows if r.mode == mode]
        acc = [r for r in rs if r.check == "accepted"]
        planned = [r for r in rs if r.outcome == "planned"]
        refused: dict[str, int] = {}
        for r in rs:
            if r.outcome == "refused":
                refused[r.reason] = refused.get(r.reason, 0) + 1
        walls = [r.wall_s for r in rs]
        out.append(f"| {mode} | {len(rs)} | {len(acc)} | {len(planned)} | "
                   f"{sum(r.outcome == 'planned' for r in acc)} / {len(acc)} | "
                   f"{'; '.join(f'{k}: {v}' for k, v in sorted(refused.items())) or 'none'} | "
                   f"{sum(r.outcome == 'crashed' for r in rs)} | {sum(r.outcome == 'time-out' for r in rs)} | "
                   f"{statistics.median(walls):.1f} | {max(walls):.1f} |")
    bad = [r for r in rows if r.outcome != "planned"]
    if bad:
        out += ["", "Not planned:", ""]
        for r in bad:
            out.append(f"- {r.job} ({r.holes} holes, {r.mode}): {r.outcome}: `{r.line}`; check: {r.check}"
                       + (f" `{r.check_line}`" if r.check_line else ""))
    return out + [""]


LOG_LINE = re.compile(r"^(?P<cell>.*) (?P<job>r\d{3,4}) \((?P<n>\d+) holes\) (?P<mode>fast|paper): "
                      r"check (?P<check>\S+); (?P<outcome>\S+) (?P<wall>[\d.]+) s ?(?P<line>.*)$")


CHECK_LINE = re.compile(r"^(?P<cell>.*) (?P<job>r\d{3,4}) \((?P<n>\d+) holes\): check (?P<check>\S+) ?(?P<line>.*)$")


def rows_from_log(path: Path) -> list[Row]:
    """The rows of a run's printed log (one line per planned job, one per check; a run stopped
    early keeps the jobs it finished). A job of a base-moved variant that check refused is a
    ``not counted`` row."""
    rows, checks = [], {}
    for ln in path.read_text().splitlines():
        m = LOG_LINE.match(ln)
        if m and m["outcome"] == "crashed" and m["line"].startswith("exit -15"):
            continue  # killed by SIGTERM: the run was stopped while it planned, not the planner's fault
        if m:
            rows.append(Row(m["cell"], m["job"], int(m["n"]), m["mode"], m["check"], "", m["outcome"], m["line"],
                            float(m["wall"])))
        elif c := CHECK_LINE.match(ln):
            checks[(c["cell"], c["job"])] = (int(c["n"]), c["check"], c["line"])
    # A job-mode logged twice (a run in pieces that overlap): its last row.
    rows = list({(r.cell, r.job, r.mode): r for r in rows}.values())
    rows = [Row(r.cell, r.job, r.holes, r.mode, r.check, checks.get((r.cell, r.job), (0, "", ""))[2], r.outcome,
                r.line, r.wall_s) for r in rows]
    for (cell, job), (n, chk, line) in checks.items():
        if cell != "default" and chk != "accepted":
            rows.append(Row(cell, job, n, "fast", chk, line, "not counted", "check refused it", 0.0))
    return rows


def page(rows: list[Row], header: list[str]) -> list[str]:
    """The markdown page: the header, then one table per cell (in the rows' order)."""
    lines = list(header)
    for cell in dict.fromkeys(r.cell for r in rows):
        rs = [r for r in rows if r.cell == cell and r.outcome != "not counted"]
        skipped = sum(r.cell == cell and r.outcome == "not counted" for r in rows)
        title = cell if not skipped else f"{cell} ({skipped} job-modes not counted: check refused the job there)"
        if rs:
            lines += table(rs, title)
        else:
            lines += [f"### {title}", "", "no job accepted by check", ""]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=40, help="random jobs per mode in the default cell")
    ap.add_argument("--modes", default="fast,paper")
    ap.add_argument("--variants", type=int, default=3, help="seeded base-moved workcells")
    ap.add_argument("--variant-jobs", type=int, default=10, help="jobs per variant (the first of the default's)")
    ap.add_argument("--variant-modes", default="fast,paper")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=TIME_LIMIT_S)
    ap.add_argument("--seed", type=int, default=28)
    ap.add_argument("--move-xy", type=float, default=MOVE_XY_MM)
    ap.add_argument("--move-z", type=float, default=MOVE_Z_MM)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "random_jobs.md")
    ap.add_argument("--csv", type=Path, default=ROOT / "benchmarks" / "results" / "random_jobs.csv")
    ap.add_argument("--first", type=int, default=0,
                    help="the default cell's first job (0-based): a long run in pieces, the same tables")
    ap.add_argument("--until", type=int, default=None,
                    help="the default cell's job after the last to run (0-based; default: --jobs): with --first, one piece")
    ap.add_argument("--pause-file", type=Path, default=None,
                    help="while this file exists no new job starts (those under way finish)")
    ap.add_argument("--from-log", type=Path, nargs="+", default=None,
                    help="only write the page from the printed logs of earlier runs (stopped early or not)")
    args = ap.parse_args()
    until = args.jobs if args.until is None else args.until
    if not 0 <= args.first <= until <= args.jobs:
        ap.error(f"--first ({args.first}) and --until ({until}) must keep 0 <= first <= until <= --jobs ({args.jobs})")
    if args.from_log:
        # (one job-mode in two logs, pieces that overlap: the later log's row)
        rows = list({(r.cell, r.job, r.mode): r for log in args.from_log for r in rows_from_log(log)}.values())
        args.out.write_text("\n".join(page(rows, ["# Random jobs (issue 28, item 6)", "",
                                                   f"From the logs of {len(args.from_log)} run(s).", ""])))
        return

    wc = load_workcell(WORKCELL)
    outline, margin = list(wc.sheet.outline), wc.process.edge_margin
    rng = np.random.default_rng(args.seed)
    sizes = [int(v) for v in rng.integers(MIN_HOLES, MAX_HOLES + 1, size=max(args.jobs, args.variant_jobs))]
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cells: list[tuple[str, Path, int, tuple[str, ...]]] = [
            ("default", WORKCELL, args.jobs, tuple(args.modes.split(",")))]
        for k in range(args.variants):
            p, label = write_variant(folder, k + 1, rng, args.move_xy, args.move_z)
            cells.append((f"variant {k + 1}: {label}", p, args.variant_jobs, tuple(args.variant_modes.split(","))))
        tasks: list[tuple[str, Path, tuple[str, ...], int, str]] = []
        for ci, (cell, path, n, modes) in enumerate(cells):
            sub = folder / f"cell{ci}"
            sub.mkdir()
            for i in range(args.first, until) if ci == 0 else range(n):
                job = write_job(sub, f"r{i + 1:03d}", args.seed * 1000 + i, sizes[i], outline, margin, path)
                tasks.append((cell, job, modes, sizes[i], f"cell{ci}"))

        def one(task: tuple[str, Path, tuple[str, ...], int, str]) -> list[Row]:
            """One job: check it, then plan it in each mode (a base-moved cell's job only if check accepts it)."""
            while args.pause_file is not None and args.pause_file.exists():
                time.sleep(PAUSE_POLL_S)
            cell, job, modes, n, tag = task
            chk, chk_line = run_check(job)
            print(f"{cell} {job.stem} ({n} holes): check {chk} {chk_line}".rstrip(), flush=True)
            out = []
            for mode in modes:
                while args.pause_file is not None and args.pause_file.exists():
                    time.sleep(PAUSE_POLL_S)
                if cell != "default" and chk != "accepted":
                    out.append(Row(cell, job.stem, n, mode, chk, chk_line, "not counted", "check refused it", 0.0))
                    continue
                outcome, line, wall = run_plan(job, mode, folder / "plans" / tag / mode / job.stem, args.time_limit)
                out.append(Row(cell, job.stem, n, mode, chk, chk_line, outcome, line, wall))
                print(f"{cell} {job.stem} ({n} holes) {mode}: check {chk}; {outcome} {wall:.1f} s {line}", flush=True)
            return out

        with ThreadPoolExecutor(args.workers) as pool:
            rows = [r for rs in pool.map(one, tasks) for r in rs]
    total = time.perf_counter() - t0
    load1 = os.getloadavg()

    args.csv.parent.mkdir(parents=True, exist_ok=True)
    with args.csv.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["cell", "job", "holes", "mode", "check", "check_line", "outcome", "reason", "line", "wall_s"])
        for r in rows:
            w.writerow([r.cell, r.job, r.holes, r.mode, r.check, r.check_line, r.outcome, r.reason, r.line, f"{r.wall_s:.2f}"])
    lines = ["# Random jobs (issue 28, item 6)", "",
             f"`python benchmarks/random_jobs.py --jobs {args.jobs} --variants {args.variants} "
             f"--variant-jobs {args.variant_jobs} --workers {args.workers} --time-limit {args.time_limit:g} "
             f"--seed {args.seed}" + (f" --first {args.first}" if args.first else "")
             + (f" --until {until}" if until != args.jobs else "") + f"`: wall time {total / 60:.1f} min, {args.workers} jobs at a time; load average "
             f"{load0[0]:.1f} at the start, {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} (1, 5, 15 min) at the "
             f"end on {os.cpu_count()} cores.", ""]
    lines = page(rows, lines)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
