"""The planning pipeline: every stage in order, from a problem to a validated plan.

``make_plan`` (assemble.py) orders the holes (order.py; fixture_order.py searches orders by the
fixture's makespan), solves the manipulator path, times it, places the supports, plans the
fixture's goals and moves globally (global_schedule.py) and joins both in the time plan; the
plan it returns has passed the independent validator (coordplan.validator). ``screen`` gives
``coordplan check`` the per-hole refusals the planners would find, without planning.
"""

from coordplan.pipeline.assemble import PlanBundle, make_plan
from coordplan.pipeline.settings import PlanSettings

__all__ = ["PlanBundle", "PlanSettings", "make_plan"]
