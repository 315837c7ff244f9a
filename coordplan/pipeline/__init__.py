"""The planning pipeline: every stage in order, from a problem to a validated plan.

``make_plan`` (assemble.py) orders the holes (order.py; fixture_order.py searches orders by the
fixture's makespan), solves the manipulator path, times it, places the supports, plans the
fixture's goals and moves globally (global_schedule.py) and joins both in the time plan; the
plan it returns has passed the independent validator (coordplan.validator). ``screen`` gives
``coordplan check`` the per-hole refusals the planners would find, without planning.

The names below load their modules on first use (as coordplan.manipulator's), so importing a
light submodule (``defaults``, the command line's) does not load the planners and their solvers:
``coordplan --help``, ``validate``, ``export``, ``view`` and ``report`` start without them
(tests/test_startup.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from coordplan.lazy import lazy_names

if TYPE_CHECKING:
    from coordplan.pipeline.assemble import PlanBundle, make_plan
    from coordplan.pipeline.settings import PlanSettings

_WHERE = {"PlanBundle": "assemble", "make_plan": "assemble", "PlanSettings": "settings"}

__all__ = ["PlanBundle", "PlanSettings", "make_plan"]

__getattr__, __dir__ = lazy_names(__name__, _WHERE, __all__, globals())
