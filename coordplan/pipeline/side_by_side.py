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
does not change its answer; only the memo a worker fills stays in that worker (the parent repeats
what it needs of it: ~6 % more CPU on random_25_s1, so on a machine whose other core is busy the
worker costs a little and gains nothing). The batch runs on threads in this process, as before,
where no fork is possible: a platform without it, a daemonic process (a Dask nanny's worker may
not have children), a process allowed one core; and from the batch on where the worker died.

What the fork carries that the worker must not use (a review's findings, stop 46; each made
again in :func:`_after_fork`): HiGHS's thread scheduler without its threads (a branch-and-bound
spun forever on it: tested); the standard streams, whose locks another thread (the command line's
progress line) may have held at the fork, so that the worker's flush at exit would wait forever;
the terminal's Ctrl-C, which the parent answers (the worker would print a traceback). The worker
dies with its parent (Linux's parent-death signal, else a thread watching the parent). An error a
call raises there comes back as itself where it pickles as itself; where it does not (or comes
back with another message), the call is made again here, which raises it with its own type. So is
a call whose value does not pickle (the worker pickles it before the pool's send would fail).
A second review (helper-21) found: a close that killed the worker while it sent a long result
waited forever for the rest (the pool's reader now sees its pipe's end: this process closes its
copy of the pipe's write end once the worker is forked, so a worker killed by anyone while it
sends breaks the pool and the call is made here); the streams were made
afresh where the parent had none; and CP-SAT's own Ctrl-C handler, which swallowed Ctrl-C and
then left it at its default (schedule/joint.py now leaves Ctrl-C to the command line).
"""

from __future__ import annotations

import gc
import itertools
import logging
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor
from typing import Any

#: The functions the forked workers call, by token (set before the fork, so a worker sees its own).
_REGISTRY: dict[int, Callable[..., Any]] = {}
_TOKENS = itertools.count()
_LOCK = threading.Lock()
_log = logging.getLogger(__name__)
#: Linux's prctl option that sends the process a signal when its parent dies.
_PR_SET_PDEATHSIG = 1


class _CallAgain:
    """The worker's answer when its call raised an error that does not pickle as itself, or
    returned a value that does not pickle: call again here."""


class _Pickled:
    """A worker's value, pickled in the worker (so that one that does not pickle is known there,
    and answered with :class:`_CallAgain`, rather than failing the pool's send)."""

    def __init__(self, data: bytes) -> None:
        self.data = data


def _die_with_parent() -> None:
    """The worker ends when its parent does, however the parent ends (a kill, an ``os._exit``
    outside the search): otherwise it waits for a next call forever, holding the parent's output
    streams open for whoever reads them to their end."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            parent = multiprocessing.parent_process()
            if parent is not None and os.getppid() != parent.pid:  # it died before the signal was asked for
                os._exit(1)
            return
    except (OSError, AttributeError):
        pass
    parent = multiprocessing.parent_process()
    if parent is not None:
        def watch() -> None:
            parent.join()
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()


def _after_fork() -> None:
    """In the worker, once, before any call (the module docstring): HiGHS's thread scheduler
    dropped (its non-blocking shutdown lets go of the parent's without waiting for threads that are
    not here; the next solve starts its own), the standard streams opened afresh on the same file
    descriptors, Ctrl-C left to the parent, death with the parent."""
    highspy = sys.modules.get("highspy")
    if highspy is not None and hasattr(highspy.Highs, "resetGlobalScheduler"):
        highspy.Highs.resetGlobalScheduler(False)
    for name, fd in (("stdout", 1), ("stderr", 2)):
        old = getattr(sys, name)
        try:
            same = old is not None and old.fileno() == fd
        except (OSError, ValueError, AttributeError):  # (a stand-in without a descriptor)
            same = False
        if not same:  # the parent had no such stream (its descriptor may now be one of the pool's pipes)
            continue
        setattr(sys, name, open(fd, "w", closefd=False, buffering=1, encoding=old.encoding, errors=old.errors))
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()


def _pickles_as_itself(exc: BaseException) -> bool:
    """Whether ``exc`` comes back from a pickle with its own type and message."""
    try:
        copy = pickle.loads(pickle.dumps(exc))
    except Exception:
        return False
    return type(copy) is type(exc) and str(copy) == str(exc)


def _call(token: int, args: tuple[Any, ...]) -> Any:
    """In the worker: the registered function on ``args``, its value pickled here (an error that
    does not pickle as itself, or a value that does not pickle: the stand-in that has the parent
    call again)."""
    try:
        value = _REGISTRY[token](*args)
    except Exception as exc:
        if not _pickles_as_itself(exc):
            return _CallAgain()
        raise
    try:
        return _Pickled(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
    except Exception:  # (pickle raises TypeError, AttributeError, PicklingError, RecursionError...)
        return _CallAgain()


def _close_result_writer(pool: ProcessPoolExecutor) -> None:
    """Close this process's copy of the write end of ``pool``'s results pipe (the worker, forked,
    has its own; this process only reads). A worker killed while it sends a result longer than the
    pipe's buffer leaves the pool's reader waiting for the rest for as long as any write end is
    open: with this process's closed, the reader sees the pipe's end and the pool breaks, so the
    call is made here (``BrokenProcessPool``) instead of waiting forever (reviews' reproducers,
    stops 46 and 48: on a close that aborts, and on a worker killed while the parent waits)."""
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)  # (no public handle)
    if writer is not None:
        try:
            writer.close()
        except OSError:
            pass


def _cores() -> int:
    """The cores this process may run on [-]."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (no affinity on this platform)
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether this process may fork a worker: the start method exists, the process is not
    daemonic, and it may run on two cores or more (on one, a worker only adds its fork and the
    work its copy of the memo repeats)."""
    return ("fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon
            and _cores() >= 2)


class SideBySide:
    """``fn`` on batches of argument tuples, ``workers`` at a time (1: in this process alone).

    Use as a context manager, or call :meth:`close`. ``fork``: False keeps every call in this
    process (a batch on threads, or with ``fallback_here`` one call after the other), as where no
    fork is possible.
    """

    def __init__(self, fn: Callable[..., Any], workers: int, fork: bool = True, fallback_here: bool = False) -> None:
        self.fn, self.workers = fn, max(1, workers)
        #: Without a fork, a batch runs one call after the other here rather than on threads.
        self.fallback_here = fallback_here
        self.fork = fork and self.workers > 1 and can_fork()
        self.pool: ProcessPoolExecutor | None = None
        with _LOCK:
            self.token = next(_TOKENS)
            _REGISTRY[self.token] = fn
        #: Calls answered by the forked worker [-] (diagnostics and tests).
        self.forked_calls = 0

    def __enter__(self) -> SideBySide:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_exc: object) -> None:
        self.close(abort=exc_type is not None)

    def close(self, abort: bool = False) -> None:
        """Stop the worker and forget the function; ``abort`` (the caller leaves on an error or an
        interrupt): the worker is killed rather than waited for (its call may be a CP-SAT solve)."""
        if self.pool is not None:
            if abort:
                procs = list((getattr(self.pool, "_processes", None) or {}).values())  # (no public kill before 3.14)
                for proc in procs:
                    proc.kill()
                for proc in procs:
                    proc.join()
                _close_result_writer(self.pool)  # (done at the fork already; kept for a pool made otherwise)
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None
        with _LOCK:
            _REGISTRY.pop(self.token, None)

    def _give_up(self, why: str) -> None:
        """No more forked calls: the rest run on threads here, the same answers; said once (a
        warning, not silence: the calls take longer from here on)."""
        if self.fork:
            _log.warning("calls side by side: %s; the rest run %s in this process", why,
                         "one after the other" if self.fallback_here else "on threads")
        self.fork = False

    def _threads(self, batch: Sequence[tuple[Any, ...]]) -> list[Any]:
        if self.fallback_here:
            return [self.fn(*a) for a in batch]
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
            first = self.pool is None
            if first:  # (the worker is forked at the first submit)
                self.pool = ProcessPoolExecutor(max_workers=self.workers - 1,
                                                mp_context=multiprocessing.get_context("fork"), initializer=_after_fork)
                # Everything this process holds out of the collector's generations while it forks,
                # so that the worker's collections do not write to (so copy) every page it shares.
                gc.freeze()
            try:
                with warnings.catch_warnings():
                    # (Python 3.12+ warns of any fork in a process with threads; the worker makes
                    # again what it must not share, _after_fork)
                    warnings.simplefilter("ignore", DeprecationWarning)
                    assert self.pool is not None
                    away = [self.pool.submit(_call, self.token, a) for a in batch[1:]]
            finally:
                if first:
                    gc.unfreeze()
            if first:  # the worker is forked now: it holds the write end of its results' pipe
                _close_result_writer(self.pool)
        except (OSError, BrokenProcessPool, RuntimeError) as exc:
            self._give_up(f"no worker could be forked ({type(exc).__name__}: {exc})")
            return self._threads(batch)
        out = [self.fn(*batch[0])]
        for k, fut in enumerate(away, start=1):
            try:
                got = fut.result()
            except BrokenProcessPool:  # the worker died (killed, out of memory): here instead
                self._give_up("its worker died")
                got = self.fn(*batch[k])
            else:
                if isinstance(got, _CallAgain):
                    got = self.fn(*batch[k])  # raises the worker's error here, with its own type
                else:
                    got = pickle.loads(got.data)
                    self.forked_calls += 1
            out.append(got)
        return out


class Later:
    """What a call made beside another gave: :meth:`get` returns its value or raises its error, when
    the caller asks (so that the caller may first raise an error of its own: a plan's checks
    before its physics)."""

    def __init__(self, fn: Callable[[], Any], kind: str, value: Any = None) -> None:
        self._fn, self._kind, self._value = fn, kind, value

    def get(self) -> Any:
        """The call's value; its error raised (one that did not come back as itself: the call made
        again here, which raises it with its own type)."""
        if self._kind == "again":
            return self._fn()
        if self._kind == "error":
            raise self._value
        return self._value


def _outcome(fn: Callable[[], Any], away: bool) -> tuple[str, Any]:
    """``fn()`` as a value: ("value", its value), ("error", its error) where it ran here (``away``
    False) or the error pickles as itself, else ("again", None)."""
    try:
        return "value", fn()
    except Exception as exc:
        # (here there is nothing to pickle: called again, it would only run twice)
        return ("error", exc) if not away or _pickles_as_itself(exc) else ("again", None)


def beside(here: Callable[[], Any], away: Callable[[], Any], fork: bool = True) -> tuple[Any, Later]:
    """``(here(), Later(away()))``: ``away`` in a worker forked for it while ``here`` runs in this
    process (issue 27: two stages of a large plan that read nothing of each other's results).

    ``away`` reads what this process holds at the fork (it is a closure, registered before the
    fork: nothing of what it reads is pickled); its result comes back by pickle, so it is to be
    small. Without a fork (``fork`` False, none possible (:func:`can_fork`), or the fork failed) the
    two run one after the other here, ``here`` first. Either way an error ``here`` raises is raised
    here (the worker killed), and ``away``'s only by :meth:`Later.get`: the caller decides which
    error comes first.
    """
    parent = os.getpid()

    def call(k: int) -> Any:
        return here() if k == 0 else _outcome(away, os.getpid() != parent)

    with SideBySide(call, 2, fork=fork, fallback_here=True) as side:  # (it forks only where can_fork())
        first, (kind, value) = side.map([(0,), (1,)])
    return first, Later(away, kind, value)


__all__ = ["Later", "SideBySide", "beside", "can_fork"]
