"""The ``coordplan batch`` and ``coordplan study`` sub-commands (added to coordplan.cli's parser).

Only argparse is imported here; the batch's libraries (dask, pyarrow) load when a command runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

#: Exit code when some job was not planned (refused or crashed), as a refused ``coordplan plan``.
EXIT_NOT_ALL_PLANNED = 2


class Progress:
    """Progress on the terminal: a rich progress bar on standard error (when it is a terminal) and
    one line per finished job on standard output (unless quiet)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: Any = None
        self.task: Any = None

    def __call__(self, row: dict[str, Any], done: int, total: int) -> None:
        from coordplan.plant.table import format_row

        if sys.stderr.isatty() and not self.quiet:
            if self.bar is None:
                from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

                self.bar = Progress("jobs", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=True)
                self.bar.start()
                self.task = self.bar.add_task("jobs", total=total)
            self.bar.update(self.task, completed=done)
            self.bar.console.print(format_row(row), highlight=False)
        elif not self.quiet:
            print(format_row(row), flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


def _settings(args: argparse.Namespace) -> Any:
    from coordplan.plant.runner import BatchSettings

    return BatchSettings(workers=args.workers, scheduler=args.scheduler)


def cmd_batch(args: argparse.Namespace) -> int:
    """Plan every job on a Dask cluster; write the plans, the results table and the summary."""
    from coordplan.plant.jobs import discover
    from coordplan.plant.runner import run_batch
    from coordplan.plant.summary import write_summary
    from coordplan.plant.table import CSV_NAME, TABLE_NAME

    specs = discover(args.jobs, args.mode, workcell=args.workcell)
    progress = Progress(args.quiet)
    try:
        result = run_batch(specs, args.out, _settings(args), on_row=progress)
    finally:
        progress.close()
    pages = write_summary(args.out, list(result.rows))
    n = len(result.rows)
    planned = sum(1 for r in result.rows if r["status"] == "planned")
    if not args.quiet:
        print(f"batch     {n} jobs: {planned} planned, {n - planned} not; {len(result.ran)} run now, "
              f"{len(result.kept)} kept from before; {result.wall_time_s:.1f} s")
        print(f"wrote     {args.out / TABLE_NAME}, {args.out / CSV_NAME}, {', '.join(str(p) for p in pages)}")
    if planned < n:
        print(f"coordplan batch: {n - planned} of {n} jobs not planned (see {args.out / 'summary.md'})", file=sys.stderr)
        return EXIT_NOT_ALL_PLANNED
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """Plan every workcell variant times the jobs; map each robot placement's reach; name the best."""
    from coordplan.plant.study import run_study

    progress = Progress(args.quiet)
    say = (lambda _m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    try:
        result = run_study(args.workcell, args.jobs, args.vary, args.out, args.mode, _settings(args),
                           on_row=progress, say=say)
    finally:
        progress.close()
    if not args.quiet:
        for r in result.rows:
            reach = "" if r["reach_share"] is None else f", reachable {100 * r['reach_share']:.1f} %"
            out = "" if not r["holes_out_of_reach"] else f", {r['holes_out_of_reach']} holes out of reach"
            print(f"{r['variant']:8s}  {r['planned']}/{r['jobs']} planned, total makespan "
                  f"{r['total_makespan_s']:.2f} s{reach}{out}  ({r['label']})")
        print(f"study     {result.verdict}")
        print(f"wrote     {args.out / 'study.md'}, {args.out / 'study.csv'}, {args.out / 'study.png'}")
    return 0


def _worker_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--mode", choices=["fast", "paper"], default="fast",
                   help="paper: TCP at constant tool feed between holes (Eq. 12); fast: Ruckig/TOPP-RA transfers")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=2, help="worker processes of the local Dask cluster (default 2)")
    g.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:8786)")
    p.add_argument("--quiet", action="store_true")


def add_parsers(sub: Any) -> None:
    """Add ``batch`` and ``study`` to coordplan.cli's sub-command parsers."""
    p = sub.add_parser("batch", help="plan many jobs on a Dask cluster: plans, a results table, a summary",
                       description="Plan every job (job TOMLs, hole CSVs with --workcell, or folders of them) on "
                       "dask.distributed: a local cluster, or a running scheduler. Each plan goes to "
                       "OUT/plans/MODE/JOB/ (atomically); OUT/results.parquet and results.csv hold one row per job, "
                       "OUT/summary.md and summary.html the totals, the slowest jobs and every refusal; OUT/batch.log "
                       "one line per job. A re-run plans only the jobs without a result for their current inputs. "
                       "Exit 0 when every job is planned, 2 otherwise (docs/batch.md).")
    p.add_argument("jobs", nargs="+", type=Path, help="job TOMLs, hole CSVs, or folders of them")
    p.add_argument("--workcell", type=Path, default=None,
                   help="workcell TOML for the hole CSVs (and overriding the job TOMLs' own); default: a CSV's "
                   "workcell_default.toml beside it")
    _worker_args(p)
    p.set_defaults(func=cmd_batch)
    p = sub.add_parser("study", help="a layout study: workcell variants times jobs, reach maps, the best variant",
                       description="Plan the product of the varied workcell values times the jobs as one batch; "
                       "for robot placements, map the share of a 25 mm grid of sheet points with a collision-free "
                       "drill pose. Writes OUT/study.md, study.csv/.parquet, study.png, reach_VARIANT.png and the "
                       "batch's table; names the best variant (every job planned, least total makespan) and its "
                       "gain over the given workcell (docs/batch.md).")
    p.add_argument("workcell", type=Path, help="the workcell TOML to vary (the jobs are planned in its variants)")
    p.add_argument("jobs", nargs="+", type=Path, help="job TOMLs, hole CSVs, or folders of them")
    p.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="a dotted workcell key and its values, e.g. fixture.agents=2,3 or (vectors separated by ';') "
                   "robot.base_position_mm='1250,550,2900;1300,550,2900' (repeatable: the product is planned)")
    _worker_args(p)
    p.set_defaults(func=cmd_study)


__all__ = ["add_parsers", "cmd_batch", "cmd_study"]
