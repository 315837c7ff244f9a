"""Run every stage and assemble the plan: problem -> path -> timing; -> fixture; -> time plan -> plan.

The plan is the typed model of the file format (coordplan.planfile.model.PlanFile; docs/plan_format.md),
mm, rad and s, world frame, each block built from the stages' results. :func:`make_plan` validates
it with the same checks as ``coordplan validate`` before returning it; a plan that fails raises
ValidationError.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from coordplan.errors import InfeasibleError, ProblemError
from coordplan.fixture import FixturePlan, plan_fixture
from coordplan.fixture.pkm import PKM_RANGE_RAD
from coordplan.fixture.placement import PlacementResult
from coordplan.fixture.planner import place_supports
from coordplan.fixture.result import Action, ActionKind
from coordplan.kinematics.casadi_fk import tool_pose
from coordplan.manipulator import PathResult, solve_path
from coordplan.physics import evaluate as physics  # a module: the physics imports the plan model
from coordplan.pipeline.alternatives import Planned, other_orders
from coordplan.pipeline.budget import Budget
from coordplan.pipeline.checked import checked_plan
from coordplan.pipeline.digits import rounded as _r
from coordplan.pipeline.digits import rounded_list as _rl
from coordplan.pipeline.memory import give_back
from coordplan.pipeline.order import Ordering, order_problem
from coordplan.pipeline.order_block import order_block, order_name
from coordplan.pipeline.settings import PlanSettings
from coordplan.pipeline.side_by_side import beside, can_fork
from coordplan.planfile import model as M
from coordplan.planfile.model import FORMAT_VERSION
from coordplan.planfile.trajectory_file import TrajectoryFile
from coordplan.problem.job import Order, Problem
from coordplan.schedule import RobotSeg, Schedule, plan_time
from coordplan.schedule.joint_data import JointMemo
from coordplan.timing import RobotTiming, Trajectory, sample_trajectory, time_robot
from coordplan.version import __version__

if TYPE_CHECKING:
    from coordplan.timing.checks import TrajectoryChecks

log = logging.getLogger(__name__)

#: Times that differ by less than this are the LP's round-off (HiGHS's feasibility tolerance on
#: times of tens to thousands of seconds): equal makespans, no wait [s].
LP_ROUND_OFF_S = 1e-6
#: Robot idle time below this is LP round-off, written as 0 [s].
IDLE_FLOOR_S = LP_ROUND_OFF_S
#: Waypoints from which the whole-path NLP's build is not kept once the plan's order is chosen [-]
#: (assumption: scale_1000's 5345 held ~150 MB into the validation's peak; a paper pattern's few
#: hundred are kept, for the next plan of the same structure).
NLP_KEPT_WAYPOINTS = 2000
#: Holes from which the fixture's placement and turn-by-turn plan run in a forked worker beside the
#: NLP and the timing [-] (assumption: a fork and its worker cost ~0.1 s; the fixture stage takes
#: ~0.1 s at 25 holes, 5 s at 1000, stop 48).
FIXTURE_BESIDE_HOLES = 200
#: Holes from which the order's evidence (its robot-alone bound) is made in a worker forked beside
#: the trajectory's sampling [-] (assumption: the 1-tree bound takes ~1.5 s at 1000 holes, the
#: sampling ~1.5 s, a fork ~0.1 s; as FIXTURE_BESIDE_HOLES).
ORDER_BLOCK_BESIDE_HOLES = 200


@dataclass
class PlanBundle:
    """Everything one run produced: the plan (the typed model of plan.json), the sampled trajectory
    and each stage's result; ``packed``, the trajectory file's bytes when they were packed while
    the validator ran (None: packed when written)."""

    plan: M.PlanFile
    trajectory: Trajectory
    path: PathResult
    timing: RobotTiming
    fixture: FixturePlan
    schedule: Schedule
    stage_times: dict[str, float] = field(default_factory=dict)
    packed: TrajectoryFile | None = None


def _sheet_block(problem: Problem) -> M.SheetInfo:
    sh = problem.sheet
    surf = sh.surface
    mesh = {} if sh.mesh is None else {"mesh": M.Mesh(
        source=sh.mesh.source, vertices_mm=_rl(sh.mesh.vertices), faces=sh.mesh.faces.tolist(),
        fit_max_residual_mm=_r(sh.mesh.fit.max_residual))}
    return M.SheetInfo(
        outline=_rl(sh.outline), height_mm=_r(sh.height), thickness_mm=_r(sh.thickness),
        surface=M.Surface(kind="polynomial", degree=surf.degree, coefficients_mm=_rl(surf.coefficients),
                          centre_mm=_rl(surf.centre), scale_mm=_r(surf.scale),
                          note=sh.shape_note or "flat: the plane z = height_mm"), **mesh)


def _hole_table(problem: Problem) -> list[M.HoleRow]:
    """The job's holes as the user gave them (z and the normal only where the table has them):
    the validator checks the drilling against these, not against the planner's copy in holes[]."""
    out = []
    for h in problem.job.holes:
        given: dict[str, Any] = {}
        if h.z is not None:
            given["z_mm"] = _r(h.z)
        if h.normal is not None:
            given["normal"] = _rl(h.normal)
        out.append(M.HoleRow(id=h.id, x_mm=_r(h.x), y_mm=_r(h.y), **given))
    return out


def _bench_block(problem: Problem) -> M.BenchInfo:
    b = problem.workcell.bench
    return M.BenchInfo(pitch_mm=_r(b.pitch), rows=b.rows, cols=b.cols,
                       pins=[M.BenchPin(row=r, col=c, xy=_rl(b.pin_xy(r, c))) for r, c in b.pins()],
                       pin_z_mm=_r(b.pin_z), plate_mm=_rl(b.plate), plate_thickness_mm=_r(b.plate_thickness),
                       pin_radius_mm=_r(b.pin_radius), pin_height_mm=_r(b.pin_height))


def _robot_block(problem: Problem, traj: Trajectory, eta: float) -> M.RobotInfo:
    r = problem.workcell.robot
    return M.RobotInfo(
        name=r.name,
        dh=[M.DHRow(theta_offset_rad=_r(d.theta_offset), d_mm=_r(d.d), a_mm=_r(d.a), alpha_rad=_r(d.alpha))
            for d in r.dh],
        tool=_rl(r.tool_in_flange),
        tool_pose=M.ToolPose(xyz_mm=_rl(r.tool.xyz), rpy_rad=_rl(r.tool.rpy)),
        bodies=[M.Body(name=b.name, frame=b.frame, shape=b.shape.value, a_mm=_rl(b.a), b_mm=_rl(b.b),
                       radius_mm=_r(b.radius), cutting=b.cutting) for b in r.all_bodies],
        base_in_world=_rl(r.base_in_world),
        joint_limits=[[_r(lo), _r(hi)] for lo, hi in zip(r.lower_effective, r.upper)],
        velocity_limits=_rl(r.velocity), acceleration_limits=_rl(r.acceleration), jerk_limits=_rl(r.jerk),
        home=_rl(r.home), eta=_r(eta),
        # The sampled arrays themselves (rounded to 1e-9 and read-only, timing/trajectory.py);
        # write_plan stores them in trajectory.npz beside plan.json.
        trajectory=M.SampledTrajectory(t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd),
    )


def _orderings(problem: Problem, settings: PlanSettings, ordering: Ordering) -> Iterator[Ordering]:
    """The order to plan in, then (for an ``optimize`` job) the fall-backs, each computed only when
    the one before is refused: the tour without support clusters, the hole table's order."""
    yield ordering
    if problem.job.order != Order.OPTIMIZE:
        return
    seen = {ordering.order}
    if settings.ordering.clusters:
        alt = order_problem(problem, settings.mode, dataclasses.replace(settings.ordering, clusters=False))
        if alt.order not in seen:
            seen.add(alt.order)
            yield alt
    keep = order_problem(dataclasses.replace(problem, job=dataclasses.replace(problem.job, order=Order.KEEP)),
                         settings.mode, settings.ordering)
    if keep.order not in seen:
        yield keep


def robot_segments(timing: RobotTiming) -> list[RobotSeg]:
    """The robot's timed segments as the schedule takes them (kind, hole, duration)."""
    return [RobotSeg(s.kind, s.hole, s.duration) for s in timing.segments]


def _plan_stages(problem: Problem, settings: PlanSettings, say: Callable[[str], None], times: dict[str, float],
                 memo: JointMemo) -> tuple[PathResult, RobotTiming, FixturePlan, Schedule, dict[str, Any] | None]:
    """The whole-path NLP, the robot's timing, the fixture and the time plan for one hole order
    (and the global schedule's diagnostics, when it ran); ``memo``: the joint model's per-candidate
    data of this job's earlier orders (schedule/joint_data.py: it changes no result)."""
    def arm() -> tuple[PathResult, RobotTiming]:
        t0 = time.perf_counter()
        path = solve_path(problem, settings.path, free_transfers=settings.mode.value == "fast")  # issue 28, item 3
        times["nlp_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        say("timing")
        timing = time_robot(problem, path, settings.timing, side=beside if settings.threads > 1 else None)
        times["timing_s"] = time.perf_counter() - t1
        return path, timing

    milp = settings.assignment == "milp"
    fixture_beside = _fixture_beside(problem, settings)
    if fixture_beside:
        # The fixture's placement and turn-by-turn plan read nothing of the arm's: a large job's run
        # in a worker forked for them while the NLP and the timing run here (issue 27).
        say("whole-path NLP, the fixture beside it")
        (path, timing), fixture_later = beside(arm, lambda: _fixture_stage(problem, settings))
        placement, fixture_tt, refusal, times["fixture_s"] = fixture_later.get()
    else:
        say("whole-path NLP")
        path, timing = arm()
    t2 = time.perf_counter()
    segs = robot_segments(timing)
    if milp:
        from coordplan.pipeline.global_schedule import plan_with_assignment

        say("fixture and time plan (assignment MILP)")
        fixture, sched, _choice = plan_with_assignment(problem, segs, settings.fixture, settings.fixture.head_separation)
        times["fixture_s"] = time.perf_counter() - t2
        times["time_plan_s"] = 0.0
    else:
        if not fixture_beside:
            say("fixture (placement, base goals, SARSA)")
            placement, fixture_tt, refusal, times["fixture_s"] = _fixture_stage(problem, settings)
        sched_tt: Schedule | None = None
        if refusal is not None and settings.schedule != "global":
            raise refusal
        t3 = time.perf_counter()
        if fixture_tt is not None:
            say("time plan")
            sched_tt = plan_time(problem, segs, fixture_tt, settings.fixture.head_separation)
        times["time_plan_s"] = time.perf_counter() - t3
        if settings.schedule == "global":
            from coordplan.pipeline.global_schedule import global_schedule

            say("global fixture schedule (CP-SAT)")
            t4 = time.perf_counter()
            fixture_g, sched_g, info = global_schedule(problem, segs, settings.fixture, placement, fixture_tt, sched_tt,
                                                       memo=memo)
            times["global_schedule_s"] = time.perf_counter() - t4
            if fixture_g is None or sched_g is None:
                assert refusal is not None
                raise refusal
            if refusal is not None:
                info["turn_by_turn_refusal"] = refusal.one_line()
            return path, timing, fixture_g, sched_g, info
        assert fixture_tt is not None and sched_tt is not None
        fixture, sched = fixture_tt, sched_tt
    return path, timing, fixture, sched, None


def _fixture_beside(problem: Problem, settings: PlanSettings) -> bool:
    """Whether the fixture stage of ``problem``'s plan runs beside its NLP and timing."""
    return settings.assignment != "milp" and settings.threads > 1 and len(problem.job.holes) >= FIXTURE_BESIDE_HOLES


def _plan_cost(problem: Problem, settings: PlanSettings, times: dict[str, float]) -> float:
    """The wall time of the plan whose stage times are ``times`` [s]: their sum but the order's,
    with the fixture stage and the arm's counted as the longer of the two where they ran side by
    side."""
    total = sum(v for k, v in times.items() if k != "order_s")
    if _fixture_beside(problem, settings) and can_fork():
        arm, fixture = times.get("nlp_s", 0.0) + times.get("timing_s", 0.0), times.get("fixture_s", 0.0)
        total += max(arm, fixture) - arm - fixture
    return total


def _fixture_stage(problem: Problem, settings: PlanSettings
                   ) -> tuple[PlacementResult, FixturePlan | None, InfeasibleError | None, float]:
    """The support placement and the turn-by-turn fixture plan of ``problem``'s order: (placement,
    the plan or None, its refusal or None, wall time [s]). Turn by turn can box itself in (a
    support left no legal pose): its refusal is returned, not raised, for the global model, which
    chooses every pose at once, may still plan this order."""
    t0 = time.perf_counter()
    placement = place_supports(problem, settings.fixture)
    try:
        return placement, plan_fixture(problem, settings.fixture, placement=placement), None, time.perf_counter() - t0
    except InfeasibleError as exc:
        return placement, None, exc, time.perf_counter() - t0


def make_plan(problem: Problem, settings: PlanSettings = PlanSettings(),
              progress: Callable[[str], None] | None = None) -> PlanBundle:
    """Plan ``problem`` end to end and validate the result.

    A plan the process physics refuses for the sheet's give at a hole (its deflection or normality
    error: the heads too far from it) is planned again with ``process.max_support_d_mm`` cut by
    ``settings.physics_repair_factor``, up to ``settings.physics_repairs`` times; the plan then
    says so in ``diagnostics.physics_repair`` and carries the distance it was planned with.

    Raises:
        InfeasibleError, SolverError: a stage cannot plan it (naming holes and constraints).
        ValidationError: the assembled plan failed the independent checks (a planner bug).
    """
    say = progress or (lambda _m: None)
    tries: list[dict[str, Any]] = []
    current, first = problem, None
    while True:
        try:
            bundle = _make_plan_once(current, settings, say)
        except InfeasibleError as exc:
            if first is None and not physics.sheet_give_only(exc):
                raise
            first = first or exc
            proc = current.workcell.process
            d = proc.max_support_d
            # The placement's ring needs room between safe_d and max_support_d (Process refuses
            # equality); a tenth of safe_d is the least step kept.
            nd = max(d * settings.physics_repair_factor, proc.safe_d * 1.1)
            tries.append({"max_support_d_mm": _r(d), "refused": exc.one_line()})
            if not physics.sheet_give_only(exc) or len(tries) > settings.physics_repairs or nd >= d - 1e-9:
                # Closer heads do not help, cannot be placed, or the repairs are spent: the first
                # refusal stands, with what was tried.
                closer = "; ".join(f"{t['max_support_d_mm']:g} mm: {t['refused']}" for t in tries[1:])
                raise InfeasibleError(f"{first}" + (f" (heads held closer: {closer})" if closer else ""),
                                      first.culprits, first.constraint,
                                      {**first.details, "physics_repair": tries}) from None
            say(f"process physics: heads within {nd:.0f} mm")
            wc = dataclasses.replace(current.workcell, process=dataclasses.replace(proc, max_support_d=nd))
            current = dataclasses.replace(current, workcell=wc)
            continue
        if tries:
            tries.append({"max_support_d_mm": _r(current.workcell.process.max_support_d), "refused": None})
            plan = bundle.plan
            bundle = dataclasses.replace(bundle, plan=plan.model_copy(update={
                "diagnostics": plan.diagnostics.model_copy(update={"physics_repair": tries})}))
        return bundle


def _make_plan_once(problem: Problem, settings: PlanSettings, say: Callable[[str], None]) -> PlanBundle:
    """:func:`make_plan` with the problem's own support distance."""
    # The plan's samples are its finest waypoints: no joint may move more than eta between two.
    v_max = max(problem.workcell.robot.velocity)
    if settings.timing.period * v_max > settings.path.eta:
        raise ProblemError("--period", settings.timing.period,
                           f"must be <= {settings.path.eta / v_max:.4f} s: at the fastest joint's "
                           f"{v_max:.2f} rad/s a longer period moves it more than eta between samples")
    budget = Budget(settings.time_limit_s)
    times: dict[str, float] = {}
    if settings.order is not None:
        problem = dataclasses.replace(problem, job=dataclasses.replace(problem.job, order=settings.order))
    say("hole order")
    t_order = time.perf_counter()
    ordering = order_problem(problem, settings.mode, settings.ordering)
    times["order_s"] = time.perf_counter() - t_order
    from coordplan.manipulator.nlp import build_nlp

    # The joint model's per-candidate data, shared by every order planned or estimated here (the
    # same job and fixture settings; schedule/joint_data.py: pure functions of their keys).
    memo = JointMemo()
    first: InfeasibleError | None = None
    refused: list[str] = []
    for candidate in _orderings(problem, settings, ordering):
        try:
            path, timing, fixture, sched, joint_info = _plan_stages(candidate.problem, settings, say, times, memo)
        except InfeasibleError as exc:
            # An optimised order the arm or the fixture cannot follow: the next order is tried
            # (the tour without the support clusters, then the table's own order); when none
            # plans, the first order's refusal is the one reported. A refusal that holds in any
            # order (a hole walled off from home) ends it.
            if exc.details.get("any_order"):
                raise
            first = first or exc
            refused.append(f"{order_name(candidate)}: {exc.one_line()}")
            # Its whole-path NLP (built for that order's structure) will not be solved again: a
            # 1000-hole NLP kept in the build cache holds ~200 MB.
            build_nlp.cache_clear()
            continue
        ordering = candidate
        break
    else:
        assert first is not None
        raise first
    asked = problem.job.order
    budget.charge("first plan", budget.elapsed())
    planned = Planned(ordering, path, timing, fixture, sched, joint_info)
    best, compared, search_info = other_orders(
        problem, settings, planned, order_name(ordering), budget, say, times,
        lambda o: Planned(o, *_plan_stages(o.problem, settings, say, {}, memo)), memo,
        _plan_cost(ordering.problem, settings, times))
    memo.clear()  # every order's plan is made: its data is not kept into the validation's peak
    if path.waypoints.count >= NLP_KEPT_WAYPOINTS:
        # Nor a large NLP's build (~150 MB at 1000 holes), which no later order solves again; and
        # the heap's free pages go back to the system before the samples are made (memory.py).
        build_nlp.cache_clear()
        give_back()
    ordering, path, timing, fixture, sched, joint_info = (best.ordering, best.path, best.timing, best.fixture,
                                                          best.sched, best.joint_info)
    problem = ordering.problem
    t4 = time.perf_counter()

    def sampled() -> tuple[Trajectory, float]:
        return sample_trajectory(timing, settings.timing.period, sched.robot_starts), time.perf_counter() - t4

    def evidence() -> dict[str, Any]:
        return order_block(ordering, timing, path, settings, problem.workcell.robot, asked)

    bound_to_make = ordering.result is None or ordering.costs.kind != "distance"  # (paper mode's is the sequencer's)
    if settings.threads > 1 and bound_to_make and len(problem.job.holes) >= ORDER_BLOCK_BESIDE_HOLES:
        (traj, times["trajectory_s"]), later = beside(sampled, evidence)
        order = later.get()
    else:
        (traj, times["trajectory_s"]), order = sampled(), evidence()
    if refused:
        order["refused_orders"] = refused
    if compared:
        order["compared"] = compared
    if search_info is not None:
        order["fixture_search"] = search_info
    if asked == Order.OPTIMIZE:
        order["budget"] = budget.summary()
    plan = _assemble(problem, settings, path, timing, fixture, sched, traj, None, order, joint_info)
    t5 = time.perf_counter()
    say("validation")
    tchecks, report, packed, physics_done = checked_plan(problem, settings, path, timing, traj, plan, times, t5)
    stage_times = {k: _r(v) for k, v in times.items()}
    update: dict[str, Any] = {}
    diag_update: dict[str, Any] = {"stage_times_s": stage_times}
    if report is not None:
        summary = report.summary()

        def closest(v: dict[str, Any]) -> M.Clearance:
            return M.Clearance(min_mm=_r(v["min_mm"]), time_s=_r(v["time_s"]), body=v["body"], obstacle=v["obstacle"])

        update["clearance"] = M.ClearanceSummary(
            **closest(summary).model_dump(), checked_by=summary["checked_by"],
            by_obstacle={k: closest(v) for k, v in sorted(summary["by_obstacle"].items())})
        diag_update["collision_pass"] = {"coal_calls": summary["coal_calls"], "samples": summary["samples"],
                                         "pairs_within_mm": summary["pairs_within_mm"]}
    diag_update["timing"] = plan.diagnostics.timing.model_copy(update={"checks": _timing_checks(tchecks)})
    # The validator's and the planner's checks' measurements join the checked plan (copies: the
    # model is frozen).
    plan = plan.model_copy(update={**update, "diagnostics": plan.diagnostics.model_copy(update=diag_update)})
    say("process physics")
    # every hole's thrust, the sheet's and the arm's give (issue 31)
    plan = physics.with_physics(problem, plan, physics_done)
    return PlanBundle(plan, traj, path, timing, fixture, sched, times, packed)


def _base_step(a: Action, start: float) -> M.BaseStep:
    """A swing-and-dock step as the plan file gives it (pivot, k, the base's pins before and after)."""
    assert a.step is not None and a.from_pins is not None and a.to_pins is not None, "a SAD step names its pins"
    return M.BaseStep(pivot=list(a.step.pivot), k=a.step.k, angle_deg=60 * a.step.k,
                      from_pins=[list(p) for p in a.from_pins], to_pins=[list(p) for p in a.to_pins],
                      start_s=_r(start), end_s=_r(start + a.duration))


def _timing_checks(tchecks: TrajectoryChecks | None) -> M.TimingChecks:
    """The planner's checks of the samples as the plan gives them; None: not yet known (NaN
    ratios while the validator checks the plan beside them; replaced before the plan leaves)."""
    if tchecks is None:
        nan = math.nan
        return M.TimingChecks(max_velocity_ratio=nan, max_acceleration_ratio=nan, max_jerk_ratio=nan, max_feed_error=nan)
    return M.TimingChecks(
        max_velocity_ratio=tchecks.max_velocity_ratio, max_acceleration_ratio=tchecks.max_acceleration_ratio,
        max_jerk_ratio=tchecks.max_jerk_ratio, max_feed_error=tchecks.max_feed_error,
        max_waypoint_error_mm=tchecks.max_waypoint_error,
        min_clearance_mm=_r(tchecks.min_clearance), min_clearance_time_s=_r(tchecks.min_clearance_time),
        min_clearance_body=tchecks.min_clearance_body, min_bit_height_mm=_r(tchecks.min_bit_height))


def _assemble(problem: Problem, settings: PlanSettings, path: PathResult, timing: RobotTiming,
              fixture: FixturePlan, sched: Schedule, traj: Trajectory, tchecks: TrajectoryChecks | None,
              order: dict[str, Any], joint_info: dict[str, Any] | None) -> M.PlanFile:
    """The plan as the typed model, every block built from the stages' results (validated by the
    model as it is built: a misfit is a planner bug, named by field)."""
    wc = problem.workcell
    proc, fx = wc.process, wc.fixture
    seg_rows = traj.segments
    stroke_rows = {r.hole_id: r for r in seg_rows if r.kind == "stroke"}
    ramp_of = {s.hole_id: s.ramps for s in timing.segments if s.kind == "stroke"}
    holes = []
    for h in problem.job.holes:
        row = stroke_rows[h.id]
        rp = ramp_of.get(h.id)
        ta = proc.tool_feed / rp.a if rp is not None and rp.any else 0.0
        holes.append(M.HoleResult(
            id=h.id, position=_rl([h.x, h.y, problem.hole_z(h)]), normal=_rl(problem.hole_normal(h)),
            drill_start_s=_r(row.start), drill_end_s=_r(row.end),
            ramps_s=M.Ramps(start=_r(ta if rp is not None and rp.start else 0.0),
                            bottom=_r(ta if rp is not None and rp.bottom else 0.0),
                            end=_r(ta if rp is not None and rp.end else 0.0))))
    supports = [M.Support(index=s.index, agent=s.agent, head_position=_rl(s.head), base_pins=[list(p) for p in s.base],
                          pkm_theta_rad=_r(s.pkm_theta), pkm_rotation_rad=_r(s.pkm_rotation),
                          head_yaw_rad=_r(s.head_yaw), engaged_s=_r(eng), released_s=_r(rel),
                          holes=[problem.job.holes[i].id for i in s.holes])
                for s, (eng, rel) in zip(fixture.supports, sched.engaged)]
    base_moves = []
    actions_out = []
    for mi, mv in enumerate(fixture.moves):
        starts = sched.action_starts[mi]
        actions_out.append(M.FixtureActions(
            agent=mv.agent, to_support=mv.to_support, from_support=mv.from_support,
            actions=[M.FixtureAction(name=a.name, start_s=_r(st), end_s=_r(st + a.duration))
                     for a, st in zip(mv.actions, starts)]))
        steps = [_base_step(a, st) for a, st in zip(mv.actions, starts) if a.name == ActionKind.SAD_STEP]
        if steps:
            base_moves.append(M.BaseMove(
                agent=mv.agent, to_support=mv.to_support,
                planned_by=mv.learning.used if mv.learning is not None else "dijkstra",
                start_s=steps[0].start_s, end_s=steps[-1].end_s, from_pins=steps[0].from_pins,
                to_pins=steps[-1].to_pins, steps=steps))
    strokes = [r for r in seg_rows if r.kind == "stroke"]
    home_p = tool_pose(wc.robot.chain, np.array(wc.robot.home))[0]
    learning = [{"agent": mv.agent, "to_support": mv.to_support, "sarsa_s": _r(mv.learning.sarsa_duration),
                 "optimum_s": _r(mv.learning.optimum_duration), "gap_s": _r(mv.learning.gap),
                 "learning_time_s": mv.learning.learning_time, "episodes": mv.learning.episodes,
                 "used": mv.learning.used, "note": mv.learning.note, "curve": _rl(mv.learning.curve)}
                for mv in fixture.moves if mv.learning is not None]
    nlp = path.summary()
    nlp["history"] = {k: _rl(v) for k, v in path.history.items()}
    nlp["per_waypoint"] = {k: _rl(v) for k, v in nlp["per_waypoint"].items()}
    makespan = _r(sched.makespan)
    time_plan: dict[str, Any] = {
        "solved": sched.problem_kind, "status": sched.status.value, "makespan_s": makespan,
        "robot_idle_s": _r(sched.robot_idle), "solve_time_s": sched.solve_time, "critical": sched.critical[:50],
        "waits": [{"before_segment": k, "wait_s": _r(w)} for k, w in enumerate(sched.waits) if w > LP_ROUND_OFF_S]}
    # The lower bound: the robot alone, or the joint fixture model's bound when that is higher.
    lb, method = order["robot_alone_bound_s"], order["bound_method"]
    if joint_info is not None:
        time_plan["fixture_schedule"] = joint_info
        fb = joint_info.get("bound_s")
        if fb is not None and lb < fb <= makespan + LP_ROUND_OFF_S:
            lb = fb
            method = f"{joint_info['bound_method']} ({joint_info['bound_scope']}), above the {method}"
    timing_diag = {**timing.summary(), "checks": _timing_checks(tchecks)}
    return M.PlanFile(
        format="coordplan-plan", format_version=FORMAT_VERSION, coordplan_version=__version__,
        units=M.Units(length="mm", time="s", angle="rad", frame="world: origin at the bench's front-right corner, z up"),
        mode=M.Mode(settings.mode.value), makespan_s=makespan,
        drilling_span_s=_r(strokes[-1].end - strokes[0].start),
        robot_idle_s=_r(sched.robot_idle) if sched.robot_idle > IDLE_FLOOR_S else 0.0,
        problem=M.ProblemInfo(name=problem.name, path=problem.source, holes=len(problem.job.holes),
                              hole_table=_hole_table(problem)),
        robot=_robot_block(problem, traj, settings.path.eta),
        holes=holes,
        process=M.ProcessInfo(
            tool_feed_mm_s=_r(proc.tool_feed), safe_d_mm=_r(proc.safe_d), max_support_d_mm=_r(proc.max_support_d),
            clearance_mm=_r(proc.clearance), drill_depth_mm=_r(proc.drill_depth), dwell_s=_r(proc.dwell),
            position_tolerance_mm=_r(proc.position_tolerance), axis_tolerance_rad=_r(proc.axis_tolerance),
            feed_tolerance=_r(settings.timing.feed_tolerance), edge_margin_mm=_r(proc.edge_margin),
            hole_diameter_mm=_r(proc.hole_diameter)),
        sheet=_sheet_block(problem),
        bench=_bench_block(problem),
        fixture=M.FixtureInfo(
            agents=fx.agents, head_side_mm=_r(fx.head_side), reach_mm=[_r(fx.reach_min), _r(fx.reach_max)],
            sad_fixed_s=_r(fx.timing.sad_fixed), sad_per_60deg_s=_r(fx.timing.sad_per_60deg), max_steps=fx.max_steps,
            release_s=_r(fx.timing.release), to_park_s=_r(fx.timing.to_park), to_approach_s=_r(fx.timing.to_approach),
            engage_s=_r(fx.timing.engage), base_height_mm=_r(fx.base_height), pkm_radius_mm=_r(fx.pkm_radius),
            head_height_mm=_r(fx.head_height), head_z_mm=[_r(fx.head_z_min), _r(fx.head_z_max)],
            pkm_range_rad=_rl(PKM_RANGE_RAD), pkm_rotation_fixed_s=_r(fx.timing.pkm_rotation_fixed),
            pkm_rotation_per_rad_s=_r(fx.timing.pkm_rotation_per_rad),
            head_separation_mm=_r(fx.head_separation(settings.fixture.head_separation))),
        collision=M.CollisionInfo(clearance_mm=_r(wc.collision.clearance),
                                  bit_clearance_mm=_r(wc.collision.bit_clearance),
                                  self_clearance_mm=_r(wc.collision.self_clearance)),
        segments=[M.Segment(kind=M.SegmentKind(r.kind), hole=r.hole_id, start_s=_r(r.start), end_s=_r(r.end),
                            method=r.method, motion=r.motion)  # type: ignore[arg-type]  # the model reads the dict
                  for r in seg_rows],
        supports=supports,
        base_moves=base_moves,
        fixture_actions=actions_out,
        diagnostics=M.Diagnostics(
            nlp=M.NlpDiagnostics.model_validate(nlp), timing=M.TimingDiagnostics.model_validate(timing_diag),
            fixture=M.FixtureDiagnostics.model_validate(fixture.summary()),
            sarsa=[M.SarsaMove.model_validate(m) for m in learning],
            time_plan=M.TimePlanDiagnostics.model_validate(time_plan), home_tcp_mm=_rl(home_p),
            order=M.OrderDiagnostics.model_validate(order), lower_bound_s=lb, lower_bound_method=method,
            lower_bound_gap=_r((makespan - lb) / makespan)),
    )


__all__ = ["PlanBundle", "make_plan"]
