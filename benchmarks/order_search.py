"""What the fixture-aware order search earns on unseen jobs, and when it finds it (issue 27).

    python benchmarks/order_search.py [--jobs 40] [--seed 43] [--workers 2]
                                      [--out benchmarks/results/order_search.md]

Plans ``--jobs`` seeded random hole tables of 4-30 holes over the default sheet (the generator
of benchmarks/random_jobs.py) with ``coordplan plan --mode fast`` (``--order optimize``, no time
limit), each in its own process, and reads every plan's ``diagnostics.order`` block:

* the search's orders scored, why it stopped, and each order it took (the move, the number of
  orders scored when it was found, its estimate);
* the exact plans compared (the tour's, the search's, the table's) and which one was kept; the
  gain is the tour's plan over the kept one;
* ``patience``: the most orders scored between two of the local search's improvements up to its
  last one (the seeds' and the finalists' takes left out). A local search that stops after P
  orders without an improvement (the stopping rule stop 42 left untried) would have stopped
  before its last improvement on every job whose patience is above P.

``--from-csv FILE`` rebuilds the page from a recorded run's CSV without planning.

Every plan written passed coordplan's validator (``coordplan plan`` writes no other). The table
goes to ``--out`` and the rows to the CSV beside it.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import random_jobs as RJ  # noqa: E402

from coordplan.problem import load_workcell  # noqa: E402

#: The patience values the table counts losses for [orders scored] (assumption: a third to a half
#: of the search's 30-estimate limit).
PATIENCES = (8, 12, 16)


@dataclass(frozen=True)
class Row:
    """One job's search and plans (times [s])."""

    job: str
    holes: int
    outcome: str
    scored: int | None
    stopped: str
    taken: str
    last_found: int | None
    patience: int | None
    tour_plan_s: float | None
    kept: str
    kept_s: float | None
    gain_pct: float | None
    wall_s: float


def _row(name: str, n: int, plan: Path, rc: int, line: str, wall: float) -> Row:
    if rc != 0 or not plan.exists():
        return Row(name, n, f"refused: {line}", None, "", "", None, None, None, "", None, None, wall)
    d = json.loads(plan.read_text())
    o = d["diagnostics"].get("order") or {}
    fs = o.get("fixture_search") or {}
    compared = o.get("compared") or []
    taken = fs.get("taken", [])
    last, patience = _patience([(str(t["move"]), int(t["orders_scored"])) for t in taken])
    tour = next((c for c in compared if c.get("planned") and c.get("makespan_s") is not None
                 and c.get("order") not in ("the fixture-aware order", "the hole table's order")), None)
    kept = next((c for c in compared if c.get("kept")), None)
    tour_s = None if tour is None else float(tour["makespan_s"])
    kept_s = float(d["makespan_s"])
    name_kept = "tour" if kept is None or kept is tour else str(kept.get("order"))
    gain = None if tour_s is None else 100.0 * (tour_s - kept_s) / tour_s
    return Row(name, n, "planned", fs.get("orders_scored"), fs.get("stopped") or str(fs.get("skipped", ""))[:60],
               "; ".join(f"{t['move']} @{t['orders_scored']}" for t in taken), last, patience, tour_s, name_kept,
               kept_s, gain, wall)


#: The moves of the search's seeds (scored before its local search) and of its finalists (CP-SAT
#: re-solving orders already scored, after the local search: pipeline/fixture_order.py).
SEED_MOVES = ("the table's order", "the tour reversed", "the table's order reversed")
FINALIST_MOVE = "CP-SAT on a close order"


def _patience(taken: list[tuple[str, int]]) -> tuple[int | None, int | None]:
    """The local search's last improvement (orders scored when it was found) and its patience: the
    most orders scored between two of its improvements, counted from the seeds' end (the tour and
    its three seeds: 4 orders). The seeds and the finalists' CP-SAT re-solves are not local-search
    improvements: a rule that stops the local search changes neither (the finalists then run on
    the orders scored so far, which this cannot say)."""
    found = [k for move, k in taken if move not in SEED_MOVES and move != FINALIST_MOVE]
    if not found:
        return None, None
    return found[-1], max(b - a for a, b in zip([len(SEED_MOVES) + 1, *found], found))


def _parse_taken(text: str) -> list[tuple[str, int]]:
    """The CSV's ``taken`` column back as (move, orders scored) pairs."""
    out = []
    for part in filter(None, text.split("; ")):
        move, _, k = part.rpartition(" @")
        out.append((move, int(k)))
    return out


def _from_csv(path: Path) -> list[Row]:
    """The rows of a recorded run (its CSV), their last improvement and patience computed again
    from the ``taken`` column (so that a change of this page's rules needs no new plans)."""
    def num(v: str, kind: type) -> Any:
        return None if v in ("", "None") else kind(v)

    rows = []
    with path.open(newline="") as f:
        for r in csv.DictReader(f):
            last, patience = _patience(_parse_taken(r["taken"]))
            rows.append(Row(r["job"], int(r["holes"]), r["outcome"], num(r["scored"], int), r["stopped"], r["taken"],
                            last, patience, num(r["tour_plan_s"], float), r["kept"], num(r["kept_s"], float),
                            num(r["gain_pct"], float), float(r["wall_s"])))
    return rows


def _write_csv(path: Path, rows: list[Row]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(asdict(rows[0])))
        w.writeheader()
        w.writerows(asdict(r) for r in rows)


def page(rows: list[Row], header: str) -> list[str]:
    """The results page: the summary, then one row per job."""
    searched = [r for r in rows if r.scored is not None]
    won = [r for r in searched if r.kept not in ("tour", "")]
    lines = ["# The fixture-aware order search on unseen jobs", "", header, "",
             f"- jobs planned: {sum(r.outcome == 'planned' for r in rows)} of {len(rows)}; the search ran on "
             f"{len(searched)} (the others: the robot's tour sets the cycle), and ended at its estimate limit on "
             f"{sum(r.stopped == 'estimate limit' for r in searched)};",
             f"- the kept plan is another order than the tour's on {len(won)} of them "
             f"({sum(r.kept == 'the fixture-aware order' for r in won)} the search's, "
             f"{sum(r.kept == 'the hole table' + chr(39) + 's order' for r in won)} the table's);"]
    if won:
        gains = [r.gain_pct for r in won if r.gain_pct is not None]
        lines.append(f"- their gain over the tour's plan: median {statistics.median(gains):.1f} %, "
                     f"largest {max(gains):.1f} %;")
        fin = [r.job for r in won if FINALIST_MOVE in r.taken]
        lines.append(f"- the finalists' CP-SAT (after the local search) took an order on {len(fin)} of the {len(won)};")
    for p in PATIENCES:
        lost = [r.job for r in won if r.patience is not None and r.patience > p]
        lines.append(f"- a local search stopping after {p} orders without an improvement would have stopped before "
                     f"its last improvement on {len(lost)} of the {len(won)} ({', '.join(lost) or 'none'});")
    lines += ["", "Patience: the most orders scored between two of the local search's improvements (from the "
              "seeds' end, 4 orders), the seeds' and the finalists' takes left out.", "",
              "| job | holes | orders scored | stopped | taken (move @ orders scored) | patience | tour's plan s "
              "| kept | kept s | gain % | wall s |", "|---|---:|---:|---|---|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r.job} | {r.holes} | {r.scored if r.scored is not None else ''} | {r.stopped} | {r.taken} | "
                     f"{'' if r.patience is None else r.patience} | "
                     f"{'' if r.tour_plan_s is None else f'{r.tour_plan_s:.2f}'} | {r.kept or r.outcome} | "
                     f"{'' if r.kept_s is None else f'{r.kept_s:.2f}'} | "
                     f"{'' if r.gain_pct is None else f'{r.gain_pct:.1f}'} | {r.wall_s:.1f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=43)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "order_search.md")
    ap.add_argument("--from-csv", type=Path, default=None,
                    help="rebuild the page from a recorded run's CSV (no planning)")
    a = ap.parse_args()
    if a.from_csv is not None:
        rows = _from_csv(a.from_csv)
        old = a.out.read_text().splitlines() if a.out.exists() else []
        header = next((ln for ln in old if ln.startswith("`python benchmarks/order_search.py")), "")
        a.out.write_text("\n".join(page(rows, header)) + "\n")
        _write_csv(a.out.with_suffix(".csv"), rows)
        return
    wc = load_workcell(RJ.WORKCELL)
    outline, margin = list(wc.sheet.outline), wc.process.edge_margin
    rng = np.random.default_rng(a.seed)
    sizes = [int(v) for v in rng.integers(RJ.MIN_HOLES, RJ.MAX_HOLES + 1, size=a.jobs)]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        jobs = [(RJ.write_job(folder, f"r{i + 1:03d}", a.seed * 1000 + i, sizes[i], outline, margin, RJ.WORKCELL),
                 sizes[i]) for i in range(a.jobs)]

        def one(job: tuple[Path, int]) -> Row:
            path, n = job
            out = folder / "plans" / path.stem
            tj = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "coordplan", "plan", str(path), "--out", str(out), "--mode",
                                "fast", "--quiet"], capture_output=True, text=True, cwd=ROOT)
            row = _row(path.stem, n, out / "plan.json", p.returncode, RJ.one_line(p.stderr), time.perf_counter() - tj)
            print(f"{row.job} ({n} holes): {row.outcome}, kept {row.kept}, gain {row.gain_pct}, "
                  f"last improvement @{row.last_found}, patience {row.patience}", flush=True)
            return row

        with ThreadPoolExecutor(a.workers) as pool:
            rows = list(pool.map(one, jobs))
    total = time.perf_counter() - t0
    header = (f"`python benchmarks/order_search.py --jobs {a.jobs} --seed {a.seed} --workers {a.workers}` "
              f"({total / 60:.1f} min, fast mode, no time limit).")
    lines = page(rows, header)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(lines) + "\n")
    _write_csv(a.out.with_suffix(".csv"), rows)
    print("\n".join(lines[:12]))


if __name__ == "__main__":
    main()
