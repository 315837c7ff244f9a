"""Each segment's motion law as plan.json holds it (format 4): what timed the segment, enough to
compute its motion at any instant (coordplan/timing/motion.py rebuilds it; docs/plan_format.md).
"""

from __future__ import annotations

from typing import Annotated, Literal

from annotated_types import Len
from pydantic import Field, model_validator

from coordplan.planfile.blocks import Acceleration, Block, Jerk, Speed

#: Plausibility bounds of a motion law's numbers (assumption: far beyond any drilling cell's; a
#: law claiming more was edited or damaged, and 1e300 overflows its evaluation): a feed [mm/s], a
#: ramp's path acceleration [mm/s^2], TOPP-RA's path speed du/dt [1/s], a joint angle [rad], a
#: duration [s] (above a year), the shortest stretched duration [s], a path's arc length [mm or rad].
MAX_LAW_FEED_MM_S = 1e4


MAX_LAW_RAMP_MM_S2 = 1e6


MAX_LAW_PATH_SPEED_PER_S = 1e6


MAX_LAW_ANGLE_RAD = 100.0


MAX_LAW_DURATION_S = 1e8


MIN_LAW_STRETCHED_S = 1e-6


MAX_LAW_ARC_LENGTH = 1e9


LawAngle = Annotated[float, Field(ge=-MAX_LAW_ANGLE_RAD, le=MAX_LAW_ANGLE_RAD)]


LawJoints = Annotated[list[LawAngle], Len(6, 6)]


LawDuration = Annotated[float, Field(ge=0, le=MAX_LAW_DURATION_S)]


class JointPathLaw(Block):
    """A joint path q(s): the cubic spline through configurations ``q`` at arc lengths ``s`` (TCP
    arc length [mm] along a stroke or transfer; joint-space arc length [rad] along a home move)."""

    s: Annotated[list[Annotated[float, Field(ge=-MAX_LAW_ARC_LENGTH, le=MAX_LAW_ARC_LENGTH)]], Len(2)]
    q: Annotated[list[LawJoints], Len(2)]
    spline: Literal["not-a-knot", "natural"]


class FeedLaw(Block):
    """The TCP at ``feed_mm_s`` along ``path``; from or to rest through a ramp of constant path
    acceleration ``ramp_mm_s2`` where ``ramp_in`` / ``ramp_out`` (None: no ramps)."""

    law: Literal["feed"]
    path: JointPathLaw
    feed_mm_s: Annotated[float, Field(gt=0, le=MAX_LAW_FEED_MM_S)]
    ramp_mm_s2: Annotated[float, Field(gt=0, le=MAX_LAW_RAMP_MM_S2)] | None
    ramp_in: bool
    ramp_out: bool

    @model_validator(mode="after")
    def _ramps_named(self) -> FeedLaw:
        if self.ramp_mm_s2 is None and (self.ramp_in or self.ramp_out):
            raise ValueError("ramp_in or ramp_out is true but ramp_mm_s2 is null (no ramp acceleration)")
        return self


class HoldLaw(Block):
    """Standing at ``q`` for ``duration_s``."""

    law: Literal["hold"]
    q: LawJoints
    duration_s: LawDuration


class ToppraLaw(Block):
    """TOPP-RA's output along ``path`` over u = s / length: path speeds du/dt ``velocities`` [1/s] at
    ``gridpoints`` u, constant path acceleration between them."""

    law: Literal["toppra"]
    path: JointPathLaw
    gridpoints: Annotated[list[Annotated[float, Field(ge=0, le=1)]], Len(2)]
    velocities: Annotated[list[Annotated[float, Field(ge=0, le=MAX_LAW_PATH_SPEED_PER_S)]], Len(2)]
    duration_s: LawDuration


class RuckigLaw(Block):
    """Ruckig's rest-to-rest move of these inputs (at rest at both ends; Ruckig's defaults
    otherwise), computed again by Ruckig; ``ruckig_version``: the Ruckig that computed it."""

    law: Literal["ruckig"]
    q_start: LawJoints
    q_end: LawJoints
    max_velocity_rad_s: Annotated[list[Speed], Len(6, 6)]
    max_acceleration_rad_s2: Annotated[list[Acceleration], Len(6, 6)]
    max_jerk_rad_s3: Annotated[list[Jerk], Len(6, 6)]
    synchronization: Literal["time", "phase"]
    minimum_duration_s: LawDuration | None
    duration_s: LawDuration
    ruckig_version: str | None = None


class ChainLaw(Block):
    """``parts`` one after the other (a stroke: down, dwell, up)."""

    law: Literal["chain"]
    parts: Annotated[list[Annotated[FeedLaw | HoldLaw, Field(discriminator="law")]], Len(1)]


class StretchedLaw(Block):
    """``inner`` slowed down uniformly to ``duration_s`` (the retiming's last resort for a piece of
    no other kind: a paper-mode transfer or home move at the tool feed, a stroke's chain, as well
    as TOPP-RA and Ruckig pieces)."""

    law: Literal["stretched"]
    inner: Annotated[FeedLaw | ChainLaw | ToppraLaw | RuckigLaw, Field(discriminator="law")]
    duration_s: Annotated[float, Field(ge=MIN_LAW_STRETCHED_S, le=MAX_LAW_DURATION_S)]


#: A segment's motion law (coordplan/timing/motion.py rebuilds it).
MotionLaw = Annotated[FeedLaw | HoldLaw | ChainLaw | ToppraLaw | RuckigLaw | StretchedLaw, Field(discriminator="law")]
