"""The plan model's building blocks: the base blocks (frozen, finite numbers, strict), the sized
vectors and bounded joint limits they use, and the two enums (timing mode, segment kind).
"""

from __future__ import annotations

import enum
from typing import Annotated

from annotated_types import Len
from pydantic import BaseModel, ConfigDict, Field

Vec3 = Annotated[list[float], Len(3, 3)]


Vec2 = Annotated[list[float], Len(2, 2)]


Range = Annotated[list[float], Len(2, 2)]


Row4 = Annotated[list[float], Len(4, 4)]


Mat4 = Annotated[list[Row4], Len(4, 4)]


Joint6 = Annotated[list[float], Len(6, 6)]


Pin = Annotated[list[int], Len(2, 2)]


Pins3 = Annotated[list[Pin], Len(3, 3)]


NonNeg = Annotated[float, Field(ge=0)]


Pos = Annotated[float, Field(gt=0)]


#: Plausibility bounds of a joint's limits in a plan file [rad/s, rad/s^2, rad/s^3] (assumption: far
#: above any six-axis arm's; the NS16's are at most 9.6 rad/s, 10.5 rad/s^2 and 105 rad/s^3,
#: problems/workcell_default.toml): a file claiming more was edited or damaged, and a limit of
#: 1e308 would let any motion pass the validator.
MAX_JOINT_SPEED_RAD_S = 50.0


MAX_JOINT_ACCELERATION_RAD_S2 = 1000.0


MAX_JOINT_JERK_RAD_S3 = 1e5


Speed = Annotated[float, Field(gt=0, le=MAX_JOINT_SPEED_RAD_S)]


Acceleration = Annotated[float, Field(gt=0, le=MAX_JOINT_ACCELERATION_RAD_S2)]


Jerk = Annotated[float, Field(gt=0, le=MAX_JOINT_JERK_RAD_S3)]


class Block(BaseModel):
    # Every number of the plan itself is finite: NaN compares false with everything and would
    # pass any check (a NaN joint limit is no limit), so the model refuses it by name.
    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False, strict=True)


class Evidence(Block):
    """A block of solver evidence: its figures may be NaN or infinite (an objective that diverged,
    a clearance never measured), which says something; nothing is checked against them."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=True, strict=False)


class Mode(str, enum.Enum):
    """How the robot travels between holes (coordplan.timing.settings.Mode)."""

    PAPER = "paper"
    FAST = "fast"


class SegmentKind(str, enum.Enum):
    """Kinds of robot segments."""

    HOME_MOVE = "home-move"
    TRANSFER = "transfer"
    STROKE = "stroke"
