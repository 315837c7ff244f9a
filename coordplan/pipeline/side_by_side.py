"""Calls of one function side by side on the machine's cores: the first of each batch in this
process, the others in a forked worker process (issue 27).

The fixture-aware order search (pipeline/fixture_order.py) scores its orders two at a time. An
estimate is mostly Python (the placement, the joint model's data, the forward pass) and holds the
GIL, so two threads ran one after the other: on random_25_s1 the search took 6.18 s on one thread
and 6.20 s on two (stop 46, the search alone). A worker forked from this process has everything the
function reads (the job, the plan's times, the memo of what was computed so far) without pickling
it; only the calls' arguments and results cross, by pickle.

The worker is forked once, at the first batch, and lives until :meth:`SideBySide.close`. Each call
is a pure function of its arguments and what the process held at the fork, so where a call runs
does not change its answer; only the memo a worker fills stays in that worker. Where no fork is
possible (a platform without it, a daemonic process such as a Dask nanny's worker, which may not
have children) or the worker dies, the batch runs on threads in this process, as before.
"""

from __future__ import annotations

import itertools
import multiprocessing
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor
from typing import Any

#: The functions the forked workers call, by token (set before the fork, so a worker sees its own).
_REGISTRY: dict[int, Callable[..., Any]] = {}
_TOKENS = itertools.count()
_LOCK = threading.Lock()


def _after_fork() -> None:
    """In the worker, once: HiGHS's thread scheduler is made again. The parent's (HiGHS starts one
    at its first solve, with a worker thread per core) came across the fork without its threads,
    and a solve that waits on them spins forever (measured: the placement's MILP in a worker
    forked after the first plan). Its non-blocking shutdown drops this process's handle without
    waiting for threads that are not there; the next solve starts a new scheduler here."""
    import sys

    highspy = sys.modules.get("highspy")
    if highspy is not None and hasattr(highspy.Highs, "resetGlobalScheduler"):
        highspy.Highs.resetGlobalScheduler(False)


def _call(token: int, args: tuple[Any, ...]) -> Any:
    """In the worker: the registered function on ``args``."""
    return _REGISTRY[token](*args)


def can_fork() -> bool:
    """Whether this process may fork a worker (the start method exists and it is not daemonic)."""
    return "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon


class SideBySide:
    """``fn`` on batches of argument tuples, ``workers`` at a time (1: in this process alone).

    Use as a context manager, or call :meth:`close`. ``fork``: False keeps every call in this
    process (a batch on threads), as where no fork is possible.
    """

    def __init__(self, fn: Callable[..., Any], workers: int, fork: bool = True) -> None:
        self.fn, self.workers = fn, max(1, workers)
        self.fork = fork and self.workers > 1 and can_fork()
        self.pool: ProcessPoolExecutor | None = None
        with _LOCK:
            self.token = next(_TOKENS)
            _REGISTRY[self.token] = fn
        #: Calls answered by the forked worker [-] (diagnostics and tests).
        self.forked_calls = 0

    def __enter__(self) -> SideBySide:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the worker and forget the function."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None
        with _LOCK:
            _REGISTRY.pop(self.token, None)

    def _threads(self, batch: Sequence[tuple[Any, ...]]) -> list[Any]:
        with ThreadPoolExecutor(max_workers=min(len(batch), self.workers)) as pool:
            return list(pool.map(lambda a: self.fn(*a), batch))

    def map(self, batch: Sequence[tuple[Any, ...]]) -> list[Any]:
        """``fn(*args)`` for each tuple of ``batch``, in its order (the first here, the rest in the
        worker when forked; a batch of one, or no fork: threads here)."""
        if len(batch) <= 1 or self.workers <= 1:
            return [self.fn(*a) for a in batch]
        if not self.fork:
            return self._threads(batch)
        try:
            if self.pool is None:
                self.pool = ProcessPoolExecutor(max_workers=self.workers - 1,
                                                mp_context=multiprocessing.get_context("fork"),
                                                initializer=_after_fork)
            away = [self.pool.submit(_call, self.token, a) for a in batch[1:]]
        except (OSError, BrokenProcessPool, RuntimeError):
            self.fork = False
            return self._threads(batch)
        here = self.fn(*batch[0])
        out = [here]
        for k, fut in enumerate(away, start=1):
            try:
                out.append(fut.result())
                self.forked_calls += 1
            except BrokenProcessPool:  # the worker died (killed, out of memory): here instead
                self.fork = False
                out.append(self.fn(*batch[k]))
        return out


__all__ = ["SideBySide", "can_fork"]
