"""The frames of the page: the plan's samples down-sampled and packed.

Kept: the sample nearest each instant of a ``rate_hz`` grid over the plan, and the samples at every
segment's start and end and at the least-clearance instant, so the page stops exactly where a
stroke begins or ends. Packed as little-endian binary, base64 in the page: t as float64 [s] and q
as float32 [rad] (7e-8 rad at most for |q| < 2 pi: 0.2 um at the NS16's 1.6 m reach, far below a
pixel). The page interpolates q linearly between frames. A plan too long for ``max_frames`` is kept
at the rate that fits (the segment ends all kept), and the page says so.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass

import numpy as np

from coordplan.planfile.model import PlanFile
from coordplan.view.settings import ViewSettings


@dataclass(frozen=True)
class Frames:
    """The kept samples.

    Attributes:
        t: (n,) times [s].
        q: (n, 6) joint angles [rad].
        rate_hz: The grid's rate actually used [Hz] (below the settings' when max_frames bound it).
        samples: How many samples the plan has [-].
    """

    t: np.ndarray
    q: np.ndarray
    rate_hz: float
    samples: int

    def packed(self) -> dict[str, object]:
        """JSON-ready: counts, the rate, and t (float64) and q (float32, row by row) as base64."""
        return {"count": len(self.t), "rate_hz": self.rate_hz, "samples": self.samples,
                "t": base64.b64encode(np.ascontiguousarray(self.t, dtype="<f8").tobytes()).decode("ascii"),
                "q": base64.b64encode(np.ascontiguousarray(self.q, dtype="<f4").tobytes()).decode("ascii")}


def select(t: np.ndarray, q: np.ndarray, keep_times: np.ndarray, settings: ViewSettings) -> Frames:
    """The frames of samples (t (N,) [s] ascending, q (N, 6) [rad]): a ``rate_hz`` grid (lower when
    the frames would pass ``max_frames``), and the samples nearest ``keep_times`` [s]."""
    n = len(t)
    keep = np.unique(_nearest(t, np.asarray(keep_times, dtype=float)))
    span = float(t[-1] - t[0])
    room = max(settings.max_frames - len(keep), 2)
    rate = min(settings.rate_hz, (room - 1) / span) if span > 0 else settings.rate_hz
    grid = np.linspace(t[0], t[-1], max(2, int(span * rate) + 1)) if span > 0 else t[:1]
    idx = np.unique(np.concatenate([_nearest(t, grid), keep, [0, n - 1]]))
    return Frames(t=t[idx], q=q[idx], rate_hz=float(rate), samples=n)


def _nearest(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Index of the sample nearest each x (ties: the later sample, which owns a shared instant)."""
    i = np.clip(np.searchsorted(t, x), 1, len(t) - 1)
    left = np.abs(x - t[i - 1]) < np.abs(t[i] - x)
    return np.where(left, i - 1, i).astype(int)


def plan_frames(plan: PlanFile, settings: ViewSettings) -> Frames:
    """The frames of a loaded plan (its samples in memory)."""
    s = plan.samples()
    t, q = s["t"], s["q"]
    keep = [x for seg in plan.segments or [] for x in (seg.start_s, seg.end_s)]
    if plan.clearance is not None:  # the least-clearance instants, overall and per obstacle kind
        keep += [c.time_s for c in (plan.clearance, *plan.clearance.by_obstacle.values()) if c.time_s is not None]
    return select(t, q, np.asarray(keep, dtype=float), settings)
