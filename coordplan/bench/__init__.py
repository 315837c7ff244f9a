"""Benchmark harness: cases, runner (local or Dask executors), resumable CSV, Markdown summary."""

from coordplan.bench.cases import Case, default_cases, scaling_cases, sweep_cases
from coordplan.bench.runner import Task, dask_executor, execute, local_executor, plan_tasks, read_rows, run_task
from coordplan.bench.summary import summarise

__all__ = ["Case", "Task", "dask_executor", "default_cases", "execute", "local_executor", "plan_tasks",
           "read_rows", "run_task", "scaling_cases", "summarise", "sweep_cases"]
