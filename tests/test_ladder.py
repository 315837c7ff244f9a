"""Issue 28, items 2 and 5: the NS16's IK branches in closed form, the ladder graph's shortest path,
and ``check`` and ``plan`` refusing a hole with no configuration in the same line."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from coordplan.errors import InfeasibleError
from coordplan.kinematics.dh import fk_numpy
from coordplan.manipulator.branches import branch_solutions
from coordplan.manipulator.ladder import Rung, shortest_path
from coordplan.problem import load_problem, load_workcell

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: A closed-form branch recovers a configuration to this [rad] (round-off of atan2/acos).
BRANCH_TOL_RAD = 1e-6


@pytest.fixture(scope="module")
def robot():
    return load_workcell(PROBLEMS / "workcell_default.toml").robot


def test_closed_form_branches_recover_every_random_configuration(robot) -> None:
    rng = np.random.default_rng(28)
    lo, hi = np.array(robot.lower), np.array(robot.upper)
    counts = []
    for _ in range(40):
        q = rng.uniform(lo, hi)
        T = fk_numpy(robot.chain, q)
        sols = branch_solutions(robot.chain, T, lo, hi)
        assert any(np.abs(s - q).max() < BRANCH_TOL_RAD for s in sols), q
        for s in sols:  # every solution reaches the pose and keeps the limits
            assert np.abs(fk_numpy(robot.chain, s) - T).max() < 1e-6
            assert (s >= lo - 1e-12).all() and (s <= hi + 1e-12).all()
        counts.append(len(sols))
    # Up to 8 branches, times the +-2 pi twins of J4 and J6 (360 deg ranges each side).
    assert max(counts) <= 8 * 4 and max(counts) >= 8


def test_ladder_shortest_path_is_the_brute_force_optimum() -> None:
    rng = np.random.default_rng(5)
    v = np.array([3.0, 3.0, 3.0, 7.9, 6.5, 9.6])
    home = np.zeros(6)
    rungs = [Rung(i, rng.uniform(-2, 2, (int(rng.integers(1, 5)), 6)), 0, 0, 0, 0) for i in range(5)]
    limits = [1.5] * 4  # some edges beyond it: they cost the penalty

    def cost(picks: tuple[int, ...]) -> float:
        qs = [r.q[k] for r, k in zip(rungs, picks)]
        c = float((np.abs(qs[0] - home) / v).max())
        for a, b, lim in zip(qs, qs[1:], limits):
            c += float((np.abs(a - b) / v).max()) + (1e3 if np.abs(a - b).max() > lim else 0.0)
        return c + float((np.abs(qs[-1] - home) / v).max())

    best = min(itertools.product(*[range(len(r.q)) for r in rungs]), key=cost)
    picks, total, _ = shortest_path(rungs, home, v, limits)
    assert total == pytest.approx(cost(best), rel=1e-12)
    assert cost(tuple(picks)) == pytest.approx(total, rel=1e-12)


@pytest.fixture(scope="module")
def unreachable_job(tmp_path_factory):
    """The default cell with its base 400 mm higher: holes near the base are reached, the far edge
    is not (J2/J3 limits)."""
    d = tmp_path_factory.mktemp("high")
    text = (PROBLEMS / "workcell_default.toml").read_text()
    import re

    text = re.sub(r"base_position_mm = \[([-\d.]+), ([-\d.]+), ([-\d.]+)\]",
                  lambda m: f"base_position_mm = [{m[1]}, {m[2]}, {float(m[3]) + 400.0}]", text, count=1)
    (d / "wc.toml").write_text(text)
    holes = [("A1", 1250.0, 800.0), ("B7", 750.0, 1600.0), ("A2", 1150.0, 900.0)]
    (d / "job.toml").write_text('name = "high"\nworkcell = "wc.toml"\norder = "keep"\n\n' + "".join(
        f'[[holes]]\nid = "{i}"\nx_mm = {x}\ny_mm = {y}\n\n' for i, x, y in holes))
    return load_problem(d / "job.toml")


def test_check_and_plan_refuse_an_unreachable_hole_in_the_same_line(unreachable_job) -> None:
    from coordplan.pipeline import make_plan
    from coordplan.pipeline.screen import screen

    with pytest.raises(InfeasibleError) as by_check:
        screen(unreachable_job)
    with pytest.raises(InfeasibleError) as by_plan:
        make_plan(unreachable_job)
    line = by_check.value.one_line()
    # B7's IK branches all lie outside J2/J3's limits: no pose with the drill normal at all.
    assert line.startswith("hole B7: ") and ("drill cannot be normal" in line or "out of the robot's reach" in line)
    assert by_plan.value.one_line() == line


def _refusal_lines(pr) -> list[str]:
    """``check``'s (the screen's) and ``plan``'s refusal of ``pr``, each in its one line."""
    from coordplan.pipeline import make_plan
    from coordplan.pipeline.screen import screen

    lines = []
    for run in (screen, make_plan):
        with pytest.raises(InfeasibleError) as exc:
            run(pr)
        lines.append(exc.value.one_line())
    return lines


def _count_pose_solves(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts the pose solver's IPOPT solves (not the calls answered without one)."""
    from coordplan.manipulator.pose import PoseSolver

    calls = [0]
    init = PoseSolver.__init__

    class Counted:
        def __init__(self, f):
            self.f = f

        def __call__(self, *a, **k):
            calls[0] += 1
            return self.f(*a, **k)

        def stats(self):
            return self.f.stats()

    def counted_init(self, *a, **k):
        init(self, *a, **k)
        self.solver = Counted(self.solver)

    monkeypatch.setattr(PoseSolver, "__init__", counted_init)
    return calls


def test_a_refused_hole_is_searched_once(unreachable_job, monkeypatch: pytest.MonkeyPatch) -> None:
    """The ladder's refusal of an empty rung names the hole from the rung's own random-start search
    (its best effort), not from a second search of the same point: at most FALLBACK_STARTS pose
    solves at the approach point, plus the bottom point's of a clear approach pose."""
    from coordplan.manipulator.ik import WaypointIK
    from coordplan.manipulator.ladder import FALLBACK_STARTS, hole_refusals, ladder_rungs
    from coordplan.manipulator.path import path_floor
    from coordplan.manipulator.settings import PathSettings

    s = PathSettings()
    ik = WaypointIK(unreachable_job.workcell.robot, path_floor(unreachable_job, s), s.limit_margin)
    b7 = next(i for i, h in enumerate(unreachable_job.job.holes) if h.id == "B7")
    calls = _count_pose_solves(monkeypatch)
    with pytest.raises(InfeasibleError, match="hole B7: "):
        hole_refusals(unreachable_job, ladder_rungs(unreachable_job, ik, s, only={b7}), ik, s)
    assert 0 < calls[0] <= FALLBACK_STARTS + 1


def test_a_point_beyond_reach_is_refused_without_a_pose_solve(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A hole beyond the reach bound (coordplan/kinematics/dh.py) is refused as out of reach by
    check and plan alike, and neither runs a pose solve for it."""

    job = tmp_path / "far.toml"
    job.write_text(f'name = "far"\nworkcell = "{PROBLEMS / "workcell_default.toml"}"\n[sheet]\n'
                   'outline_mm = [[0.0, 0.0], [2700.0, 0.0], [2700.0, 2400.0], [0.0, 2400.0]]\n'
                   'height_mm = 1570.0\nthickness_mm = 1.6\n[[holes]]\nid = "FAR"\nx_mm = 2500.0\ny_mm = 2250.0\n')
    pr = load_problem(job)
    calls = _count_pose_solves(monkeypatch)
    lines = _refusal_lines(pr)
    assert lines[0] == lines[1] and lines[0].startswith("hole FAR: out of the robot's reach")
    assert calls[0] == 0


def test_check_keeps_the_planners_joint_margin(tmp_path: Path) -> None:
    """A hole whose only clear poses put J2 at its very limit (issue 28's moved-base benchmark,
    variant 1's r004: the base 135 mm lower): check used to accept it, since it solved without
    the planner's joint margin, and plan then refused it. Both now refuse it in the same line."""
    import tomllib

    import tomli_w

    from coordplan.manipulator.ik import IKTarget
    from coordplan.manipulator.path import path_floor
    from coordplan.manipulator.pose import PoseSolver
    from coordplan.manipulator.settings import PathSettings

    data = tomllib.loads((PROBLEMS / "workcell_default.toml").read_text())
    data["robot"]["base_position_mm"] = [1250.6, 543.6, 2765.1]
    cell = tmp_path / "cell.toml"
    cell.write_text(tomli_w.dumps(data))
    job = tmp_path / "job.toml"
    job.write_text(f'name = "j"\nworkcell = "{cell}"\n[[holes]]\nid = "R11"\nx_mm = 779.0\ny_mm = 761.1\n')
    pr = load_problem(job)
    s = PathSettings()
    lax = PoseSolver(pr.workcell.robot, path_floor(pr, s)).multistart(
        IKTarget(np.array([779.0, 761.1, 1575.0]), np.array([0.0, 0.0, -1.0]), 0.0), 40, 0, stop_after=1)
    upper = np.array(pr.workcell.robot.upper)
    assert lax and (lax[0].q > upper - s.limit_margin).any()  # within the margin of a limit: lax only
    lines = _refusal_lines(pr)
    assert lines[0] == lines[1] and lines[0].startswith("hole R11: ")


def test_an_empty_rung_is_refused_in_one_line_and_the_chained_start_goes_on() -> None:
    """A rung the screen left empty while its points have clear poses alone (a moved cell's hole
    whose approach and bottom lie on different branches) used to crash the shortest path (numpy's
    argmin of nothing); now ``choose`` refuses it naming the hole, and ``pick_start`` keeps the
    chained starts."""
    import plans

    from coordplan.manipulator.ladder import choose, pick_start
    from coordplan.manipulator.path import path_floor
    from coordplan.manipulator.seed import Seed
    from coordplan.manipulator.settings import PathSettings
    from coordplan.manipulator.waypoints import build_waypoints

    problem = plans.problem("paper_sparse")
    s = PathSettings()
    from coordplan.manipulator.ik import WaypointIK

    ik = WaypointIK(problem.workcell.robot, path_floor(problem, s), s.limit_margin)
    wps = build_waypoints(problem, s.waypoints)
    n = len(problem.job.holes)
    rungs = [Rung(i, np.zeros((1 if i != 2 else 0, 6)), 0, 0, 0, 0) for i in range(n)]
    with pytest.raises(InfeasibleError) as exc:
        choose(problem, wps, ik, s, rungs=lambda: rungs)  # type: ignore[arg-type]
    assert exc.value.one_line().startswith(f"hole {problem.job.holes[2].id}: ")
    assert exc.value.details["empty_rung"] == problem.job.holes[2].id
    good, bad = (Seed(np.zeros((wps.count, 6)), m, f, 0.0) for m, f in (("ok", ()), ("next", (3,))))
    first, rest = pick_start(problem, wps, ik, s, iter([good, bad]), rungs=lambda: rungs)  # type: ignore[arg-type]
    assert first is good and [x.method for x in rest] == ["next"]
    first, rest = pick_start(problem, wps, ik, s, iter([bad, good]), rungs=lambda: rungs)  # type: ignore[arg-type]
    assert first is bad and next(rest) is good
