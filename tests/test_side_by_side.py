"""Calls side by side in a forked worker (coordplan/pipeline/side_by_side.py, issue 27): the same
answers as in this process, the fallbacks where no fork is possible or the worker dies, and HiGHS
solving in a worker forked after this process's HiGHS started its threads."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from coordplan.pipeline import side_by_side
from coordplan.pipeline.side_by_side import SideBySide, can_fork

needs_fork = pytest.mark.skipif(not can_fork(), reason="no worker may be forked here (no fork, a daemon, one core)")
#: A worker that answers in this long has not hung [s] (assumption: the MILPs below solve in
#: well under a second each; the hang this guards against never ends).
HANG_S = 120.0


def _isolated(script: str, keep_stderr: bool = True) -> str:
    """Run ``script`` in a fresh Python in its own session, killing the session (its forked
    worker too) when it has not ended in HANG_S; its standard output (``keep_stderr``: False
    sends its stderr to /dev/null, for a script that writes much there)."""
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE if keep_stderr else subprocess.DEVNULL, text=True,
                            start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=HANG_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"the script did not end in {HANG_S:g} s (a forked worker hung)")
    assert proc.returncode == 0, (stderr or "")[-3000:]
    return stdout


def _work(seed: int, n: int) -> tuple[int, float]:
    """A pure function of its arguments (numpy), with the process it ran in."""
    rng = np.random.default_rng(seed)
    return os.getpid(), float(np.linalg.norm(rng.standard_normal((n, n)) @ rng.standard_normal(n)))


@needs_fork
def test_forked_calls_answer_as_here() -> None:
    batches = [[(s, 20), (s + 100, 30)] for s in range(4)]
    here = [[_work(*a)[1] for a in b] for b in batches]
    with SideBySide(_work, 2) as side:
        got = [side.map(b) for b in batches]
    assert [[v for _p, v in b] for b in got] == here  # the same floats, bit for bit
    assert all(b[0][0] == os.getpid() and b[1][0] != os.getpid() for b in got)  # the second in the worker
    assert side.forked_calls == len(batches)


def test_one_worker_or_a_batch_of_one_stays_here() -> None:
    with SideBySide(_work, 1) as one:
        assert [p for p, _v in one.map([(1, 5), (2, 5)])] == [os.getpid()] * 2
    with SideBySide(_work, 2) as side:
        assert side.map([(1, 5)])[0][0] == os.getpid() and side.pool is None  # nothing forked for one call


def _in_daemon(q: multiprocessing.Queue) -> None:
    with SideBySide(_work, 2) as side:
        q.put((side.fork, [v for _p, v in side.map([(1, 8), (2, 8)])]))


@needs_fork
def test_a_daemonic_process_runs_the_batch_on_threads() -> None:
    """A Dask nanny's worker is daemonic and may not have children: no fork, the same answers."""
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_in_daemon, args=(q,), daemon=True)
    p.start()
    forked, values = q.get(timeout=HANG_S)
    p.join(timeout=HANG_S)
    assert forked is False
    assert values == [_work(1, 8)[1], _work(2, 8)[1]]


_PARENT = os.getpid()


def _dies_away(seed: int) -> int:
    """Kills the worker it runs in (as the out-of-memory killer would); here, answers."""
    if os.getpid() != _PARENT:
        os._exit(3)
    return seed * 2


@needs_fork
def test_a_dead_worker_is_replaced_by_this_process() -> None:
    with SideBySide(_dies_away, 2) as side:
        assert side.map([(1,), (2,)]) == [2, 4]
        assert side.fork is False and side.forked_calls == 0
        assert side.map([(3,), (4,)]) == [6, 8]  # on threads from then on


@needs_fork
def test_highs_solves_in_a_worker_forked_after_its_threads_started() -> None:
    """HiGHS starts a thread scheduler at its first solve; a worker forked after it has the
    scheduler without its threads, and a branch-and-bound there spun forever until the worker
    made its own (measured: this script without ``_after_fork`` never ended)."""
    script = textwrap.dedent("""
        import numpy as np, cvxpy as cp
        from coordplan.pipeline.side_by_side import SideBySide

        def solve(seed):
            rng = np.random.default_rng(seed)
            x = cp.Variable(60, boolean=True)
            p = cp.Problem(cp.Maximize(rng.integers(1, 50, 60) @ x), [rng.integers(1, 30, (6, 60)) @ x <= 200])
            p.solve(solver=cp.HIGHS, time_limit=30)
            return round(float(p.value), 6)

        here = [solve(s) for s in range(5)]
        with SideBySide(solve, 2) as side:
            away = [v for k in (1, 3) for v in side.map([(k,), (k + 1,)])]
            assert side.forked_calls == 2, side.forked_calls
        assert away == here[1:], (away, here)
        print("ok")
    """)
    assert _isolated(script).strip().endswith("ok")


@needs_fork
def test_a_worker_forked_while_another_thread_writes_to_stderr_ends() -> None:
    """The standard streams' locks cross the fork held by whichever thread held them (the command
    line's progress line writes to stderr from its own thread): the worker's flush at exit waited
    on such a lock forever (a review's reproducer, stop 46). 60 forks under a thread writing
    without pause all end."""
    out = _isolated("""
        import sys, threading
        from coordplan.pipeline.side_by_side import SideBySide
        stop = False
        def writer():
            while not stop:
                sys.stderr.write("\\r spinner " * 50)
        threading.Thread(target=writer, daemon=True).start()
        def f(x):
            return x * 2
        for k in range(60):
            with SideBySide(f, 2) as side:
                assert side.map([(k,), (k + 1,)]) == [2 * k, 2 * k + 2]
                assert side.forked_calls == 1
        stop = True
        print("ok", file=sys.__stdout__)
    """, keep_stderr=False)
    assert out.strip().endswith("ok")


@needs_fork
def test_the_worker_dies_with_its_parent() -> None:
    """A parent that ends without closing (``os._exit`` outside the search, a kill) takes its
    worker with it: no worker is left waiting for a call, holding the parent's output open (this
    test's read of the script's output would not end)."""
    out = _isolated("""
        import os, sys
        from coordplan.pipeline.side_by_side import SideBySide
        def f(x):
            return os.getpid()
        side = SideBySide(f, 2)
        print(side.map([(0,), (0,)])[1], flush=True)
        os._exit(0)
    """)
    worker = int(out.split()[-1])

    def alive(pid: int) -> bool:  # (a zombie is dead: where nobody reaps orphans, it stays one)
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False
        except OSError:
            return True

    for _ in range(100):  # the kernel's signal is prompt; allow it a moment
        if not alive(worker):
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"worker {worker} outlived its parent")


_PARENT_PID = os.getpid()


class _Unpicklable(Exception):
    """An error whose pickled form cannot be read back (it needs two arguments)."""

    def __init__(self, a: str, b: str) -> None:
        super().__init__(f"{a}: {b}")


def _raises(kind: str) -> str:
    """The same error wherever it runs (``fine``: none; where it ran)."""
    from coordplan.errors import InfeasibleError, SolverError, ValidationError

    if kind == "solver":  # (pickles as itself: it keeps its own arguments)
        raise SolverError("Ruckig", "stand-in failure", {"segment": 7})
    if kind == "value":
        raise ValueError("bad value")
    if kind == "unpicklable":
        raise _Unpicklable("field", "reason")
    if kind == "infeasible":
        raise InfeasibleError("hole H1: stand-in", culprits=["H1"], constraint="reach")
    if kind == "validation":  # (pickles, but its message comes back garbled)
        raise ValidationError(["hole H1: too close", "hole H2: too close"])
    return "here" if os.getpid() == _PARENT_PID else "away"


@needs_fork
@pytest.mark.parametrize("kind", ["value", "unpicklable", "infeasible", "validation", "solver"])
def test_an_error_in_the_worker_reaches_the_caller_as_itself(kind: str) -> None:
    """An error the worker's call raises is raised to the caller with its type, fields and message
    (one that does not pickle as itself: by the call made again here), and the worker is kept."""
    from coordplan.errors import InfeasibleError, SolverError, ValidationError

    want = {"value": ValueError, "unpicklable": _Unpicklable, "infeasible": InfeasibleError,
            "validation": ValidationError, "solver": SolverError}[kind]
    with pytest.raises(want) as here:
        _raises(kind)
    with SideBySide(_raises, 2) as side:
        with pytest.raises(want) as got:
            side.map([("fine",), (kind,)])
        assert str(got.value) == str(here.value)
        if isinstance(got.value, InfeasibleError):
            assert got.value.culprits == ["H1"] and got.value.constraint == "reach"
        if isinstance(got.value, SolverError):
            assert got.value.solver == "Ruckig" and got.value.details == {"segment": 7}
            assert side_by_side._pickles_as_itself(got.value)  # (it came back, not made again here)
        assert side.fork and side.map([("fine",), ("fine",)]) == ["here", "away"] and side.forked_calls == 1


def _unpicklable_away(x: str) -> object:
    """A value that does not pickle (a lock), wherever it is made; the pid of where it was."""
    import threading

    return (threading.Lock(), os.getpid()) if x == "away" else x


@needs_fork
def test_a_value_that_does_not_pickle_is_made_again_here() -> None:
    """A worker's value that does not pickle (a future piece kind, a move without its inputs)
    failed the pool's send and left the plan with a pickling error: it is now found in the worker,
    and the call is made here, with the same answer."""
    with SideBySide(_unpicklable_away, 2) as side:
        here, (lock, pid) = side.map([("here",), ("away",)])
        assert here == "here" and pid == os.getpid() and side.forked_calls == 0
        assert side.fork and side.map([("here",), ("fine",)]) == ["here", "fine"] and side.forked_calls == 1
    assert hasattr(lock, "acquire")


@needs_fork
def test_an_aborted_close_ends_while_the_worker_sends_a_long_result() -> None:
    """A worker killed while it sends a result longer than a pipe's buffer left the pool's reader
    waiting for the rest, and the close waiting for the reader (a review's reproducer, stop 46)."""
    out = _isolated("""
        import os, sys, tempfile, time
        from coordplan.pipeline.side_by_side import SideBySide
        flag = os.path.join(tempfile.mkdtemp(), "sending")
        def f(x, delay):
            if x == "here":
                while not os.path.exists(flag):
                    time.sleep(0.001)
                time.sleep(delay)
                raise RuntimeError("the parent's call fails while the worker sends")
            big = b"x" * (100 << 20)
            open(flag, "w").close()
            return big
        for delay in (0.05, 0.15, 0.3):
            side = SideBySide(f, 2)
            try:
                side.map([("here", delay), ("away", delay)])
            except RuntimeError:
                side.close(abort=True)
            os.unlink(flag)
        print("ok")
    """)
    assert out.strip().endswith("ok")


@needs_fork
def test_a_worker_killed_while_it_sends_a_long_result_has_the_call_made_here() -> None:
    """A worker killed by anyone (the out-of-memory killer, a user) in the middle of sending a
    result left the pool's reader waiting for the rest forever, the parent still holding the pipe's
    write end (a review's reproducer, stop 48; the abort path's fix did not reach it): now the pool
    breaks and the call is made here, with the same answer. The worker sends half of its result's
    bytes and then kills itself (its connection's ``_send`` wrapped before the fork), so the kill
    lands mid-message every time."""
    out = _isolated("""
        import os, signal
        import multiprocessing.connection as mc
        from coordplan.pipeline.side_by_side import SideBySide
        N = 64 << 20
        parent = os.getpid()
        send = mc.Connection._send
        def half_then_die(self, buf, *a):
            if os.getpid() != parent and len(buf) > N // 2:
                send(self, memoryview(buf)[: len(buf) // 2], *a)
                os.kill(os.getpid(), signal.SIGKILL)
            return send(self, buf, *a)
        mc.Connection._send = half_then_die
        def f(x):
            return "here" if x == "here" else b"x" * N
        with SideBySide(f, 2) as side:
            here, away = side.map([("here",), ("away",)])
            assert here == "here" and away == b"x" * N and side.forked_calls == 0 and not side.fork
        print("ok")
    """)
    assert out.strip().endswith("ok")


def _here_and_away(tag: str) -> tuple[str, int]:
    return tag, os.getpid()


@needs_fork
def test_beside_runs_the_second_call_in_a_worker_and_keeps_the_first_here() -> None:
    from coordplan.pipeline.side_by_side import beside

    shared = np.arange(1_000_000.0)  # read by the worker from the fork, not pickled to it

    (a, pa), later = beside(lambda: _here_and_away("here"), lambda: (*_here_and_away("away"), float(shared.sum())))
    b, pb, total = later.get()
    assert (a, b, pa) == ("here", "away", os.getpid()) and pb != os.getpid()
    assert total == float(shared.sum())


@pytest.mark.parametrize("broken", [False, True])
def test_beside_without_a_fork_runs_both_here_the_first_first(broken: bool, monkeypatch) -> None:
    """No fork asked for, or a fork that fails: one call after the other here, never both at once."""
    from coordplan.pipeline import side_by_side
    from coordplan.pipeline.side_by_side import beside

    if broken:
        if not can_fork():
            pytest.skip("no worker may be forked here")

        def no_pool(*_a, **_k):
            raise OSError("no fork today")

        monkeypatch.setattr(side_by_side, "ProcessPoolExecutor", no_pool)
    calls: list[str] = []

    def call(name: str, value: int) -> int:
        calls.append(f"{name} in")
        time.sleep(0.05)
        calls.append(f"{name} out")
        return value

    first, later = beside(lambda: call("here", 1), lambda: call("away", 2), fork=broken)
    assert (first, later.get()) == (1, 2) and calls == ["here in", "here out", "away in", "away out"]


@pytest.mark.parametrize("fork", [True, False])
def test_beside_raises_the_first_calls_error_and_keeps_the_seconds_for_later(fork: bool) -> None:
    """The first call's error is raised by beside; the second's (as itself: its type, fields and
    message; one that does not pickle as itself, by the call made again here) only when its value is
    asked for, so that the caller's own checks may come first."""
    from coordplan.errors import InfeasibleError
    from coordplan.pipeline.side_by_side import beside

    if fork and not can_fork():
        pytest.skip("no worker may be forked here")

    def bad_here() -> None:
        raise ValueError("here")

    def bad_away() -> None:
        raise InfeasibleError("hole H2: away", culprits=["H2"], constraint="reach")

    def odd_away() -> None:
        raise _Unpicklable("field", "reason")

    with pytest.raises(ValueError, match="here"):
        beside(bad_here, bad_away, fork=fork)
    first, later = beside(lambda: 1, bad_away, fork=fork)
    assert first == 1
    with pytest.raises(InfeasibleError, match="hole H2: away") as got:
        later.get()
    assert got.value.culprits == ["H2"] and got.value.constraint == "reach"
    _first, later = beside(lambda: 1, odd_away, fork=fork)
    with pytest.raises(_Unpicklable):
        later.get()


@needs_fork
def test_beside_kills_the_worker_when_the_first_call_fails() -> None:
    """The first call's error is raised at once, the worker (still in its call) killed, not waited for."""
    from coordplan.pipeline.side_by_side import beside

    def bad_here() -> None:
        time.sleep(0.2)
        raise ValueError("here")

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="here"):
        beside(bad_here, lambda: time.sleep(HANG_S))
    assert time.perf_counter() - t0 < HANG_S / 4
    assert not multiprocessing.active_children()


@pytest.mark.parametrize("fork", [True, False])
def test_a_second_calls_error_that_comes_back_garbled_is_made_again_here(fork: bool) -> None:
    """A ValidationError pickles, but not as itself (its message is rebuilt from its violations):
    from a worker it is made again here, with its own message; without a fork, the call made once.
    (Where tblib's exception pickling is installed, as distributed installs it once imported, it
    does come back as itself, and is not made again.)"""
    from coordplan.errors import ValidationError
    from coordplan.pipeline.side_by_side import beside

    if fork and not can_fork():
        pytest.skip("no worker may be forked here")
    calls = []

    def bad_away() -> None:
        calls.append(os.getpid())
        raise ValidationError(["hole H1: too close", "hole H2: too close"])

    _first, later = beside(lambda: 1, bad_away, fork=fork)
    with pytest.raises(ValidationError) as got:
        later.get()
    assert str(got.value) == "plan invalid: hole H1: too close (and 1 more)"
    assert got.value.violations == ["hole H1: too close", "hole H2: too close"]
    # (the worker's call is not in this process's list; made here once at most)
    assert calls == [os.getpid()] if not fork else calls in ([], [os.getpid()])
