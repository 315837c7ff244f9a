"""One root error for coordplan; every refusal is a subclass carrying its evidence.

Every message is one line that names the file, the item (hole id, field) and the reason, so
the command line can print it without a traceback.
"""

from __future__ import annotations

from typing import Any


class CoordplanError(Exception):
    """Root of every error coordplan raises on purpose."""

    def one_line(self) -> str:
        """The message on a single line (newlines folded)."""
        return " ".join(str(self).split())


class ProblemError(CoordplanError):
    """A problem, workcell or hole file holds a bad value.

    Attributes:
        field: Dotted path of the offending field, e.g. ``bench.pitch_mm`` or ``holes[H3].x_mm``.
        value: The value found (as read).
        reason: What is wrong, e.g. ``must be > 0``.
        source: The file it came from, when known.
    """

    def __init__(self, field: str, value: Any, reason: str, source: str | None = None) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        self.source = source
        super().__init__(self._render())

    def _render(self) -> str:
        where = f"{self.source}: " if self.source else ""
        shown = "" if self.value is _MISSING else f" = {_short(self.value)}"
        return f"{where}{self.field}{shown}: {self.reason}"

    def with_source(self, source: str) -> ProblemError:
        """The same error, naming the file it came from."""
        return ProblemError(self.field, self.value, self.reason, source)


#: A value longer than this in a message is cut (a whole table shown as the culprit) [characters].
MESSAGE_VALUE_CHARS = 80


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= MESSAGE_VALUE_CHARS else text[:MESSAGE_VALUE_CHARS - 3] + "..."


class _Missing:
    def __repr__(self) -> str:  # pragma: no cover - only shown in messages
        return "<missing>"


_MISSING: Any = _Missing()
MISSING = _MISSING


class InfeasibleError(CoordplanError):
    """The problem is well formed but cannot be planned.

    Attributes:
        culprits: Hole ids, waypoints or supports responsible.
        constraint: The constraint that cannot be met.
        details: Free-form evidence for diagnostics.json.
    """

    def __init__(
        self,
        message: str,
        culprits: list[str] | None = None,
        constraint: str = "",
        details: dict[str, Any] | None = None,
    ) -> None:
        self.culprits = list(culprits or [])
        self.constraint = constraint
        self.details = dict(details or {})
        super().__init__(message)


class SolverError(CoordplanError):
    """A numerical solver failed (iteration or time limit, library error)."""

    def __init__(self, solver: str, message: str, details: dict[str, Any] | None = None) -> None:
        self.solver = solver
        self.message = message
        self.details = dict(details or {})
        super().__init__(f"{solver}: {message}")

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickled as its own arguments (an error raised in a forked worker comes back as itself,
        not as a call to make again here)."""
        return type(self), (self.solver, self.message, self.details)


class PlanFileError(CoordplanError):
    """A plan file is missing, truncated or not in the documented format."""


class ValidationError(CoordplanError):
    """A plan failed validation; ``violations`` lists every problem found."""

    def __init__(self, violations: list[Any]) -> None:
        self.violations = list(violations)
        first = str(self.violations[0]) if self.violations else "no violations"
        more = f" (and {len(self.violations) - 1} more)" if len(self.violations) > 1 else ""
        super().__init__(f"plan invalid: {first}{more}")
