"""Plan many jobs on dask.distributed: a LocalCluster of worker processes by default, or an existing
scheduler's address (a real cluster; the same code path).

Nothing lost, nothing twice: the results table holds one row per job key; a job is submitted only
when it has no finished row whose inputs hash matches (coordplan.plant.jobs) and whose plan is
there. A worker that dies mid-job has its task rescheduled by the Dask scheduler (up to its
``allowed-failures``), a task that raises is retried (``retries``), and each future's result is
put in the table once, by its key. Each finished job is written to the table at once (atomically),
so Ctrl-C leaves a consistent table of what finished.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coordplan.plant.jobs import JobSpec
from coordplan.plant.table import ResultsTable, log_line
from coordplan.plant.task import Outcome, base_row, one_line, run_job


@dataclass(frozen=True)
class BatchSettings:
    """How the batch runs.

    Attributes:
        workers: Worker processes of the local cluster (assumption: one per core of this 2-core
            machine); ignored with ``scheduler``.
        scheduler: Address of a running Dask scheduler (``tcp://host:8786``); None: a LocalCluster.
        retries: Dask retries of a task that raised on its worker [-] (assumption: two, for a
            transient fault such as a full disk; a planner's refusal is a result, not raised).
        allowed_failures: Times the local scheduler reschedules a task whose worker died under it
            before giving up with KilledWorker [-] (Dask's default, 3; a remote scheduler uses its own
            ``distributed.scheduler.allowed-failures``).
        memory_limit: Memory limit of each local worker (Dask's syntax, "auto": the machine's memory
            shared among the workers).
        job_threads: Threads each job's plan uses (PlanSettings.threads) [-]: 1 (default), since
            the batch runs one job per worker process and per core, and a job's second thread
            would take the core of another worker (docs/batch.md). The plans do not depend on it.
    """

    workers: int = 2
    scheduler: str | None = None
    retries: int = 2
    allowed_failures: int = 3
    memory_limit: str = "auto"
    job_threads: int = 1


@dataclass(frozen=True)
class BatchResult:
    """The outcome of a batch run.

    Attributes:
        out_dir: The output folder.
        rows: The rows of this batch's jobs (planned now or kept), in the jobs' order.
        ran: Keys planned in this run.
        kept: Keys whose finished result was kept (inputs unchanged).
        wall_time_s: Wall time of the run [s], cluster start included.
        cluster_start_s: Time to start (or connect to) the cluster and warm its workers [s].
    """

    out_dir: Path
    rows: tuple[dict[str, Any], ...]
    ran: tuple[str, ...]
    kept: tuple[str, ...]
    wall_time_s: float
    cluster_start_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def count(self, outcome: Outcome) -> int:
        """Rows with that outcome."""
        return sum(1 for r in self.rows if r["status"] == outcome.value)

    @property
    def all_planned(self) -> bool:
        """Every job planned."""
        return all(r["status"] == Outcome.PLANNED.value for r in self.rows)


def is_finished(row: dict[str, Any] | None, spec: JobSpec, out_dir: Path) -> bool:
    """Whether ``row`` is a finished result of ``spec`` as it is now: the same inputs hash, planned
    (with its plan file there) or refused. A crashed job is planned again."""
    if row is None or row.get("inputs_hash") != spec.inputs_hash:
        return False
    if row["status"] == Outcome.REFUSED.value:
        return True
    return row["status"] == Outcome.PLANNED.value and bool(row.get("plan_path")) and (
        out_dir / str(row["plan_path"])).exists()


def warm_up() -> str:
    """Import the planner in a worker (before the clock of the first job starts): its modules
    themselves, since coordplan.pipeline loads them on first use."""
    import coordplan.pipeline.assemble  # noqa: F401
    import coordplan.planfile  # noqa: F401

    return "ok"


@contextmanager
def dask_client(settings: BatchSettings) -> Iterator[Any]:
    """A dask.distributed Client: to ``settings.scheduler``, or to a new LocalCluster of
    ``settings.workers`` single-threaded worker processes (closed at the end)."""
    import dask
    from dask.distributed import Client, LocalCluster

    if settings.scheduler:
        client = Client(settings.scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    with dask.config.set({"distributed.scheduler.allowed-failures": settings.allowed_failures}):
        cluster = LocalCluster(n_workers=settings.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, memory_limit=settings.memory_limit)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def crashed_row(spec: JobSpec, exc: BaseException) -> dict[str, Any]:
    """The row of a job whose task failed on the cluster (its worker died every time, or it raised
    past its retries)."""
    from datetime import UTC, datetime

    row = base_row(spec)
    row.update(status=Outcome.CRASHED.value, error=one_line(exc), wall_time_s=None, plan_path="", worker="",
               finished_at=datetime.now(UTC).isoformat(timespec="seconds"))
    return row


def run_on(client: Any, specs: list[JobSpec], out_dir: Path, table: ResultsTable, settings: BatchSettings,
           on_row: Callable[[dict[str, Any], int, int], None]) -> None:
    """Submit ``specs`` to ``client`` and put each result in ``table`` as it finishes.

    Raises:
        KeyboardInterrupt: passed on after cancelling the tasks not yet finished (the table
            already holds every finished job).
    """
    from dask.distributed import as_completed

    tag = uuid.uuid4().hex[:8]
    futures = {}
    for s in specs:
        fut = client.submit(run_job, s, str(out_dir), settings.job_threads, key=f"coordplan-batch-{tag}-{s.key}", pure=False,
                            retries=settings.retries)
        futures[fut.key] = (fut, s)
    done = 0
    try:
        for fut in as_completed([f for f, _ in futures.values()]):
            spec = futures[fut.key][1]
            try:
                row = fut.result()
            except Exception as exc:  # KilledWorker (the worker died allowed-failures times), or raised
                row = crashed_row(spec, exc)
            table.put(row)
            done += 1
            on_row(row, done, len(specs))
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise


def run_batch(specs: list[JobSpec], out_dir: str | Path, settings: BatchSettings = BatchSettings(),
              on_row: Callable[[dict[str, Any], int, int], None] | None = None,
              client: Any = None) -> BatchResult:
    """Plan every job of ``specs`` not finished in ``out_dir`` and write the results table.

    Args:
        specs: The jobs (coordplan.plant.jobs.discover).
        out_dir: Output folder: plans/, results.parquet, results.csv, batch.log.
        settings: Workers, scheduler, retries.
        on_row: Called with each finished row, the count finished and the count submitted.
        client: A dask.distributed Client to use instead of starting one (kept open).

    Returns:
        The rows of ``specs`` (old and new), which were planned now and which were kept.
    """
    t0 = time.perf_counter()
    out = Path(out_dir).resolve()  # the workers write there: not relative to their own folder
    out.mkdir(parents=True, exist_ok=True)
    table = ResultsTable(out)
    keys = [s.key for s in specs]
    if len(set(keys)) != len(keys):
        from coordplan.errors import ProblemError

        dup = next(k for k in keys if keys.count(k) > 1)
        raise ProblemError("jobs", dup, "two jobs have the same key (variant/job/mode)")
    todo = [s for s in specs if not is_finished(table.rows.get(s.key), s, out)]
    kept = tuple(s.key for s in specs if s not in todo)

    def report(row: dict[str, Any], done: int, total: int) -> None:
        log_line(out, row)
        if on_row is not None:
            on_row(row, done, total)

    start_s = 0.0
    if todo:
        if client is not None:
            run_on(client, todo, out, table, settings, report)
        else:
            with dask_client(settings) as c:
                c.run(warm_up)
                start_s = time.perf_counter() - t0
                run_on(c, todo, out, table, settings, report)
    elif not (out / "results.parquet").exists():
        table.write()
    rows = tuple(table.rows[k] for k in keys)
    return BatchResult(out, rows, tuple(s.key for s in todo), kept, time.perf_counter() - t0, start_s)


__all__ = ["BatchResult", "BatchSettings", "crashed_row", "dask_client", "is_finished", "run_batch", "run_on",
           "warm_up"]
