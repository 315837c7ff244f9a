"""Issue 27's figures: end-to-end ``coordplan plan`` wall and CPU time, makespan and stage times.

Each case is planned in a fresh process (``python -m coordplan plan``), ``--repeats`` times; the
table gives medians. CPU time is the child's user + system time (resource.getrusage), the figure
to trust on a busy machine; wall time is what a user waits. With ``--before SRC`` every case is
also planned by the code in SRC (a checkout of the commit before, e.g. ``git archive 87dce03 |
tar -x -C SRC``), in the same run: repeat k plans with both, after then before on even k, before
then after on odd k.

    python benchmarks/speed.py --cases random_25 paper_close_even --repeats 3 --before /tmp/base_src

Cases: ``random_25`` (seeded random 25-hole jobs, seeds 1-3, fast, optimize; written by
coordplan.bench.cases.random_holes), ``paper_close_even`` (paper mode, and ``coordplan check``
of the same job), ``mrroc_m3_paper`` (the real 19-hole plan, paper mode), ``scale_1000`` (fast),
``scale_1000_paper`` (the same job in paper mode), ``refusals`` (one-hole jobs the cell cannot drill, one per
refusal kind: ``plan`` and ``check``, both refused; the check's line is kept).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
#: Seeds of the random 25-hole jobs [-].
RANDOM_SEEDS = (1, 2, 3)
#: Holes of the random jobs [-] (issue 27's 25-hole target).
RANDOM_HOLES = 25


def random_job(seed: int, folder: Path) -> Path:
    """A seeded random 25-hole ``optimize`` job on the default workcell, as a TOML file."""
    sys.path.insert(0, str(ROOT))
    from coordplan.bench.cases import random_holes
    from coordplan.problem import load_workcell

    wc = PROBLEMS / "workcell_default.toml"
    holes = random_holes(seed, RANDOM_HOLES, load_workcell(wc).sheet.outline)
    path = folder / f"random_{RANDOM_HOLES}_s{seed}.toml"
    path.write_text(f'name = "random_{RANDOM_HOLES}_s{seed}"\nworkcell = "{wc}"\norder = "optimize"\n' + "".join(
        f'[[holes]]\nid = "{h.id}"\nx_mm = {h.x}\ny_mm = {h.y}\n' for h in holes))
    return path


def scale_job(n: int, folder: Path) -> Path:
    """The generated serpentine grid of ``n`` holes (coordplan bench's scale_n), as a TOML file."""
    sys.path.insert(0, str(ROOT))
    from coordplan.bench.cases import scale_holes

    path = folder / f"scale_{n}.toml"
    path.write_text(f'name = "scale_{n}"\nworkcell = "{PROBLEMS / "workcell_default.toml"}"\n' + "".join(
        f'[[holes]]\nid = "{h}"\nx_mm = {x}\ny_mm = {y}\n' for h, x, y in scale_holes(n)))
    return path


#: How often the process tree's memory is read [s] (assumption: a reading of a 1.4 GB process's smaps
#: walks its page tables, ~5-10 ms of the other core; the largest single process is os.wait4's too).
MEMORY_POLL_S = 0.1


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants (from every process's parent in /proc)."""
    parent: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += [c for c, pp in parent.items() if pp == p]
    return out


def _tree_memory(pid: int) -> tuple[int, int]:
    """The summed proportional and resident set sizes of ``pid``'s process tree [bytes] (PSS: a
    page a forked worker shares with its parent counted half in each; RSS: counted in both)."""
    pss = rss = 0
    for p in _tree(pid):
        try:
            with open(f"/proc/{p}/smaps_rollup") as f:
                for line in f:
                    if line.startswith("Pss:"):
                        pss += int(line.split()[1]) * 1024
                    elif line.startswith("Rss:"):
                        rss += int(line.split()[1]) * 1024
        except OSError:
            continue
    return pss, rss


def run(src: Path, args: list[str]) -> dict[str, Any]:
    """``python -m coordplan ARGS`` with SRC's code: wall and CPU time [s], exit code, and peak
    memory [GB]: ``peak_gb`` the most the process tree held at once (its processes' proportional set
    sizes summed, read every MEMORY_POLL_S: a worker forked beside the plan counts with it),
    ``peak_rss_sum_gb`` the same with resident sizes (shared pages counted in each process, an upper
    bound), ``maxrss_gb`` the kernel's largest resident size of any one of them (``os.wait4``)."""
    t0 = time.perf_counter()
    peak = [0, 0]
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-m", "coordplan", *args], cwd=src, stdout=subprocess.DEVNULL,
                                stderr=err, text=True, env={**os.environ, "PYTHONPATH": str(src)})
        done = threading.Event()

        def watch() -> None:
            while not done.wait(MEMORY_POLL_S):
                pss, rss = _tree_memory(proc.pid)
                peak[0], peak[1] = max(peak[0], pss), max(peak[1], rss)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        _pid, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        done.set()
        watcher.join()
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read()
    cpu = usage.ru_utime + usage.ru_stime
    return {"rc": proc.returncode, "wall_s": wall, "cpu_s": cpu, "peak_gb": peak[0] / 1e9,
            "peak_rss_sum_gb": peak[1] / 1e9, "maxrss_gb": usage.ru_maxrss / 1e6,
            "err": text.strip().splitlines()[-1:] or [""]}


#: One-hole jobs the cell cannot drill, one per refusal kind (as tests/test_reliability.py's), on a
#: 2700 x 2400 mm sheet: x, y of the hole [mm].
REFUSALS = {"FAR": (2500.0, 2250.0), "TILT": (2400.0, 900.0), "LOW": (2300.0, 1100.0)}


def refusal_job(hid: str, folder: Path) -> Path:
    """A one-hole job refused for ``hid``'s reason (REFUSALS)."""
    x, y = REFUSALS[hid]
    path = folder / f"refuse_{hid}.toml"
    path.write_text(f'name = "refuse_{hid}"\nworkcell = "{PROBLEMS / "workcell_default.toml"}"\n[sheet]\n'
                    'outline_mm = [[0.0, 0.0], [2700.0, 0.0], [2700.0, 2400.0], [0.0, 2400.0]]\n'
                    f'height_mm = 1570.0\nthickness_mm = 1.6\n[[holes]]\nid = "{hid}"\nx_mm = {x}\ny_mm = {y}\n')
    return path


def plan_case(src: Path, job: Path, mode: str, out: Path, extra: list[str]) -> dict[str, Any]:
    """Plan ``job`` with SRC's code; the run's figures and the plan's makespan and stage times."""
    row = run(src, ["plan", str(job), "--out", str(out), "--mode", mode, "--quiet", *extra])
    plan = out / "plan.json"
    if row["rc"] == 0 and plan.exists():
        p = json.loads(plan.read_text())
        row["makespan_s"] = p["makespan_s"]
        timings = out / "timings.json"
        if timings.exists():
            t = json.loads(timings.read_text())
            row["stages"] = t.get("diagnostics.stage_times_s")
    return row


def median(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(vals) if vals else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["random_25", "paper_close_even"],
                    choices=["random_25", "paper_close_even", "mrroc_m3_paper", "scale_1000", "scale_1000_paper",
                             "refusals"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(RANDOM_SEEDS), help="seeds of the random jobs")
    ap.add_argument("--time-limit", default=None, help="passed to coordplan plan of the code after (default: its own)")
    ap.add_argument("--before", type=Path, default=None, help="a checkout of the code before (same run)")
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    a = ap.parse_args()
    srcs = [("after", ROOT)] + ([("before", a.before)] if a.before is not None else [])
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        jobs: list[tuple[str, Path, str]] = []
        if "random_25" in a.cases:
            jobs += [(f"random_25_s{s}", random_job(s, folder), "fast") for s in a.seeds]
        if "paper_close_even" in a.cases:
            jobs.append(("paper_close_even", PROBLEMS / "paper_close_even.toml", "paper"))
        if "mrroc_m3_paper" in a.cases:
            jobs.append(("mrroc_m3_paper", PROBLEMS / "mrroc_m3.toml", "paper"))
        if "scale_1000" in a.cases:
            jobs.append(("scale_1000", scale_job(1000, folder), "fast"))
        if "scale_1000_paper" in a.cases:
            jobs.append(("scale_1000_paper", scale_job(1000, folder), "paper"))
        if "refusals" in a.cases:
            jobs += [(f"refuse_{hid}", refusal_job(hid, folder), "fast") for hid in REFUSALS]
        for name, job, mode in jobs:
            # Repeat k runs the codes in turn, the first one first on even k and last on odd k
            # (A B, B A, A B): back-to-back runs here are not alike, the first of two slower by up
            # to a second (stop 47, docs/speed.md), and before this every repeat of one code ran
            # before any of the other's.
            with_check = name == "paper_close_even" or name.startswith("refuse_")
            runs: dict[str, list[dict[str, Any]]] = {label: [] for label, _ in srcs}
            checks_of: dict[str, list[dict[str, Any]]] = {label: [] for label, _ in srcs}
            for k in range(a.repeats):
                for label, src in (srcs if k % 2 == 0 else srcs[::-1]):
                    extra = ["--time-limit", a.time_limit] if label == "after" and a.time_limit is not None else []
                    runs[label].append(plan_case(src, job, mode, folder / f"{name}_{label}_{k}", extra))
                    if with_check:
                        checks_of[label].append(run(src, ["check", str(job)]))
            for label, _src in srcs:
                rows = runs[label]
                res = {"case": name, "code": label, "mode": mode, "runs": rows,
                       "wall_s": median(rows, "wall_s"), "cpu_s": median(rows, "cpu_s"),
                       "makespan_s": median(rows, "makespan_s"), "peak_gb": median(rows, "peak_gb"),
                       "peak_rss_sum_gb": median(rows, "peak_rss_sum_gb"), "maxrss_gb": median(rows, "maxrss_gb"),
                       "failed": [r["err"] for r in rows if r["rc"]]}
                if with_check:
                    checks = checks_of[label]
                    res["check_wall_s"] = median(checks, "wall_s")
                    res["check_cpu_s"] = median(checks, "cpu_s")
                    res["check_lines"] = sorted({c["err"][0].split(": ", 2)[-1] for c in checks if c["rc"]})
                results.append(res)
                print(json.dumps({k: v for k, v in res.items() if k != "runs"}), flush=True)
    print("\n| case | code | mode | wall s | CPU s | peak GB (PSS sum) | RSS sum GB | max RSS GB | makespan s "
          "| check wall s | failed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        def f(x: float | None) -> str:
            return "" if x is None else f"{x:.2f}"
        print(f"| {r['case']} | {r['code']} | {r['mode']} | {f(r['wall_s'])} | {f(r['cpu_s'])} | "
              f"{f(r['peak_gb'])} | {f(r['peak_rss_sum_gb'])} | {f(r['maxrss_gb'])} | {f(r['makespan_s'])} | {f(r.get('check_wall_s'))} | {len(r['failed'])} |")
    if a.out is not None:
        a.out.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
