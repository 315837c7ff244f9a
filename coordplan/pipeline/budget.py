"""The plan's time budget (issue 27): ``--time-limit`` / ``time_limit_s`` bounds the whole plan.

The first order's plan always runs to the end (without it there is nothing to return); what the
budget bounds is the optional work after it: the fixture-aware order search and the exact plans
of the orders that might beat the first one. Each of those runs only while what is left covers
its expected cost (measured on this very run: the first plan's stages for an exact plan, the
average estimate so far for an estimate) plus the finishing reserve (sampling the trajectory and
validating the plan). The budget's use, phase by phase, goes into the plan's diagnostics
(``diagnostics.order.budget``).

Wall time, not deterministic time: a user's limit is in seconds of their clock. When the budget
does not bind, every choice is made by deterministic limits (CP-SAT's deterministic time, the
search's estimate count) and the same job gives the same plan; when it binds, the diagnostics
say where the search stopped.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

#: The finishing work (sampling the trajectory, the planner's checks of the samples, the
#: validator) is reserved as this share of the first plan's stage time [-] (assumption, from the
#: profiles of docs/speed.md: sampling plus validation took 0.12 of the stages before them on
#: random_25_s2 in fast mode, 0.45 on paper_close_even in paper mode; 0.6 keeps a margin).
FINISH_SHARE = 0.6


@dataclass
class Budget:
    """Wall-clock budget of one plan.

    Attributes:
        limit_s: The whole plan's limit [s] (None: no limit).
        t0: ``time.perf_counter()`` at the start of the plan [s].
        spent: Seconds spent per phase, in the order the phases ran [s].
        skipped: One line per piece of optional work the budget did not allow.
        reserve_s: Seconds kept for the finishing work (set once the first plan's stage time is
            known) [s].
    """

    limit_s: float | None
    t0: float = field(default_factory=time.perf_counter)
    spent: dict[str, float] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)
    reserve_s: float = 0.0

    def elapsed(self) -> float:
        """Seconds since the plan started [s]."""
        return time.perf_counter() - self.t0

    def left(self) -> float:
        """Seconds left before the limit, net of the finishing reserve [s] (inf: no limit)."""
        if self.limit_s is None:
            return math.inf
        return self.limit_s - self.elapsed() - self.reserve_s

    def allows(self, need_s: float) -> bool:
        """True when ``need_s`` more seconds fit before the limit (and the finishing reserve)."""
        return need_s <= self.left()

    def deadline(self) -> float:
        """The ``time.perf_counter()`` value by which optional work must end (inf: no limit)."""
        return self.t0 + (math.inf if self.limit_s is None else self.limit_s - self.reserve_s)

    def charge(self, phase: str, seconds: float) -> None:
        """Add ``seconds`` to ``phase``'s account."""
        self.spent[phase] = self.spent.get(phase, 0.0) + seconds

    def skip(self, what: str) -> None:
        """Record optional work the budget did not allow."""
        self.skipped.append(what)

    def summary(self) -> dict[str, Any]:
        """The plan's ``diagnostics.order.budget`` block; its wall-clock figures (rounded to 1e-9 s)
        under ``timings_s``, which the plan file keeps apart from plan.json (timings.json)."""
        return {"time_limit_s": self.limit_s, "skipped": list(self.skipped),
                "rule": ("the first order is planned in full; the order search and the exact plans of other orders "
                         "run while the time left covers their expected cost and the finishing reserve "
                         f"({FINISH_SHARE:g} x the first plan's stage time)"),
                "timings_s": {"spent": {k: round(v, 9) for k, v in self.spent.items()},
                              "finish_reserve": round(self.reserve_s, 9),
                              "elapsed_before_finish": round(self.elapsed(), 9)}}


__all__ = ["FINISH_SHARE", "Budget"]
