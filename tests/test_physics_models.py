"""The arm's compliance against finite differences of a spring chain; the thrust model against its
formula worked by hand; the cup's hold; a plan's holes evaluated and refused (issue 31)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import tolerances as TOL

from coordplan.errors import InfeasibleError
from coordplan.kinematics.casadi_fk import tool_pose
from coordplan.physics.compliance import arm_give, compliance_matrix
from coordplan.physics.cup import cup_area, cup_hold
from coordplan.physics.evaluate import evaluate_plan, physics_block, refusal
from coordplan.physics.thrust import drilling_thrust
from coordplan.problem.physics import Cup, Drill, EdgeSupport, Material, PhysicsSettings, Tolerances

STIFF = np.array([4.0e8, 5.0e8, 3.0e8, 5.0e7, 4.0e7, 2.5e7])  # N mm/rad


def test_one_spring_lever_closed_form() -> None:
    # One joint of stiffness k with a lever L: a force F across the lever moves its end F L^2 / k.
    L, k, F = 800.0, 2.0e8, 100.0
    J = np.zeros((6, 1))
    J[1, 0], J[5, 0] = L, 1.0  # a joint about z at the origin, the end on the x axis
    C = compliance_matrix(J, np.array([k]))
    dx = C @ np.array([0.0, F, 0.0, 0.0, 0.0, 0.0])
    assert dx[1] == pytest.approx(F * L**2 / k, rel=1e-12)
    assert dx[5] == pytest.approx(F * L / k, rel=1e-12)


def _equilibrium(chain, q0: np.ndarray, force: np.ndarray) -> np.ndarray:
    """The spring chain's deflected configuration under a TCP force [N]: K dq = J(q)^T f solved by
    fixed-point iteration, J by central differences of the CasADi forward kinematics (not
    Pinocchio's)."""
    def jac(q: np.ndarray) -> np.ndarray:
        h = TOL.FD_STEP_RAD
        cols = []
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            cols.append((tool_pose(chain, q + e)[0] - tool_pose(chain, q - e)[0]) / (2 * h))
        return np.column_stack(cols)

    dq = np.zeros(6)
    for _ in range(20):
        dq_new = (jac(q0 + dq).T @ force) / STIFF
        if np.max(np.abs(dq_new - dq)) < 1e-15:
            break
        dq = dq_new
    return q0 + dq


def test_compliance_against_finite_differences_of_a_spring_chain(workcell) -> None:
    chain = workcell.robot.chain
    q0 = np.array(workcell.robot.home)
    thrust = 100.0
    give = arm_give(chain, q0, tuple(STIFF), thrust)
    axis = tool_pose(chain, q0)[1][:, 2]
    q1 = _equilibrium(chain, q0, -thrust * axis)
    moved = tool_pose(chain, q1)[0] - tool_pose(chain, q0)[0]
    assert np.linalg.norm(moved) > 0.05  # a real give (~0.1-1 mm), not round-off
    assert np.linalg.norm(np.array(give.displacement) - moved) < TOL.COMPLIANCE_FD_REL * np.linalg.norm(moved)
    tilt = math.acos(min(1.0, float(tool_pose(chain, q1)[1][:, 2] @ axis)))
    assert give.tilt == pytest.approx(tilt, rel=1e-2, abs=1e-7)  # acos resolves ~1e-8 rad


def test_thrust_from_the_cutting_model_by_hand() -> None:
    m, d = Material(), Drill()
    t = drilling_thrust(d, m, 4.8, 5.0)
    fn = 5.0 / 100.0                      # 5 mm/s at 6000 rpm: 0.05 mm/rev
    h = 0.5 * fn * math.sin(math.radians(59.0))
    kc = 700.0 * h**-0.25
    assert t.feed_per_rev == pytest.approx(fn)
    assert t.force == pytest.approx(0.5 * kc * 2.4 * fn * math.sin(math.radians(59.0)), rel=1e-12)
    assert 50.0 < t.force < 150.0         # the order of measured thrusts of 5 mm drills in aluminium
    assert drilling_thrust(d, m, 4.8, 10.0).force > t.force  # more feed, more thrust
    given = drilling_thrust(d, m, 4.8, 5.0, given=40.0)
    assert given.force == 40.0 and given.source == "workcell"


def test_cup_hold() -> None:
    cup = Cup(vacuum=0.06, safety_factor=2.0)
    assert cup_area(100.0) == pytest.approx(4330.127, rel=1e-6)
    holding = cup_area(100.0) * 0.06 / 2.0
    pushed = cup_hold(cup, 100.0, 0, reaction=50.0)
    assert pushed.holds and math.isinf(pushed.margin)   # pushed up onto the sheet: nothing to hold
    pulled = cup_hold(cup, 100.0, 1, reaction=-2.0 * holding)
    assert not pulled.holds and pulled.margin == pytest.approx(0.5)
    assert cup_hold(cup, 100.0, 2, reaction=-0.9 * holding).holds


def _fake_plan(workcell, holes, supports):
    """The parts of a plan the evaluation reads: holes, supports, the tool feed, the samples."""
    q = np.array(workcell.robot.home)
    return SimpleNamespace(
        holes=[SimpleNamespace(id=h, position=[x, y, 1570.0], drill_start_s=t0, drill_end_s=t0 + 3.0)
               for h, x, y, t0 in holes],
        supports=[SimpleNamespace(index=i, head_position=[x, y, 1568.4], head_yaw_rad=0.0, engaged_s=a, released_s=b)
                  for i, x, y, a, b in supports],
        process=SimpleNamespace(tool_feed_mm_s=5.0),
        samples=lambda: {"t": np.array([0.0, 100.0]), "q": np.vstack([q, q])})


@pytest.fixture(scope="module")
def problem(workcell):
    from coordplan.problem.job import Hole, Job, Problem

    job = Job(name="physics", holes=(Hole("A", 1000.0, 1000.0), Hole("B", 1400.0, 1300.0)))
    return Problem(workcell=workcell, job=job, source="test")


def test_a_plans_holes_are_evaluated_and_a_tight_tolerance_refuses_by_name(problem) -> None:
    import dataclasses

    plan = _fake_plan(problem.workcell, [("A", 1000.0, 1000.0, 10.0), ("B", 1400.0, 1300.0, 20.0)],
                      [(0, 1050.0, 1000.0, 0.0, 15.0), (1, 1400.0, 1360.0, 16.0, 40.0)])
    res = evaluate_plan(problem, plan)
    a, b = res.holes
    assert [c.support for c in a.cups] == [0] and [c.support for c in b.cups] == [1]  # engaged then
    assert 0.0 < a.deflection < 2.0 and a.sag != 0.0 and a.arm.axial > 0.0
    assert res.support_sets == 2 and res.status.ok
    block = physics_block(res)
    assert block.worst.sheet_deflection_hole in ("A", "B") and len(block.holes) == 2
    tight = dataclasses.replace(problem.workcell.physics, tolerances=Tolerances(sheet_deflection=1e-3))
    wc = dataclasses.replace(problem.workcell, physics=tight)
    bad = refusal(evaluate_plan(dataclasses.replace(problem, workcell=wc), plan))
    assert bad is not None and bad.culprits == ["A", "B"]
    assert "hole A" in bad.one_line() and "physics.tolerances.sheet_deflection_mm" in bad.one_line()


def test_a_head_released_a_nanosecond_before_the_stroke_ends_still_holds_it(problem) -> None:
    """The plan's times are each rounded to 1e-9 s from their own sums: a head released as its
    stroke ends can read 1 ns before it (a 4-hole random job's R4 then read 9.86 mm, the sheet on
    its edge alone, and was refused). A head released a millisecond early does not hold it."""
    from coordplan.physics.evaluate import ENGAGED_SLACK_S, engaged_patches

    plan = _fake_plan(problem.workcell, [("A", 1000.0, 1000.0, 10.0)], [(0, 1050.0, 1000.0, 0.0, 13.0 - 1e-9)])
    assert [p.support for p in engaged_patches(plan, plan.holes[0], 40.0)] == [0]
    late = _fake_plan(problem.workcell, [("A", 1000.0, 1000.0, 10.0)], [(0, 1050.0, 1000.0, 10.0 + 1e-9, 13.0)])
    assert [p.support for p in engaged_patches(late, late.holes[0], 40.0)] == [0]
    early = _fake_plan(problem.workcell, [("A", 1000.0, 1000.0, 10.0)], [(0, 1050.0, 1000.0, 0.0, 13.0 - 1e-3)])
    assert engaged_patches(early, early.holes[0], 40.0) == () and 1e-3 > 10 * ENGAGED_SLACK_S
    held, bare = evaluate_plan(problem, plan).holes[0], evaluate_plan(problem, early).holes[0]
    assert held.deflection < 2.0 < bare.deflection


def test_a_cup_that_cannot_hold_is_a_violation(problem) -> None:
    import dataclasses

    # A sheet on two heads, its edge free, pushed down 500 N beyond the near head (its weight left
    # out): levered about the near head, the far one must pull, and a weak vacuum cannot.
    weak = dataclasses.replace(PhysicsSettings(), cup=Cup(vacuum=1e-5, safety_factor=2.0), edge=EdgeSupport.FREE,
                               thrust=500.0, gravity=1e-6)
    wc = dataclasses.replace(problem.workcell, physics=weak)
    plan = _fake_plan(wc, [("A", 1000.0, 1000.0, 10.0)], [(0, 1060.0, 1000.0, 0.0, 15.0),
                                                         (1, 1200.0, 1000.0, 0.0, 15.0)])
    res = evaluate_plan(dataclasses.replace(problem, workcell=wc), plan)
    near, far = res.holes[0].cups
    assert near.reaction > 500.0 and far.reaction < -10.0 and near.reaction + far.reaction == pytest.approx(500.0)
    assert not far.holds and near.holds
    assert any("cup cannot hold" in str(v) for v in res.violations)


def test_the_workcells_physics_table() -> None:
    import tomllib

    from conftest import WORKCELL

    from coordplan.errors import ProblemError
    from coordplan.problem.loading import workcell_from_dict

    data = tomllib.loads(WORKCELL.read_text())
    assert workcell_from_dict(data).physics == PhysicsSettings()  # no table: the settings' defaults
    data["physics"] = {"edge": "clamped", "thrust_n": 60.0, "material": {"density_kg_m3": 2700.0},
                       "drill": {"spindle_speed_rpm": 12000.0}, "tolerances": {"normality_deg": 0.5}}
    ps = workcell_from_dict(data).physics
    assert ps.edge == EdgeSupport.CLAMPED and ps.thrust == 60.0
    assert ps.material.density == pytest.approx(2.7e-9) and ps.drill.spindle_speed == pytest.approx(200.0)
    assert ps.tolerances.normality == pytest.approx(math.radians(0.5))
    data["physics"] = {"cup": {"vacum_kpa": 60.0}}
    with pytest.raises(ProblemError, match=r"physics\.cup\.vacum_kpa.*unknown field"):
        workcell_from_dict(data)
    data["physics"] = {"cup": {"safety_factor": 0.5}}
    with pytest.raises(ProblemError, match=r"physics\.cup\.safety_factor"):
        workcell_from_dict(data)


def test_check_foresees_the_thrust_and_a_deflection() -> None:
    from conftest import PROBLEMS

    from coordplan.physics.foresee import FORESEE_HOLES, foresee, foresight_lines
    from coordplan.problem import load_problem

    problem = load_problem(PROBLEMS / "mrroc_m3.toml")
    f = foresee(problem)
    assert f.thrust == pytest.approx(drilling_thrust(Drill(), Material(), 4.8, 5.0).force)
    assert 0.0 < f.deflection < 10.0 and f.holes == min(FORESEE_HOLES, len(problem.job.holes))
    assert foresight_lines(problem)[0].startswith("physics   thrust 94.1 N")


def test_the_planner_writes_every_holes_physics_and_refuses_beyond_the_tolerances() -> None:
    # In the default run since the plan is the session's shared one (tests/plans.py); it was slow
    # when it planned mrroc_m3 for itself.
    import dataclasses

    import plans

    from coordplan.errors import InfeasibleError
    from coordplan.physics.evaluate import with_physics

    problem = plans.problem("mrroc_m3")
    plan = plans.model("mrroc_m3")
    assert plan.physics is not None and [h.id for h in plan.physics.holes] == [h.id for h in plan.holes]
    assert all(h.ok and h.heads for h in plan.physics.holes)
    assert plan.physics.worst.sheet_deflection_mm <= problem.workcell.physics.tolerances.sheet_deflection
    tight = dataclasses.replace(problem.workcell.physics, tolerances=Tolerances(sheet_deflection=0.05))
    strict = dataclasses.replace(problem, workcell=dataclasses.replace(problem.workcell, physics=tight))
    with pytest.raises(InfeasibleError, match=r"^hole \S+: the sheet deflects .* mm under the 94 N thrust"):
        with_physics(strict, plan.model_copy(update={"physics": None}))


def _give_refusal(d: float) -> InfeasibleError:
    line = f"hole P1: the sheet deflects {d:.3f} mm under the 94 N thrust, more than 2 mm"
    return InfeasibleError(line, ["P1"], "process physics", {"physics": [f"t = 1.000 s: {line} [rule: physics]"]})


def test_a_sheet_give_refusal_is_planned_again_with_closer_heads(monkeypatch: pytest.MonkeyPatch) -> None:
    """make_plan's repair loop (the stages stubbed): a deflection refusal is planned again with
    max_support_d cut by the factor until it passes; an arm or cup refusal is not; when the
    repairs run out the first refusal stands, naming what was tried, in one line."""
    import dataclasses

    import plans

    from coordplan.pipeline import assemble
    from coordplan.pipeline.settings import PlanSettings

    problem = plans.problem("mrroc_m3")
    d0 = problem.workcell.process.max_support_d
    seen: list[float] = []
    @dataclasses.dataclass
    class Bundle:
        plan: object

    bundle = Bundle(plans.model("mrroc_m3"))

    def stub(limit: float, error=_give_refusal):  # noqa: ANN001, ANN202
        def once(pr, settings, say):  # noqa: ANN001, ANN202
            seen.append(pr.workcell.process.max_support_d)
            if pr.workcell.process.max_support_d > limit:
                raise error(2.1)
            return bundle
        return once

    monkeypatch.setattr(assemble, "_make_plan_once", stub(0.8 * d0))
    out = assemble.make_plan(problem, PlanSettings(physics_repair_factor=0.85))
    assert seen == pytest.approx([d0, 0.85 * d0, 0.85 ** 2 * d0])
    tries = out.plan.diagnostics.physics_repair
    assert tries is not None
    assert [t["max_support_d_mm"] for t in tries] == pytest.approx(seen)
    assert tries[-1]["refused"] is None and "the sheet deflects 2.100 mm" in tries[0]["refused"]

    seen.clear()
    monkeypatch.setattr(assemble, "_make_plan_once", stub(0.0))
    with pytest.raises(InfeasibleError) as e:
        assemble.make_plan(problem, PlanSettings(physics_repairs=2))
    assert len(seen) == 3 and "\n" not in str(e.value)
    assert str(e.value).startswith("hole P1: the sheet deflects 2.100 mm") and "heads held closer: " in str(e.value)

    def arm(_d: float) -> InfeasibleError:
        line = "hole P1: the arm gives 0.600 mm across the drill axis under the thrust, more than 0.5 mm"
        return InfeasibleError(line, ["P1"], "process physics", {"physics": [line]})

    seen.clear()
    monkeypatch.setattr(assemble, "_make_plan_once", stub(0.0, arm))
    with pytest.raises(InfeasibleError, match="the arm gives"):
        assemble.make_plan(problem, PlanSettings())
    assert len(seen) == 1


@pytest.mark.slow
def test_a_wide_support_distance_plans_with_the_heads_held_closer(tmp_path) -> None:  # noqa: ANN001
    """A user's workcell with max_support_d_mm = 150 (paper_sparse): refused at 2.136 mm of
    deflection before the repair loop; now planned, valid, within the tolerance, its heads
    within the distance it says it was planned with."""
    from conftest import PROBLEMS, WORKCELL

    from coordplan.pipeline.assemble import make_plan
    from coordplan.problem import load_problem
    from coordplan.validator import validate_plan

    wc = tmp_path / "wc.toml"
    wc.write_text(WORKCELL.read_text().replace("max_support_d_mm = 90.0", "max_support_d_mm = 150.0"))
    job = tmp_path / "job.toml"
    job.write_text((PROBLEMS / "paper_sparse.toml").read_text().replace(
        'workcell = "workcell_default.toml"', f'workcell = "{wc}"'))
    problem = load_problem(job)
    assert problem.workcell.process.max_support_d == 150.0
    plan = make_plan(problem).plan
    tries = plan.diagnostics.physics_repair
    assert tries is not None and len(tries) >= 2 and tries[-1]["refused"] is None
    assert plan.process.max_support_d_mm == pytest.approx(tries[-1]["max_support_d_mm"]) and plan.process.max_support_d_mm < 150.0
    assert plan.physics is not None
    assert plan.physics.worst.sheet_deflection_mm <= problem.workcell.physics.tolerances.sheet_deflection
    assert validate_plan(plan) == []
