"""The ``coordplan`` command line. Errors print one line (no traceback) and exit with code 2."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from coordplan.errors import CoordplanError

if TYPE_CHECKING:
    from coordplan.planfile.model import FixtureSchedule, OrderDiagnostics, PlanFile
    from coordplan.problem.job import Problem

EXIT_OK = 0
#: A bad input (file, field, value) or a problem that cannot be planned.
EXIT_INVALID = 2
#: A plan file that parses but breaks the plan's rules.
EXIT_VIOLATIONS = 1
#: Plans with at least this many samples have the stage results' reference cycles collected before
#: writing (assumption: the 1000-hole paper plan's 1.9 million samples keep ~0.3 GB of NLP and
#: timing objects alive; a collection costs ~0.07 s, not worth it for a small plan).
GC_BEFORE_WRITE_SAMPLES = 500_000
#: Commands that end the process without the interpreter's teardown (``os._exit`` once stdout,
#: stderr and the log are flushed, as mypy's ``util.hard_exit`` does): they start no process or
#: server of their own and close every file they write. Measured: the teardown took 0.31-0.43 s
#: after ``coordplan plan paper_close_even``, 0.25 s after ``coordplan check`` (CasADi's functions,
#: the imported libraries and the plan's arrays freed one by one).
FAST_EXIT_COMMANDS = frozenset({"check", "plan", "validate", "report", "export", "export-urdf", "view"})


class _Status:
    """Live progress on the terminal (rich): a spinner with the stage and the elapsed time, shown
    once a run passes a second; nothing when standard error is not a terminal (a pipe, a log, CI)
    or with --quiet. The library itself prints nothing: make_plan only calls ``progress(stage)``."""

    AFTER_S = 1.0

    def __init__(self, enabled: bool) -> None:
        import time as _time

        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = _time.perf_counter()
        self.live: Any = None  # rich.status.Status once shown

    def __call__(self, stage: str) -> None:
        import time as _time

        dt = _time.perf_counter() - self.t0
        if not self.enabled or dt < self.AFTER_S:
            return
        text = f"{dt:6.1f} s  {stage} ..."
        if self.live is None:
            from rich.console import Console

            self.live = Console(stderr=True).status(text)
            self.live.start()
        else:
            self.live.update(text)

    def done(self) -> None:
        if self.live is not None:
            self.live.stop()
            self.live = None


def _add_problem_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", nargs="?", type=Path, help="job TOML file (names its workcell)")
    p.add_argument("--workcell", type=Path, help="workcell TOML (with --holes, or to override the job's)")
    p.add_argument("--holes", type=Path, help="hole table CSV: id,x_mm,y_mm[,z_mm][,diameter_mm][,nx,ny,nz]")


DEFAULT_WORKCELL_NAME = "workcell_default.toml"


def _load(args: argparse.Namespace) -> Problem:
    """The problem named by the arguments: a job TOML, or a workcell with a hole CSV.

    A CSV given as the positional argument goes with ``--workcell``, or else with the
    ``workcell_default.toml`` beside it.
    """
    from coordplan.errors import ProblemError
    from coordplan.problem import load_problem

    problem, holes, workcell = args.problem, args.holes, args.workcell
    if problem is not None and problem.suffix.lower() == ".csv":
        csv_path: Path = problem
        problem, holes = None, csv_path
        if workcell is None:
            workcell = csv_path.parent / DEFAULT_WORKCELL_NAME
            if not workcell.exists():
                raise ProblemError("--workcell", None, f"a hole CSV needs a workcell (no {workcell})", str(holes))
    loaded = load_problem(problem, workcell=workcell, holes_csv=holes)
    args.source = loaded.source
    return loaded


#: Top-level tables only a workcell file has (coordplan.problem.files.WorkcellFile).
WORKCELL_TABLES = ("robot", "bench", "fixture", "process", "collision")


def _is_workcell_file(path: Path | None) -> bool:
    if path is None or path.suffix.lower() != ".toml":
        return False
    import tomllib

    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return False
    # A workcell file has the cell's tables; a job file names holes and (usually) its workcell.
    return any(k in data for k in WORKCELL_TABLES) and "workcell" not in data


def cmd_check(args: argparse.Namespace) -> int:
    """Load and validate a problem (or a workcell file alone); print its summary."""
    from coordplan.problem import load_workcell
    from coordplan.problem.summary import summary, workcell_summary

    if args.holes is None and _is_workcell_file(args.problem):
        print(workcell_summary(load_workcell(args.problem)))
    else:
        problem = _load(args)
        if not args.no_screen:
            from coordplan.pipeline.screen import screen

            screen(problem)
        print(summary(problem))
        if problem.workcell.physics.enabled:  # the thrust and the deflection foreseen (issue 31)
            from coordplan.physics.foresee import foresight_lines

            print("\n".join(foresight_lines(problem)))
    print("check     ok")
    return EXIT_OK


def cmd_export_urdf(args: argparse.Namespace) -> int:
    """Write the workcell's robot as URDF."""
    from coordplan.kinematics.urdf import to_urdf
    from coordplan.problem import load_workcell

    wc = load_workcell(args.workcell)
    text = to_urdf(wc.robot.chain)
    if args.out is None:
        sys.stdout.write(text)
    else:
        from coordplan.atomic import write_atomic

        write_atomic(args.out, text)
        print(f"wrote {args.out}")
    return EXIT_OK


def _schedule_note(fs: FixtureSchedule | None) -> str:
    if fs is None:
        return ""
    if fs.used == "global":
        turn = "refused" if fs.turn_by_turn_makespan_s is None else f"{fs.turn_by_turn_makespan_s:.2f} s"
        return f"; global fixture schedule {fs.global_makespan_s or 0.0:.2f} s against turn by turn {turn}"
    return f"; turn by turn kept ({fs.why or ''})"


def _summary_lines(plan: PlanFile, timings: dict[str, float]) -> list[str]:
    from coordplan.planfile.bounds import bounds_line

    diag = plan.diagnostics
    fx = diag.fixture
    nlp = diag.nlp
    tp = diag.time_plan
    stage = "  ".join(f"{k.removesuffix('_s')} {v:.2f}" for k, v in timings.items())
    return [
        f"plan      {plan.problem.name}: {len(plan.holes)} holes, mode {plan.mode.value}",
        f"makespan  {plan.makespan_s:.2f} s (drilling span {plan.drilling_span_s or 0.0:.2f} s), "
        f"robot idle {plan.robot_idle_s or 0.0:.2f} s",
        f"fixture   {fx.supports} supports, {fx.base_steps} base steps, locomotion {fx.locomotion_time_s:.1f} s, "
        f"SARSA gaps {fx.sarsa_nonzero_gaps}/{fx.sarsa_moves} ({fx.placement.method})",
        f"nlp       {nlp.status} in {nlp.iterations} iterations, {nlp.waypoints} waypoints, "
        f"residual {nlp.max_position_residual_mm or 0.0:.1e} mm",
        f"time plan {tp.solved} {tp.status}" + _schedule_note(tp.fixture_schedule),
        f"bound     {bounds_line(plan)}",
        "order     " + (f"{diag.order.order}, {diag.order.method}" if diag.order is not None else "unknown"),
        *_budget_lines(diag.order),
        f"solvers   {stage} (s)",
    ]


def _budget_lines(order: OrderDiagnostics | None) -> list[str]:
    """The time limit's line (issue 27): the limit and what it left out, if anything."""
    budget = order.budget if order is not None else None
    if not budget:
        return []
    limit = budget.get("time_limit_s")
    skipped = budget.get("skipped") or []
    head = "no time limit" if limit is None else f"time limit {limit:g} s"
    return [f"budget    {head}" + (f"; left out: {', '.join(skipped)}" if skipped else "; nothing left out")]


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan a problem and write plan.json, trajectory.npz (trajectory.csv with --csv, the report with --report)."""
    import time as _time

    from coordplan.errors import CoordplanError as _CE
    from coordplan.fixture.settings import FixtureSettings
    from coordplan.pipeline import PlanSettings, make_plan
    from coordplan.planfile import write_diagnostics, write_plan
    from coordplan.problem import Order
    from coordplan.timing.settings import Mode, TimingSettings

    problem = _load(args)
    settings = PlanSettings(
        timing=TimingSettings(mode=Mode(args.mode), period=args.period),
        fixture=FixtureSettings(placement=args.placement, goal_rule=args.goal_rule, seed=args.seed),
        assignment=args.assignment,
        schedule=args.schedule,
        order=None if args.order is None else Order(args.order),
        time_limit_s=args.time_limit,
    )
    out: Path = args.out
    status = _Status(enabled=not args.quiet)
    t0 = _time.perf_counter()
    try:
        bundle = make_plan(problem, settings, progress=status)
    except _CE as exc:
        status.done()
        details = {"error": exc.one_line(), "kind": type(exc).__name__, "problem": problem.source,
                   "culprits": getattr(exc, "culprits", []), "constraint": getattr(exc, "constraint", ""),
                   "details": getattr(exc, "details", {}),
                   "violations": [str(v) for v in getattr(exc, "violations", [])]}
        write_diagnostics(out, details)
        raise
    status.done()
    plan, stage_times, packed = bundle.plan, bundle.stage_times, bundle.packed
    samples = len(bundle.trajectory.t)
    del bundle  # the stage results (NLP, timing pieces, fixture) are not written: free them first
    if samples >= GC_BEFORE_WRITE_SAMPLES:  # their reference cycles too, before the write's buffers
        import gc

        gc.collect()
    written = write_plan(out, plan, {"total_s": _time.perf_counter() - t0}, csv=args.csv, packed=packed)
    if not args.quiet:
        for line in _summary_lines(plan, stage_times):
            print(line)
        print(f"wrote     {', '.join(str(p) for p in written if p.name != 'timings.json')}")
    if args.report:
        from coordplan.report import write_report

        write_report(out / "plan.json", quiet=args.quiet)
    return EXIT_OK


def _time_limit(text: str) -> float | None:
    """``--time-limit``'s value: seconds, or ``none`` for no limit."""
    if text.strip().lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds or 'none', got {text!r}") from None


def cmd_validate(args: argparse.Namespace) -> int:
    """Re-check a plan file independently; print every violation."""
    from coordplan.planfile import load_plan
    from coordplan.validator import validate_plan

    plan = load_plan(args.plan)
    violations = validate_plan(plan)
    if violations:
        for v in violations:
            print(f"violation: {v}")
        print(f"{args.plan}: {len(violations)} violation(s)", file=sys.stderr)
        return EXIT_VIOLATIONS
    print(f"{args.plan}: valid ({len(plan.holes)} holes, makespan {plan.makespan_s:.2f} s)")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    """Write a plan's robot motion for a controller: ROS 2 JointTrajectory YAML, COMAU PDL2 or CSV."""
    from coordplan.atomic import write_atomic
    from coordplan.export.from_plan import export_plan
    from coordplan.planfile import load_plan

    text, traj = export_plan(load_plan(args.plan), args.format, args.rate_hz, "--rate-hz", str(args.plan))
    write_atomic(args.out, text)
    if not args.quiet:
        print(f"wrote     {args.out} ({args.format}, {len(traj.t)} samples, {traj.duration_s:.2f} s)")
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmark and write results.csv and summary.md."""
    import json as _json

    from coordplan.bench import (
        Case,
        dask_executor,
        default_cases,
        execute,
        local_executor,
        plan_tasks,
        read_rows,
        scaling_cases,
        summarise,
        sweep_cases,
    )
    from coordplan.bench.runner import machine

    problems_dir = args.problems_dir
    if args.problems:
        cases = [Case(Path(p).stem, str(p)) for p in args.problems]
    else:
        cases = default_cases(problems_dir)
    if args.scaling:
        names = {c.name for c in cases}
        cases += [c for c in scaling_cases() if c.name not in names]
    if args.sweep:
        cases = sweep_cases(cases, args.sweep)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.csv"
    if args.force and results.exists():
        results.unlink()
    rows = read_rows(results)
    done = {(r["case"], r["mode"], r["repeat"]) for r in rows if r["stage"] in ("plan", "error")}
    tasks = plan_tasks(cases, args.modes, args.repeats, problems_dir, done)
    executor = local_executor if args.executor == "local" else dask_executor(args.scheduler, args.workers)
    say = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    say(f"{len(tasks)} tasks to run ({len(done)} already measured in {results})")
    execute(tasks, executor, results, say)
    rows = read_rows(results)
    info = machine()
    (out / "machine.json").write_text(_json.dumps(info, indent=1) + "\n")
    text = summarise(rows, info, plot=out / "scaling.png")
    (out / "summary.md").write_text(text)
    if args.page is not None:
        from coordplan.atomic import write_atomic
        from coordplan.bench.page import page_text

        command = "coordplan bench " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "coordplan bench"
        write_atomic(args.page, page_text(rows, info, command, plot=args.page.with_name("scaling.png")))
    if not args.quiet:
        print(f"wrote {results} and {out / 'summary.md'}" + (f" and {args.page}" if args.page is not None else ""))
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    """Write report.html, report.md and the figures next to a plan.json (or diagnostics.json)."""
    from coordplan.report import write_report

    write_report(args.plan, quiet=args.quiet, animation=not args.no_animation, view=not args.no_view)
    return EXIT_OK


def cmd_view(args: argparse.Namespace) -> int:
    """Write the plan's offline 3D page (default: view.html beside the plan)."""
    from coordplan.view import write_view

    out = write_view(args.plan, args.out)
    if not args.quiet:
        print(f"wrote     {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    ap = argparse.ArgumentParser(
        prog="coordplan",
        description="Plan a COMAU NS16 drilling robot and a SwarmItFIX fixture together (mm, s, rad).",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("check", help="load and validate a problem, print its summary",
                       description="Load and validate a problem, screen every hole (reachable with the drill "
                       "normal to the sheet, supportable by a head) and print its summary. Exit 0 when valid, 2 "
                       "with a one-line reason when not.")
    _add_problem_args(p)
    p.add_argument("--no-screen", action="store_true",
                   help="only load and validate the files; skip the per-hole reach and support screening")
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("plan", help="plan a problem: writes DIR/plan.json and DIR/trajectory.npz",
                       description="Plan both robots and their time plan; the plan is validated before it is "
                       "written. Exit 0 only for a valid plan; otherwise exit 2 with a one-line reason and "
                       "DIR/diagnostics.json.")
    _add_problem_args(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--mode", choices=["paper", "fast"], default="fast",
                   help="paper: TCP at constant tool feed between holes (Eq. 12); fast: Ruckig/TOPP-RA transfers")
    p.add_argument("--placement", choices=["program", "eq5"], default="program",
                   help="support placement: the constrained program (default) or the paper's Eq. 5 rule")
    p.add_argument("--goal-rule", choices=["lookahead", "nearest-head", "stay", "paper"], default="lookahead",
                   help="which qualifying base pose an agent takes (paper: Eq. 6-8 as written, docs/fixture.md)")
    p.add_argument("--assignment", choices=["round-robin", "milp"], default="round-robin",
                   help="agents take supports in turn (time plan: LP), or a MILP chooses (kept when shorter)")
    p.add_argument("--schedule", choices=["global", "turn"], default="global",
                   help="fixture goals: the global CP-SAT model with the time plan, kept when shorter (default), "
                        "or turn by turn only")
    p.add_argument("--order", choices=["keep", "optimize"], default=None,
                   help="drill in the hole table's order, or let coordplan sequence the holes (default: the "
                        "job's `order`, optimize when it gives none)")
    p.add_argument("--period", type=float, default=0.004, help="controller sampling period of the trajectory [s]")
    from coordplan.pipeline.defaults import DEFAULT_TIME_LIMIT_S

    p.add_argument("--time-limit", type=_time_limit, default=DEFAULT_TIME_LIMIT_S, metavar="SECONDS",
                   help="bound the whole plan [s] (default: " + ("none" if DEFAULT_TIME_LIMIT_S is None else f"{DEFAULT_TIME_LIMIT_S:g}")
                   + "; 'none': no limit, the same plan whatever the machine's load): the first "
                        "order is planned in full, the order search and other orders' plans spend what is left")
    p.add_argument("--seed", type=int, default=0, help="seed of SARSA's exploration")
    p.add_argument("--report", action="store_true", help="also write the report (report.html, figures)")
    p.add_argument("--csv", action="store_true", help="also write DIR/trajectory.csv (t, q1..q6 per sample)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=cmd_plan)
    p = sub.add_parser("validate", help="re-check a plan file independently",
                       description="Re-check a plan file from its contents alone (Pinocchio for the kinematics). "
                       "Prints every violation; exit 0 when there is none, 1 when there are, 2 for an unreadable file.")
    p.add_argument("plan", type=Path, help="plan.json")
    p.set_defaults(func=cmd_validate)
    p = sub.add_parser("report", help="write DIR/report.html (figures embedded), report.md and the PNGs",
                       description="Draw a plan and explain every solver's work in one self-contained HTML page "
                       "(opens offline), with each figure as a PNG and a short report.md. Given a failed run's "
                       "diagnostics.json, the page names the holes and constraints that made it infeasible.")
    p.add_argument("plan", type=Path, help="DIR/plan.json or DIR/diagnostics.json")
    p.add_argument("--no-animation", action="store_true", help="skip the animated GIF")
    p.add_argument("--no-view", action="store_true", help="skip the 3D view (view.html)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("export", help="write a plan's motion for a controller: ROS 2 YAML, COMAU PDL2 or CSV",
                       description="Write the robot's motion of a plan file as a ROS 2 trajectory_msgs/JointTrajectory "
                       "(YAML), a COMAU PDL2 program (C5G) or CSV (t, q, qd, qdd). With --rate-hz the samples are "
                       "resampled (quintic Hermite through the plan's positions, velocities and accelerations) and "
                       "checked against the joint limits first. docs/export.md describes the formats.")
    p.add_argument("plan", type=Path, help="DIR/plan.json")
    p.add_argument("--format", choices=["ros2", "pdl2", "csv"], required=True)
    p.add_argument("--rate-hz", type=float, default=None,
                   help="resample at this rate [Hz] (default: the plan's own samples)")
    p.add_argument("--out", type=Path, required=True, help="output file")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_export)
    p = sub.add_parser("bench", help="benchmark every problem and baseline; results CSV and Markdown summary",
                       description="Time every stage on every problem (default: all of problems/) in both modes, "
                       "with repeats, next to the baselines; resumable (rows already in the CSV are skipped "
                       "unless --force). Runs in-process or on a Dask cluster.")
    p.add_argument("problems", nargs="*", type=Path, help="job TOML files (default: every job in --problems-dir)")
    p.add_argument("--problems-dir", type=Path, default=Path("problems"), help="folder of the reference problems")
    p.add_argument("--modes", nargs="+", choices=["paper", "fast"], default=["paper", "fast"])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--scaling", action="store_true", help="add generated problems of 10, 30, 100, 300, 1000 holes")
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2",
                   help="sweep a parameter: process.safe_d_mm, process.max_support_d_mm, process.tool_feed_mm_s, "
                   "fixture.agents, path.eta_deg (repeatable)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results"), help="output folder")
    p.add_argument("--force", action="store_true", help="measure again rows already in the CSV")
    p.add_argument("--page", type=Path, default=None, metavar="FILE",
                   help="also write the whole benchmark page (docs/benchmarks.md) from this run's rows")
    p.add_argument("--executor", choices=["local", "dask"], default="local")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (default: start a local cluster)")
    p.add_argument("--workers", type=int, default=2, help="workers of the local Dask cluster")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_bench)
    p = sub.add_parser("view", help="write the plan's offline, animated 3D view (one HTML page)",
                       description="Write one self-contained HTML page (three.js inside, no network) that shows both "
                       "robots moving through the plan in 3D: the arm's collision bodies posed from the plan's DH chain, "
                       "the sheet and its holes, the bench, each agent's base, PKM and head, the least clearance. Open "
                       "it at an instant with view.html#t=SECONDS. docs/view.md describes it.")
    p.add_argument("plan", type=Path, help="DIR/plan.json")
    p.add_argument("--out", type=Path, default=None, help="output file (default: view.html beside the plan)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_view)
    p = sub.add_parser("export-urdf", help="write the robot of a workcell as URDF (metres)",
                       description="Write the NS16 DH chain of a workcell as URDF (lengths in metres).")
    p.add_argument("workcell", type=Path, help="workcell TOML")
    p.add_argument("--out", type=Path, default=None, help="output file (default: standard output)")
    p.set_defaults(func=cmd_export_urdf)
    from coordplan.plant.cli import add_parsers as add_batch_parsers  # coordplan batch, coordplan study

    add_batch_parsers(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    ap = build_parser()
    args = ap.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except CoordplanError as exc:
        msg = exc.one_line()
        source = getattr(args, "source", "")
        if source and not msg.startswith(source):
            msg = f"{source}: {msg}"  # name the file for refusals found while planning
        print(f"coordplan {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print(f"coordplan {args.command}: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """The console entry point: :func:`main`, then the exit (without the interpreter's teardown
    for the commands in FAST_EXIT_COMMANDS)."""
    argv = sys.argv[1:]
    code = main(argv)
    if argv and argv[0] in FAST_EXIT_COMMANDS:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except OSError:  # a closed pipe (coordplan check ... | head): nothing left to say
            pass
        logging.shutdown()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
