"""Process physics at every hole of a plan: the thrust, the sheet's and the arm's give, the cups' hold.

For each hole at its drilling instant (the stroke, from drill start to drill end), the heads the plan
holds engaged through the whole stroke are the sheet's supports (rigid patches of their cups, plus
the edge as the workcell says); the thrust comes from the cutting model (coordplan.physics.thrust)
at the plan's tool feed, or from the workcell. Per hole: the sheet's deflection and slope at the
hole under the thrust (coordplan.physics.plate), its sag under its own weight, the TCP's give under
the thrust's reaction at the configuration at the bottom of the stroke (coordplan.physics.compliance),
and each engaged cup's hold under gravity and thrust (coordplan.physics.cup). A hole beyond a
tolerance, or a cup that cannot hold, is a violation naming the hole and the figure.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coordplan.errors import InfeasibleError
from coordplan.physics.compliance import ArmGive, arm_give
from coordplan.physics.cup import CupHold, cup_hold
from coordplan.physics.plate import Patch, Plate, PlateSolver, PointResponse, cup_nodes
from coordplan.physics.thrust import Thrust, drilling_thrust
from coordplan.planfile import model as M
from coordplan.planfile import physics as MP
from coordplan.problem.job import Problem
from coordplan.problem.physics import PhysicsSettings
from coordplan.status import Status
from coordplan.violation import Violation

#: Decimal places of the figures in the plan file (as coordplan.pipeline.digits.DIGITS) [-].
DIGITS = 9
#: Slack on a head's engage and release times against a stroke's [s] (assumption: the plan's times
#: are each rounded to 1e-9 s from their own sums, so a head released as the stroke ends can read
#: 1 ns before it, as the validator's TIME_SLACK_S allows).
ENGAGED_SLACK_S = 1e-6
#: Spacing of the nodes fitted to a cup, a fraction of the mesh size [-] (ASSUMPTION, from the
#: refinement study in docs/physics.md).
CUP_SPACING = 0.5
#: What the plate model leaves out (the plan's physics.model.limits).
LIMITS = ("flat Kirchhoff plate on the outline (a curved sheet's membrane stiffening left out: its deflection is "
          "overstated); heads rigid; linear, small deflections; the thrust a point load at the hole's centre; "
          "the cups' lateral grip only against the torque's share")


@dataclass(frozen=True)
class HoleFigures:
    """One hole's physics.

    Attributes:
        hole: Hole id.
        time: Drill start [s].
        thrust: The thrust and its figures.
        deflection: The sheet's deflection at the hole under the thrust, down positive [mm].
        slope: The sheet's slope at the hole under the thrust [rad].
        sag: The sheet's sag at the hole under its weight, down positive [mm].
        arm: The TCP's give.
        normality: Sheet slope + arm tilt [rad].
        cups: Each engaged head's hold.
        edge_reaction: The edge's upward force, gravity and thrust [N].
        violations: What exceeds the tolerances.
    """

    hole: str
    time: float
    thrust: Thrust
    deflection: float
    slope: float
    sag: float
    arm: ArmGive
    normality: float
    cups: tuple[CupHold, ...]
    edge_reaction: float
    violations: tuple[Violation, ...]


@dataclass(frozen=True)
class PhysicsResult:
    """Every hole's physics.

    Attributes:
        status: OPTIMAL when every hole is within the tolerances, INFEASIBLE otherwise.
        holes: Per hole, in the plan's hole order.
        plate: The plate model (mesh, stiffness, factorisation).
        settings: The settings used.
        normality_limit: The normality tolerance applied [rad] (inf: none).
        lateral_limit: The arm's lateral tolerance applied [mm] (inf: none).
        support_sets: Distinct sets of engaged heads.
        time: Wall time of the evaluation [s].
    """

    status: Status
    holes: tuple[HoleFigures, ...]
    plate: Plate
    settings: PhysicsSettings
    normality_limit: float
    lateral_limit: float
    support_sets: int
    time: float

    @property
    def violations(self) -> list[Violation]:
        """Every hole's violations, in hole order."""
        return [v for h in self.holes for v in h.violations]


def sheet_plate(problem: Problem, settings: PhysicsSettings, cups: Sequence[Patch] = ()) -> Plate:
    """The plate model of the problem's sheet, its mesh fitted to ``cups`` (the plan's supports)."""
    sheet = problem.sheet
    return Plate(sheet.outline, sheet.thickness, settings.material, settings.edge, settings.mesh_size,
                 settings.gravity, fitted_nodes(cups, settings.mesh_size))


def fitted_nodes(cups: Sequence[Patch], mesh_size: float) -> list[tuple[float, float]]:
    """The mesh nodes that fit every cup (:func:`coordplan.physics.plate.cup_nodes`, at half the
    mesh size: the held region is the cup's triangle, and the sheet around it is resolved)."""
    pts: list[tuple[float, float]] = []
    for c in cups:
        pts += [(float(x), float(y)) for x, y in cup_nodes(c, mesh_size * CUP_SPACING)]
    return pts


def _q_at(t: np.ndarray, q: np.ndarray, when: float) -> np.ndarray:
    """The configuration at ``when`` [s], linear between the two samples around it [rad] (a
    bisection: the 1000-hole plan has two million samples)."""
    i = int(np.clip(np.searchsorted(t, when), 1, len(t) - 1))
    t0, t1 = float(t[i - 1]), float(t[i])
    a = 0.0 if t1 <= t0 else min(1.0, max(0.0, (when - t0) / (t1 - t0)))
    return np.asarray((1.0 - a) * q[i - 1] + a * q[i], dtype=float)


def _bottom_time(plan: M.PlanFile, hole: M.HoleResult) -> float:
    """The instant the stroke reaches its bottom (the middle of its stroke segment) [s]."""
    return 0.5 * (hole.drill_start_s + hole.drill_end_s)


def engaged_patches(plan: M.PlanFile, hole: M.HoleResult, side: float) -> tuple[Patch, ...]:
    """The heads engaged through the whole of the hole's stroke (to ``ENGAGED_SLACK_S``), as cup
    patches."""
    return tuple(Patch(s.index, (float(s.head_position[0]), float(s.head_position[1])), side, float(s.head_yaw_rad))
                 for s in plan.supports if s.engaged_s <= hole.drill_start_s + ENGAGED_SLACK_S
                 and s.released_s >= hole.drill_end_s - ENGAGED_SLACK_S)


def evaluate_plan(problem: Problem, plan: M.PlanFile, plate: Plate | None = None) -> PhysicsResult:
    """The physics of every hole of ``plan`` (the plan of ``problem``, its samples in memory).

    Raises:
        InfeasibleError: the sheet is not held against rigid motion (a free edge, too few heads).
    """
    t0 = time.perf_counter()
    wc = problem.workcell
    ps = wc.physics
    side = wc.fixture.head_side
    plate = plate if plate is not None else sheet_plate(
        problem, ps, [Patch(s.index, (float(s.head_position[0]), float(s.head_position[1])), side,
                            float(s.head_yaw_rad)) for s in plan.supports])
    samples = plan.samples()
    t, q = samples["t"], samples["q"]
    norm_lim = ps.tolerances.normality if ps.tolerances.normality is not None else math.inf
    lat_lim = ps.tolerances.arm_lateral if ps.tolerances.arm_lateral is not None else math.inf
    diameters = {h.id: (h.diameter if h.diameter is not None else wc.process.hole_diameter) for h in problem.job.holes}
    thrusts = {hole.id: drilling_thrust(ps.drill, ps.material, diameters.get(hole.id, wc.process.hole_diameter),
                                        plan.process.tool_feed_mm_s, ps.thrust) for hole in plan.holes}
    groups: dict[tuple[tuple[Patch, ...], float], list[M.HoleResult]] = {}
    for hole in plan.holes:
        groups.setdefault((engaged_patches(plan, hole, side), thrusts[hole.id].force), []).append(hole)
    figures: dict[str, HoleFigures] = {}
    for (patches, force), holes in groups.items():
        try:
            solver: PlateSolver = plate.solver(patches)
        except InfeasibleError as exc:
            first = holes[0].id
            raise InfeasibleError(f"hole {first}: {exc}", [h.id for h in holes], "sheet held against rigid motion") \
                from None
        g_reac, g_edge = solver.gravity_reactions()
        xys = [(float(h.position[0]), float(h.position[1])) for h in holes]
        responses = solver.points(xys, force)
        sags = solver.gravity_many(xys)
        for hole, resp, sag in zip(holes, responses, sags):
            figures[hole.id] = _hole_figures(problem, plan, hole, thrusts[hole.id], patches, float(sag), resp,
                                             g_reac, g_edge, t, q, norm_lim, lat_lim)
    out = [figures[h.id] for h in plan.holes]
    sets = {p for p, _ in groups}
    status = Status.INFEASIBLE if any(h.violations for h in out) else Status.OPTIMAL
    return PhysicsResult(status, tuple(out), plate, ps, norm_lim, lat_lim, len(sets), time.perf_counter() - t0)


def _hole_figures(problem: Problem, plan: M.PlanFile, hole: M.HoleResult, thrust: Thrust, patches: tuple[Patch, ...],
                  sag: float, resp: PointResponse, g_reac: dict[int, float], g_edge: float, t: np.ndarray,
                  q: np.ndarray, norm_lim: float, lat_lim: float) -> HoleFigures:
    """One hole's figures and violations from its plate response; ``sag``: the sheet's sag under
    its own weight there [mm]."""
    wc = problem.workcell
    ps = wc.physics
    side = wc.fixture.head_side
    arm = arm_give(wc.robot.chain, _q_at(t, q, _bottom_time(plan, hole)), ps.arm.joint_stiffness, thrust.force)
    cups = []
    for p in patches:
        r_thrust = resp.reactions.get(p.support, 0.0)
        share = min(1.0, max(0.0, r_thrust / thrust.force)) if thrust.force > 0 else 0.0
        cups.append(cup_hold(ps.cup, side, p.support, g_reac.get(p.support, 0.0) + r_thrust, share * thrust.torque))
    normality = resp.slope + arm.tilt
    when = hole.drill_start_s
    viol: list[Violation] = []
    if ps.enabled:
        tol = ps.tolerances
        if resp.deflection > tol.sheet_deflection:
            viol.append(Violation(when, f"hole {hole.id}", f"the sheet deflects {resp.deflection:.3f} mm under the "
                                  f"{thrust.force:.0f} N thrust, more than {tol.sheet_deflection:g} mm "
                                  "(physics.tolerances.sheet_deflection_mm)", "physics"))
        if normality > norm_lim:
            viol.append(Violation(when, f"hole {hole.id}", f"normality error {math.degrees(normality):.3f} deg "
                                  f"(sheet slope {math.degrees(resp.slope):.3f} + arm tilt "
                                  f"{math.degrees(arm.tilt):.3f}) exceeds {math.degrees(norm_lim):g} deg "
                                  "(physics.tolerances.normality_deg)", "physics"))
        if arm.lateral > lat_lim:
            viol.append(Violation(when, f"hole {hole.id}", f"the arm gives {arm.lateral:.3f} mm across the drill "
                                  f"axis under the thrust, more than {lat_lim:g} mm "
                                  "(physics.tolerances.arm_lateral_mm)", "physics"))
        for c in cups:
            if not c.holds:
                viol.append(Violation(when, f"hole {hole.id}", f"support {c.support}'s cup cannot hold: margin "
                                      f"{c.margin:.2f} < 1 (the head pushes {c.reaction:.1f} N, the cup holds "
                                      f"{c.holding:.1f} N)", "physics"))
    return HoleFigures(hole.id, when, thrust, resp.deflection, resp.slope, sag, arm, normality, tuple(cups),
                       resp.edge_reaction + g_edge, tuple(viol))


def _r(x: float) -> float:
    v = round(float(x), DIGITS)
    return 0.0 if v == 0.0 else v


def _worst(holes: tuple[HoleFigures, ...], key: str) -> tuple[float, str]:
    best = max(holes, key=lambda h: getattr(h, key) if key != "lateral" else h.arm.lateral)
    return (best.arm.lateral if key == "lateral" else getattr(best, key)), best.hole


def physics_block(result: PhysicsResult) -> MP.PhysicsBlock:
    """The result as plan.json's ``physics`` block."""
    ps, plate = result.settings, result.plate
    holes = []
    for h in result.holes:
        heads = [MP.HeadHold(support=c.support, reaction_n=_r(c.reaction), holding_n=_r(c.holding),
                             margin=None if math.isinf(c.margin) else _r(c.margin), holds=c.holds) for c in h.cups]
        holes.append(MP.HolePhysics(
            id=h.hole, thrust_n=_r(h.thrust.force), torque_n_mm=_r(h.thrust.torque),
            sheet_deflection_mm=_r(h.deflection), sheet_slope_rad=_r(h.slope), gravity_sag_mm=_r(h.sag),
            arm_axial_mm=_r(h.arm.axial), arm_lateral_mm=_r(h.arm.lateral), arm_tilt_rad=_r(h.arm.tilt),
            normality_error_rad=_r(h.normality), edge_reaction_n=_r(h.edge_reaction), heads=heads,
            ok=not h.violations))
    d, dh = _worst(result.holes, "deflection")
    n, nh = _worst(result.holes, "normality")
    la, lh = _worst(result.holes, "lateral")
    s, sh = _worst(result.holes, "sag")
    margins = [(c.margin, h.hole) for h in result.holes for c in h.cups if not math.isinf(c.margin)]
    m, mh = min(margins) if margins else (None, None)
    thrust_model = ("given in the workcell (physics.thrust_n)" if ps.thrust is not None else
                    "feed force of the specific-cutting-force model, 0.5 kc (D/2) fn sin(kappa)")
    info = MP.PhysicsInfo(
        plate="Kirchhoff plate, scikit-fem, Morley triangles on the sheet's outline; the edge "
              f"{ps.edge.value}; each engaged head a rigid patch of its cup, clamped (w = 0 at its nodes, dw/dn = 0 "
              "on its edges), the mesh fitted to every cup",
        element="morley", mesh_size_mm=_r(ps.mesh_size), unknowns=plate.unknowns, edge=ps.edge.value,
        material=ps.material.name, youngs_modulus_mpa=_r(ps.material.youngs_modulus), poisson=_r(ps.material.poisson),
        density_kg_m3=_r(ps.material.density * 1e12), thickness_mm=_r(plate.thickness), thrust_model=thrust_model,
        spindle_speed_rpm=_r(ps.drill.spindle_speed * 60.0), point_angle_rad=_r(ps.drill.point_angle),
        cup_vacuum_kpa=_r(ps.cup.vacuum * 1e3), cup_safety_factor=_r(ps.cup.safety_factor),
        joint_stiffness_nm_rad=[_r(k * 1e-3) for k in ps.arm.joint_stiffness], support_sets=result.support_sets,
        limits=LIMITS)
    return MP.PhysicsBlock(
        model=info,
        tolerances=MP.PhysicsTolerances(sheet_deflection_mm=_r(ps.tolerances.sheet_deflection),
                                        normality_rad=None if math.isinf(result.normality_limit)
                                        else _r(result.normality_limit),
                                        arm_lateral_mm=None if math.isinf(result.lateral_limit)
                                        else _r(result.lateral_limit)),
        holes=holes,
        worst=MP.PhysicsWorst(sheet_deflection_mm=_r(d), sheet_deflection_hole=dh, normality_error_rad=_r(n),
                              normality_error_hole=nh, arm_lateral_mm=_r(la), arm_lateral_hole=lh,
                              gravity_sag_mm=_r(s), gravity_sag_hole=sh,
                              cup_margin=None if m is None else _r(m), cup_margin_hole=mh))


def refusal(result: PhysicsResult) -> InfeasibleError | None:
    """The one-line refusal of a plan whose hole is outside the tolerances (None: every hole within)."""
    bad = result.violations
    if not bad:
        return None
    holes = sorted({v.what.removeprefix("hole ") for v in bad})
    more = f" (and {len(bad) - 1} more, on {len(holes)} holes)" if len(bad) > 1 else ""
    return InfeasibleError(f"{bad[0].what}: {bad[0].reason}{more}", holes, "process physics",
                           {"physics": [str(v) for v in bad[:50]]})


#: The reasons of the violations that heads held closer to the hole can mend (the sheet's give;
#: not the arm's, nor a cup's hold): the starts of the texts :func:`_hole_figures` writes.
SHEET_GIVE_REASONS = ("the sheet deflects", "normality error")


def sheet_give_only(exc: InfeasibleError) -> bool:
    """Whether ``exc`` is :func:`refusal`'s, every violation of it one of the sheet's give
    (pipeline/assemble.make_plan then plans again with the heads held closer)."""
    found = [v.split(": ", 2)[-1] for v in exc.details.get("physics", [])]
    return (exc.constraint == "process physics" and bool(found)
            and all(any(r in v for r in SHEET_GIVE_REASONS) for v in found))


#: :func:`verdict`'s answer: the plan's physics block, or the refusal (both None: physics off).
Verdict = tuple[MP.PhysicsBlock | None, InfeasibleError | None]


def verdict(problem: Problem, plan: M.PlanFile) -> Verdict:
    """:func:`evaluate_plan`'s answer as small values, the refusal returned rather than raised: what
    a worker process evaluating the physics beside the plan's checks sends back (a few hundred kB
    for 1000 holes; the result itself holds the plate and its factorisations), and what
    :func:`with_physics` raises only after the checks have passed."""
    if not problem.workcell.physics.enabled:
        return None, None
    try:
        result = evaluate_plan(problem, plan)
    except InfeasibleError as exc:  # (the sheet not held against rigid motion)
        return None, exc
    bad = refusal(result)
    return (None, bad) if bad is not None else (physics_block(result), None)


def with_physics(problem: Problem, plan: M.PlanFile, result: PhysicsResult | Verdict | None = None) -> M.PlanFile:
    """The plan with its ``physics`` block (unchanged when the workcell turns physics off);
    ``result``: :func:`evaluate_plan` of this plan's supports, holes and samples, or its
    :func:`verdict`, when it ran already (beside the plan's checks).

    Raises:
        InfeasibleError: a hole outside the tolerances or a cup that cannot hold, in one line naming
            the hole and the figure.
    """
    if not problem.workcell.physics.enabled:
        return plan
    if isinstance(result, tuple):
        block, bad = result
    else:
        if result is None:
            result = evaluate_plan(problem, plan)
        bad = refusal(result)
        block = physics_block(result) if bad is None else None
    if bad is not None:
        raise bad
    assert block is not None
    return plan.model_copy(update={"physics": block})


__all__ = ["SHEET_GIVE_REASONS", "HoleFigures", "PhysicsResult", "engaged_patches", "evaluate_plan", "physics_block", "refusal", "sheet_give_only", "verdict", "with_physics",
           "sheet_plate"]
