"""The defaults the command line shows before anything is planned, in a module of their own: the
command line reads them without loading the planners (coordplan/pipeline/__init__.py)."""

from __future__ import annotations

#: The time limit of ``coordplan plan`` and ``coordplan.plan()`` unless given [s]; None: no limit.
#: No limit by default, so that the same inputs give the same plan, byte for byte, whatever else the
#: machine is doing: a wall-clock limit lets the machine's load decide how far the order search
#: gets (docs/speed.md: on random_25_s2 at load 7, 60 s cut the search and the plan came out 7.3 %
#: longer). ``--time-limit 60`` (measured: the search then runs to its own limits on an idle
#: 2-core machine) bounds a user's wait instead.
DEFAULT_TIME_LIMIT_S: float | None = None

__all__ = ["DEFAULT_TIME_LIMIT_S"]
