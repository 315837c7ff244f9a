"""The jobs of a batch: found in the paths given (job TOMLs, hole CSVs, folders of them), each with
the hash of everything its plan depends on.

A job's inputs hash covers the bytes of the job file, of the hole CSV it names, of its workcell
file, of any sheet mesh either names, the planning mode and the coordplan version: a finished plan
whose hash matches is kept on a re-run; any change plans the job again.
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coordplan.errors import ProblemError

#: A hole CSV given without --workcell goes with the workcell file of this name beside it (as for
#: ``coordplan plan``; coordplan.cli.DEFAULT_WORKCELL_NAME).
DEFAULT_WORKCELL_NAME = "workcell_default.toml"
#: Top-level tables only a workcell file has (a folder's workcell files are not jobs).
WORKCELL_TABLES = ("robot", "bench", "fixture", "process", "collision")
#: Planning modes (coordplan.timing.settings.Mode's values).
MODES = ("fast", "paper")


@dataclass(frozen=True)
class JobSpec:
    """One job to plan: what a Dask worker needs, small and picklable.

    Attributes:
        name: The job's key in the results table (the file's stem; unique in a batch).
        path: The job TOML or hole CSV [path, absolute].
        workcell: The workcell TOML used instead of the job's own (a CSV's workcell, a study's
            variant), or None for the job's own.
        mode: ``fast`` or ``paper``.
        inputs_hash: SHA-256 (hex) of the inputs (module docstring).
        variant: The study variant this job belongs to ("" in a plain batch).
    """

    name: str
    path: str
    workcell: str | None
    mode: str
    inputs_hash: str
    variant: str = ""

    @property
    def key(self) -> str:
        """The row's key: variant, job and mode (one row per key in the results table)."""
        return "/".join(p for p in (self.variant, self.name, self.mode) if p)

    @property
    def plan_dir(self) -> str:
        """The job's plan folder, relative to the batch's output folder."""
        parts = ["plans", *([self.variant] if self.variant else []), self.mode, self.name]
        return "/".join(parts)


def _toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ProblemError("file", str(path), "not found", str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError("file", str(path), f"cannot be read: {exc}", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError("file", str(path), f"is not TOML: {exc}", str(path)) from None


def is_workcell_file(path: Path) -> bool:
    """Whether a TOML file is a workcell (it has the cell's tables and names no workcell)."""
    try:
        data = _toml(path)
    except ProblemError:
        return False
    return any(k in data for k in WORKCELL_TABLES) and "workcell" not in data


def _mesh_of(data: dict[str, Any], base: Path) -> list[Path]:
    sheet = data.get("sheet")
    if isinstance(sheet, dict) and isinstance(sheet.get("mesh"), str):
        return [base / sheet["mesh"]]
    return []


def input_files(path: Path, workcell: Path | None) -> list[Path]:
    """Every file a job's plan depends on, in a fixed order: the job file, its hole CSV, its
    workcell, and the sheet meshes they name.

    Raises:
        ProblemError: a file that cannot be read, or a job without a workcell.
    """
    files = [path]
    if path.suffix.lower() == ".csv":
        if workcell is None:
            raise ProblemError("workcell", None, "a hole CSV needs a workcell (--workcell)", str(path))
    else:
        data = _toml(path)
        if isinstance(data.get("holes_csv"), str) and data["holes_csv"]:
            files.append(path.parent / data["holes_csv"])
        files += _mesh_of(data, path.parent)
        if workcell is None:
            if not isinstance(data.get("workcell"), str) or not data["workcell"]:
                raise ProblemError("workcell", None, "missing required field (or pass --workcell)", str(path))
            workcell = path.parent / data["workcell"]
    files.append(workcell)
    files += _mesh_of(_toml(workcell), workcell.parent)
    return files


def inputs_hash(path: Path, workcell: Path | None, mode: str) -> str:
    """SHA-256 (hex) of the job's input files' bytes, the mode and the coordplan version.

    Raises:
        ProblemError: an input file that cannot be read.
    """
    from coordplan.version import __version__

    h = hashlib.sha256(f"coordplan {__version__}\nmode {mode}\n".encode())
    for f in input_files(path, workcell):
        try:
            data = f.read_bytes()
        except OSError as exc:
            raise ProblemError("file", str(f), f"cannot be read: {exc.strerror or exc}", str(path)) from None
        h.update(f"{f.name} {len(data)}\n".encode())
        h.update(data)
    return h.hexdigest()


def _expand(path: Path) -> list[Path]:
    """A folder's jobs: its job TOMLs, and its CSVs that no job TOML there names (sorted)."""
    if not path.is_dir():
        return [path]
    tomls = [p for p in sorted(path.glob("*.toml")) if not is_workcell_file(p)]
    named = set()
    for p in tomls:
        try:
            csv_name = _toml(p).get("holes_csv")
        except ProblemError:
            continue
        if isinstance(csv_name, str) and csv_name:
            named.add((p.parent / csv_name).resolve())
    csvs = [p for p in sorted(path.glob("*.csv")) if p.resolve() not in named]
    return sorted(tomls + csvs)


def discover(paths: list[Path], mode: str, workcell: Path | None = None, variant: str = "") -> list[JobSpec]:
    """The jobs named by ``paths`` (files or folders), with their inputs' hashes.

    Args:
        paths: Job TOMLs, hole CSVs, or folders of them.
        mode: ``fast`` or ``paper``.
        workcell: Workcell TOML for the hole CSVs (and overriding the job TOMLs' own); None: a
            CSV's ``workcell_default.toml`` beside it.
        variant: A study variant's name (the jobs' rows and plan folders carry it).

    Raises:
        ProblemError: no jobs, a missing file, two jobs of the same name, a CSV without a workcell.
    """
    if mode not in MODES:
        raise ProblemError("--mode", mode, f"unknown mode (one of {', '.join(MODES)})")
    files: list[Path] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise ProblemError("jobs", str(p), "not found")
        files += _expand(p)
    specs: list[JobSpec] = []
    seen: dict[str, Path] = {}
    for f in files:
        f = f.resolve()
        suffix = f.suffix.lower()
        if suffix not in (".toml", ".csv"):
            raise ProblemError("jobs", str(f), "expected a job TOML or a hole CSV")
        if suffix == ".toml" and is_workcell_file(f):
            raise ProblemError("jobs", str(f), "is a workcell file, not a job")
        wc = workcell.resolve() if workcell is not None else None
        if wc is None and suffix == ".csv":
            beside = f.parent / DEFAULT_WORKCELL_NAME
            if not beside.exists():
                raise ProblemError("--workcell", None, f"a hole CSV needs a workcell (no {beside})", str(f))
            wc = beside
        name = f.stem
        if name in seen:
            if seen[name] == f:
                continue  # the same file named twice
            raise ProblemError("jobs", str(f), f"two jobs are named {name!r} (also {seen[name]}); rename one")
        seen[name] = f
        specs.append(JobSpec(name, str(f), None if wc is None else str(wc), mode, inputs_hash(f, wc, mode), variant))
    if not specs:
        raise ProblemError("jobs", [str(p) for p in paths], "no job TOML or hole CSV found")
    return specs


__all__ = ["JobSpec", "discover", "input_files", "inputs_hash", "is_workcell_file"]
