"""The validator's entry points: every rule over a plan file (the typed model or a plan-file dict)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from coordplan.planfile.model import PlanFile, TrajectoryRef
from coordplan.validator.chain import model_from_plan
from coordplan.validator.collision import CollisionReport, check_collisions
from coordplan.validator.common import (
    TIME_SLACK_S,
    MissingField,
    as_plan_file,
    missing_field,
)
from coordplan.validator.file import check_hole_lists, check_rigid, check_segments
from coordplan.validator.fixture import fixture_violations
from coordplan.validator.motion import check_accelerations, check_home, check_rates, check_samples
from coordplan.validator.strokes import check_strokes
from coordplan.violation import Violation


def validate_plan(plan: PlanFile | Mapping[str, Any]) -> list[Violation]:
    """Every violation found in ``plan`` (the typed model, or a plan-file dict; empty when valid)."""
    return validate_plan_report(plan)[0]


def validate_plan_report(plan: PlanFile | Mapping[str, Any]) -> tuple[list[Violation], CollisionReport | None]:
    """Every violation found in ``plan`` (the typed model, or a plan-file dict), and what the
    collision pass measured (None when the plan could not be checked)."""
    typed = as_plan_file(plan)
    if isinstance(typed, Violation):
        return [typed], None
    try:
        return _validate(typed)
    except MissingField as exc:
        return [missing_field(exc)], None


def _validate(plan: PlanFile) -> tuple[list[Violation], CollisionReport | None]:
    """:func:`validate_plan_report` on the typed model (MissingField when it leaves out a field a check needs)."""
    out: list[Violation] = []
    robot = plan.robot
    tr = robot.trajectory
    if isinstance(tr, TrajectoryRef):
        return [Violation(None, "robot.trajectory", f"the samples are not loaded (a reference to {tr.file}: read "
                          "the plan with load_plan)")], None
    try:
        t = np.asarray(tr.t, dtype=float)
        Q = np.asarray(tr.q, dtype=float)
        qd, qdd = (None if x is None else np.asarray(x, dtype=float) for x in (tr.qd, tr.qdd))
        rates = [x for x in (qd, qdd) if x is not None]
    except (TypeError, ValueError):
        return [Violation(None, "robot.trajectory", "t, q, qd and qdd must be numbers")], None
    if t.ndim != 1 or Q.ndim != 2 or Q.shape[1:] != (6,) or len(t) != len(Q) or len(t) < 2:
        return [Violation(None, "robot.trajectory", f"t must be one time per sample and q one row of 6 angles per "
                          f"sample, at least 2 (got shapes {t.shape} and {Q.shape})")], None
    if any(x.shape != Q.shape for x in rates):
        return [Violation(None, "robot.trajectory", f"qd and qdd must have q's shape {Q.shape}")], None
    for name, x in (("t", t), ("q", Q), *zip(("qd", "qdd"), rates)):
        if not np.all(np.isfinite(x)):
            i = int(np.argmax(~np.isfinite(x).reshape(len(x), -1).all(axis=1)))
            return [Violation(None, f"robot.trajectory.{name}", f"sample {i} is not finite")], None
    out += check_rigid(robot)
    out += check_hole_lists(plan)
    out += check_samples(robot, t, Q)
    out += check_accelerations(plan, t, Q)
    out += check_rates(robot, t, Q, qd, qdd)
    makespan = plan.makespan_s
    if abs(makespan - float(t[-1])) > TIME_SLACK_S:
        out.append(Violation(makespan, "makespan_s", f"differs from the trajectory's end {t[-1]:.6f} s"))
    out.extend(check_segments(plan, makespan, t, Q))
    lb = plan.diagnostics.lower_bound_s
    if lb is not None and lb > makespan + TIME_SLACK_S:
        out.append(Violation(None, "diagnostics.lower_bound_s", f"{lb:.6f} s is above the makespan "
                             f"{makespan:.6f} s: not a lower bound"))
    model, fid = model_from_plan(robot)
    out += check_home(robot, t, Q)
    out.extend(check_strokes(plan, t, Q, model, fid))
    collisions, report = check_collisions(plan, t, Q, Violation)
    out.extend(collisions)
    out.extend(fixture_violations(plan))
    return out, report
