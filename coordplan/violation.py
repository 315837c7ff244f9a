"""The one shape of a broken rule: every check (the planner's trajectory checks, the validator, the
export's limit check) reports a list of these. A plain record: the validator shares this type with
the planner, never the code that finds a violation."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Violation:
    """One thing wrong with a plan: when [s] (None: not tied to a time), what it concerns, why, and
    (fixture rules) the name of the rule it breaks, printed last as ``[rule: NAME]``."""

    time: float | None
    what: str
    reason: str
    rule: str = ""

    def __str__(self) -> str:
        at = f"t = {self.time:.3f} s: " if self.time is not None else ""
        return f"{at}{self.what}: {self.reason}" + (f" [rule: {self.rule}]" if self.rule else "")


__all__ = ["Violation"]
