"""The planner's own clearance check of timed motion: every sample's arm bodies above the sheet,
and the drill bit's tip above it by the bit clearance (a joint-space move between two approach
points over a crowned skin can dip the tip into it).

The validator repeats the check independently with coal (``coordplan.validator``); this one
decides, while timing, whether a Ruckig move may replace the NLP's path, and refuses a trajectory
before it is written.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordplan.kinematics.clearance import lowest_points
from coordplan.problem.job import Problem

#: Samples checked at once (assumption: bounds the temporaries to ~100 MB; a 1000-hole paper plan
#: has 1.9 million samples, which at once took 5 GB).
CHUNK_SAMPLES = 50_000


def thinned(Q: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Indices of the samples ``Q`` (K, 6) that keep consecutive kept samples at most about
    ``step`` (6,) apart in every joint [rad]: a sample is kept when the largest joint travel since
    the last kept one, in units of its step, reaches 1 (the first and last always). A move whose
    samples are already ``step`` apart keeps every sample.

    The travel is measured sample to sample, so a move that turns back is followed, never cut
    short.
    """
    Q = np.atleast_2d(Q)
    if len(Q) <= 2:
        return np.arange(len(Q))
    inc = (np.abs(np.diff(Q, axis=0)) / step).max(axis=1)  # each sample's largest joint step, in steps
    travel = np.concatenate([[0.0], np.cumsum(inc)])
    keep = np.flatnonzero(np.diff(np.floor(travel)) > 0) + 1  # the first sample past each whole step
    keep = np.union1d(keep, keep - 1)  # and the one before it: no kept gap is longer than one step
    return np.union1d(keep, [0, len(Q) - 1]).astype(int)


@dataclass(frozen=True)
class ClearanceCheck:
    """Clearance of sampled configurations against the sheet's surface.

    Attributes:
        problem: The problem (its sheet surface, robot and collision clearance).
    """

    problem: Problem

    def margins(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per sample: the smallest height of a body's lowest point above the sheet minus the
        clearance [mm], and the index of that body's check disc."""
        Q = np.atleast_2d(Q)
        if len(Q) > CHUNK_SAMPLES:
            parts = [self.margins(Q[k:k + CHUNK_SAMPLES]) for k in range(0, len(Q), CHUNK_SAMPLES)]
            return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
        chain = self.problem.workcell.robot.chain
        surf = self.problem.sheet.surface
        low, _ = lowest_points(chain, Q)  # K x 3 x P
        h = surf.height(low[:, 0, :], low[:, 1, :])
        m = low[:, 2, :] - h - self.problem.workcell.collision.clearance
        return m.min(axis=1), m.argmin(axis=1)

    def bit_margins(self, Q: np.ndarray) -> np.ndarray:
        """Per sample: the bit's lowest point (its tip face's rim) above the sheet under the tip,
        minus the bit clearance [mm]."""
        from coordplan.kinematics.casadi_fk import map_fk

        Q = np.atleast_2d(Q)
        if len(Q) > CHUNK_SAMPLES:
            return np.concatenate([self.bit_margins(Q[k:k + CHUNK_SAMPLES]) for k in range(0, len(Q), CHUNK_SAMPLES)])
        robot = self.problem.workcell.robot
        p, axis = map_fk(robot.chain, Q)
        rim = robot.tool.bit_radius * np.sqrt(np.maximum(0.0, 1.0 - axis[:, 2] ** 2))
        h = self.problem.sheet.surface.height(p[:, 0], p[:, 1])
        return p[:, 2] - rim - h - self.problem.workcell.collision.bit_clearance

    def body_name(self, k: int) -> str:
        """The body of check disc ``k``."""
        return lowest_points(self.problem.workcell.robot.chain, np.array(self.problem.workcell.robot.home))[1][k].body

    def clear(self, Q: np.ndarray) -> bool:
        """Every sample clear: the arm's bodies, and the bit (the move is outside any stroke)."""
        return bool(self.margins(Q)[0].min() >= 0.0) and bool(self.bit_margins(Q).min() >= 0.0)


__all__ = ["ClearanceCheck"]
