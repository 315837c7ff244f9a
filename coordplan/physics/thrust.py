"""The drilling thrust: the feed force of a twist drill from the specific-cutting-force model.

Sandvik Coromant's feed-force estimate for a two-lip drill (Sandvik Coromant, "Drilling
formulas and definitions"; the kc model of Kienzle):

    f_n = v_f / n                    feed per revolution [mm/rev] (v_f the tool feed [mm/s], n [rev/s])
    h   = (f_n / 2) sin(kappa_r)     chip thickness of one lip [mm], kappa_r = point angle / 2
    k_c = k_c1 h^(-m_c)              specific cutting force [N/mm^2]
    F_f = 0.5 k_c (D / 2) f_n sin(kappa_r)   feed force (thrust) [N]

The chisel edge's share is not in this estimate (ASSUMPTION: a split-point drill, whose chisel
edge is thinned to a few percent of the thrust).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coordplan.problem.physics import Drill, Material


@dataclass(frozen=True)
class Thrust:
    """One hole's drilling thrust and the figures behind it.

    Attributes:
        force: Feed force along the drill axis [N].
        feed_per_rev: Feed per revolution [mm/rev] (0 when the thrust was given).
        chip_thickness: One lip's chip thickness [mm] (0 when given).
        kc: Specific cutting force [N/mm^2] (0 when given).
        torque: Drilling torque [N mm]: Sandvik's M_c = D^2 f_n k_c / 8 (0 when given).
        source: ``model`` or ``workcell``.
    """

    force: float
    feed_per_rev: float
    chip_thickness: float
    kc: float
    torque: float
    source: str


def drilling_thrust(drill: Drill, material: Material, diameter: float, feed: float,
                    given: float | None = None) -> Thrust:
    """The thrust of ``drill`` in ``material`` for a hole of ``diameter`` [mm] at tool feed
    ``feed`` [mm/s]; ``given`` [N] replaces the model (the workcell's thrust)."""
    if given is not None:
        return Thrust(float(given), 0.0, 0.0, 0.0, 0.0, "workcell")
    d = drill.diameter if drill.diameter is not None else diameter
    fn = feed / drill.spindle_speed
    sin_k = math.sin(drill.point_angle / 2.0)
    h = 0.5 * fn * sin_k
    kc = material.kc1 * h ** (-material.mc)
    force = 0.5 * kc * (d / 2.0) * fn * sin_k
    torque = d**2 * fn * kc / 8.0
    return Thrust(force, fn, h, kc, torque, "model")


__all__ = ["Thrust", "drilling_thrust"]
