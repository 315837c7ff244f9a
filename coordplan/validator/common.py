"""What every rule shares: the slacks of compared numbers, the plan read through its typed model,
and the violation of a plan that leaves out a field a check needs (rule ``plan format``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
from pydantic import ValidationError

from coordplan.planfile.model import PlanFile, SampledTrajectory, first_error, plain_numbers
from coordplan.violation import Violation

#: Slack for times compared across the file (they are written to 1e-9 s) [s].
TIME_SLACK_S = 1e-6


#: Slack for joint limits and eta [rad].
ANGLE_SLACK_RAD = 1e-7


#: Slack on joint speeds between samples [fraction of the limit] (assumption: chord speeds of
#: samples written to 1e-9 rad over a 4 ms period err by ~1e-6 of a rad/s limit; 1e-3 is far above).
SPEED_SLACK = 1e-3


#: Samples checked at once for steps and speeds (assumption: keeps temporaries near 20 MB).
VALIDATE_CHUNK_SAMPLES = 200_000


#: Slack for distances [mm].
LENGTH_SLACK_MM = 1e-6


#: Velocity step the joints' acceleration limits must cover beyond their continuous motion [s]
#: (assumption, docs/timing.md: the paper's constant speed starts from rest instantly, a step a
#: controller takes up over two 4 ms periods; the planner's own checks allow the same).
VELOCITY_STEP_ALLOWANCE_S = 0.008


#: The rule of a violation that says the plan cannot be checked: a field the model refuses or that
#: a check needs and the plan leaves out.
PLAN_FORMAT = "plan format"


def as_plan_file(plan: PlanFile | Mapping[str, Any]) -> PlanFile | Violation:
    """``plan`` as the typed model: a PlanFile as it is; a plan-file dict read once with
    ``PlanFile.model_validate`` (inline samples first made numpy arrays, so that the model does
    not check them one number at a time); a dict the model refuses as one violation naming the
    first field that does not fit."""
    if isinstance(plan, PlanFile):
        return plan
    try:
        return PlanFile.model_validate(_samples_as_arrays(plan))
    except ValidationError as exc:
        where, _, why = first_error(exc).partition(": ")
        return Violation(None, where, why, rule=PLAN_FORMAT)


def _samples_as_arrays(plan: Any) -> Any:
    """``plan`` with its inline trajectory columns (t, q, qd, qdd) as float arrays, their shapes
    then checked by the validator as for samples in memory; a trajectory whose columns do not all
    convert is left as it is, for the model to name."""
    try:
        tr = plan["robot"]["trajectory"]
        if "file" in tr:
            return plan
        cols = {k: np.asarray(v, dtype=float) for k, v in tr.items() if k in SampledTrajectory.model_fields
                and v is not None and plain_numbers(v)}  # others (a "0.5", a true) left for the model to refuse
        return {**plan, "robot": {**plan["robot"], "trajectory": {**tr, **cols}}}
    except (KeyError, TypeError, ValueError, AttributeError):
        return plan


def missing_field(exc: MissingField) -> Violation:
    """The violation of a plan that leaves out a field a check needs (the model leaves it optional)."""
    return Violation(None, exc.field, exc.reason, rule=PLAN_FORMAT)


_T = TypeVar("_T")


class MissingField(ValueError):
    """A plan leaves out a field that the model leaves optional (a hand-made or older file) and a
    check needs, or gives one the checks cannot use (a degenerate outline, a pin not on the
    bench); the validator's entry points report it as a violation naming the field."""

    def __init__(self, field: str, reason: str = "missing: the validator needs it") -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {self.reason}")


def require(value: _T | None, name: str) -> _T:
    """``value``, a field the model leaves optional but a check needs (dotted ``name``).

    Raises:
        MissingField: the plan leaves it out.
    """
    if value is None:
        raise MissingField(name)
    return value
