"""The head's hold: can the vacuum cup keep the sheet where the plate model says it must pull?

The drill pushes the sheet down onto the heads (the cup takes that in compression, no vacuum
needed); the vacuum must hold where the plate pulls away from a head: a negative reaction, e.g.
the far head of a sheet levered about the near one, or the drilling torque's friction demand.
A cup holds when

    F_hold = A p / SF >= max(0, -R)              (R: the head's upward reaction on the sheet [N])
    mu (A p + max(0, R)) / SF >= M / r_in        (M: the drilling torque [N mm] of a hole whose
                                                  only support is this head, r_in the cup's inradius)

A the triangular cup's area, p the vacuum, SF the safety factor (coordplan.problem.physics.Cup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coordplan.problem.physics import Cup


@dataclass(frozen=True)
class CupHold:
    """One engaged head's hold at one hole.

    Attributes:
        support: The support's index in the plan.
        reaction: The head's upward force on the sheet under gravity and thrust [N] (negative: the
            cup must pull).
        holding: What the cup may hold, A p / SF [N].
        margin: holding / demand [-] (inf: nothing to hold); below 1 the cup cannot hold.
        holds: margin >= 1.
    """

    support: int
    reaction: float
    holding: float
    margin: float
    holds: bool


def cup_area(side: float) -> float:
    """Area of the equilateral triangular cup of ``side`` [mm] -> [mm^2]."""
    return math.sqrt(3.0) / 4.0 * side**2


def cup_hold(cup: Cup, side: float, support: int, reaction: float, torque_share: float = 0.0) -> CupHold:
    """The hold of a cup of ``side`` [mm] whose head pushes ``reaction`` [N] up on the sheet, and
    that must resist ``torque_share`` [N mm] of the drilling torque by friction."""
    area = cup_area(side)
    suction = area * cup.vacuum
    holding = suction / cup.safety_factor
    pull = max(0.0, -reaction)
    margin = holding / pull if pull > 0 else math.inf
    if torque_share > 0:
        r_in = side / (2.0 * math.sqrt(3.0))
        grip = cup.friction * (suction + max(0.0, reaction)) / cup.safety_factor
        margin = min(margin, grip * r_in / torque_share)
    return CupHold(support, float(reaction), float(holding), float(margin), bool(margin >= 1.0))


__all__ = ["CupHold", "cup_area", "cup_hold"]
