"""One job planned on a worker: the pipeline's ``make_plan`` then ``write_plan`` into a hidden temporary
folder, renamed into place, so that a plan folder is always whole (or absent).

A refusal (CoordplanError) is a row with outcome ``refused`` and its one line; any other exception
is a ``crashed`` row with its one-line error (the planner must not crash; the batch goes on).
"""

from __future__ import annotations

import enum
import os
import shutil
import socket
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from coordplan.plant.jobs import JobSpec


class Outcome(str, enum.Enum):
    """What became of a job (a batch row's ``status``; the stages' solver statuses are in each
    plan's diagnostics, coordplan.status.Status)."""

    PLANNED = "planned"
    """Planned, validated and written to its folder."""
    REFUSED = "refused"
    """The planner refused it, naming the hole, field or constraint (``error``)."""
    CRASHED = "crashed"
    """The planner raised an unexpected exception or its worker died every time (``error``)."""


def one_line(exc: BaseException) -> str:
    """An exception as one line: a CoordplanError's own, else its type and message."""
    from coordplan.errors import CoordplanError

    if isinstance(exc, CoordplanError):
        return exc.one_line()
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def replace_dir(tmp: Path, final: Path) -> None:
    """Move the folder ``tmp`` to ``final``, replacing a folder there (the old one is renamed aside
    first and removed after, so ``final`` is never half-written)."""
    if final.exists():
        remove_dir(final)
    os.replace(tmp, final)


def remove_dir(path: Path) -> None:
    """Remove a folder: renamed aside first (gone from its place at once), then deleted."""
    old = path.with_name(f".{path.name}.old-{uuid.uuid4().hex[:8]}")
    os.replace(path, old)
    shutil.rmtree(old, ignore_errors=True)


def base_row(spec: JobSpec) -> dict[str, Any]:
    """The row's identifying columns (the rest filled by :func:`run_job`)."""
    return {"key": spec.key, "variant": spec.variant, "job": spec.name, "mode": spec.mode, "source": spec.path,
            "workcell": spec.workcell or "", "inputs_hash": spec.inputs_hash}


def run_job(spec: JobSpec, out_dir: str, threads: int = 1) -> dict[str, Any]:
    """Plan one job and write its plan folder; returns its results row (never raises for a job's
    own fault).

    Args:
        spec: The job.
        out_dir: The batch's output folder (the plan goes to ``out_dir/spec.plan_dir``).
        threads: Threads of the job's plan (PlanSettings.threads; BatchSettings.job_threads).
    """
    from coordplan.errors import CoordplanError
    from coordplan.pipeline import PlanSettings, make_plan
    from coordplan.planfile import write_plan
    from coordplan.problem import load_job
    from coordplan.timing.settings import Mode, TimingSettings

    row = base_row(spec)
    row.update(status=Outcome.CRASHED.value, error="", holes=None, makespan_s=None, robot_idle_s=None,
               lower_bound_s=None, supports=None, plan_path="", worker=f"{socket.gethostname()}:{os.getpid()}")
    t0 = time.perf_counter()
    final = Path(out_dir) / spec.plan_dir
    try:
        # The pipeline itself, as coordplan.api.plan calls it (the API is a layer above this package).
        problem = load_job(spec.path, spec.workcell)
        bundle = make_plan(problem, PlanSettings(timing=TimingSettings(mode=Mode(spec.mode)), threads=threads))
        m = bundle.plan
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = final.with_name(f".{final.name}.tmp-{uuid.uuid4().hex[:8]}")
        try:
            write_plan(tmp, m, {"total_s": time.perf_counter() - t0}, packed=bundle.packed)
            replace_dir(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        lb = m.diagnostics.lower_bound_s
        row.update(status=Outcome.PLANNED.value, holes=len(m.holes), makespan_s=m.makespan_s,
                   robot_idle_s=m.robot_idle_s or 0.0, lower_bound_s=0.0 if lb is None else lb,
                   supports=len(m.supports), plan_path=f"{spec.plan_dir}/plan.json")
    except CoordplanError as exc:
        row.update(status=Outcome.REFUSED.value, error=one_line(exc))
    except Exception as exc:  # the planner must not crash; if it does, record it and go on
        row.update(status=Outcome.CRASHED.value, error=one_line(exc))
    if row["status"] != Outcome.PLANNED.value and final.exists():
        remove_dir(final)  # a plan of the job's earlier inputs must not stand beside this row
    row["wall_time_s"] = time.perf_counter() - t0
    row["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    return row


__all__ = ["Outcome", "base_row", "one_line", "remove_dir", "replace_dir", "run_job"]
