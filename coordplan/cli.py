"""The ``coordplan`` command line. Errors print one line (no traceback) and exit with code 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from coordplan.errors import CoordplanError

EXIT_OK = 0
EXIT_INVALID = 2


def _add_problem_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", nargs="?", type=Path, help="job TOML file (names its workcell)")
    p.add_argument("--workcell", type=Path, help="workcell TOML (with --holes, or to override the job's)")
    p.add_argument("--holes", type=Path, help="hole table CSV: id,x_mm,y_mm[,z_mm][,diameter_mm]")


DEFAULT_WORKCELL_NAME = "workcell_default.toml"


def _load(args: argparse.Namespace):  # noqa: ANN202 - returns a Problem
    """The problem named by the arguments: a job TOML, or a workcell with a hole CSV.

    A CSV given as the positional argument goes with ``--workcell``, or else with the
    ``workcell_default.toml`` beside it.
    """
    from coordplan.errors import ProblemError
    from coordplan.problem import load_problem

    problem, holes, workcell = args.problem, args.holes, args.workcell
    if problem is not None and problem.suffix.lower() == ".csv":
        problem, holes = None, problem
        if workcell is None:
            workcell = holes.parent / DEFAULT_WORKCELL_NAME
            if not workcell.exists():
                raise ProblemError("--workcell", None, f"a hole CSV needs a workcell (no {workcell})", str(holes))
    return load_problem(problem, workcell=workcell, holes_csv=holes)


def _is_workcell_file(path: Path | None) -> bool:
    if path is None or path.suffix.lower() != ".toml":
        return False
    import tomllib

    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return False
    return "robot" in data and "holes" not in data and "holes_csv" not in data


def cmd_check(args: argparse.Namespace) -> int:
    """Load and validate a problem (or a workcell file alone); print its summary."""
    from coordplan.problem import load_workcell
    from coordplan.problem.summary import summary, workcell_summary

    if args.holes is None and _is_workcell_file(args.problem):
        print(workcell_summary(load_workcell(args.problem)))
    else:
        print(summary(_load(args)))
    print("check     ok")
    return EXIT_OK


def cmd_export_urdf(args: argparse.Namespace) -> int:
    """Write the workcell's robot as URDF."""
    from coordplan.kinematics.urdf import to_urdf
    from coordplan.problem import load_workcell

    wc = load_workcell(args.workcell)
    text = to_urdf(wc.robot)
    if args.out is None:
        sys.stdout.write(text)
    else:
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(args.out)
        print(f"wrote {args.out}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    ap = argparse.ArgumentParser(
        prog="coordplan",
        description="Plan a COMAU NS16 drilling robot and a SwarmItFIX fixture together (mm, s, rad).",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("check", help="load and validate a problem, print its summary",
                       description="Load and validate a problem and print its summary. Exit 0 when "
                       "valid, 2 with a one-line reason when not.")
    _add_problem_args(p)
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("export-urdf", help="write the robot of a workcell as URDF (metres)",
                       description="Write the NS16 DH chain of a workcell as URDF (lengths in metres).")
    p.add_argument("workcell", type=Path, help="workcell TOML")
    p.add_argument("--out", type=Path, default=None, help="output file (default: standard output)")
    p.set_defaults(func=cmd_export_urdf)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    ap = build_parser()
    args = ap.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except CoordplanError as exc:
        print(f"coordplan {args.command}: error: {exc.one_line()}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print(f"coordplan {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
