"""The independent validator: re-checks a plan file from its contents alone (and Pinocchio and coal,
from the DH table and bodies written in the file), never the planner's intermediate results.

It imports only the plan file's typed model (coordplan.planfile.model), ``coordplan.violation`` and
libraries; no planning stage (an import-linter contract in pyproject.toml holds this). Its rules,
grouped by what they check:

- ``file``: the file itself (rigid transforms, the hole lists, the segment table);
- ``motion``: the robot's motion from the samples (limits, eta, speeds, accelerations, qd/qdd);
- ``strokes``: each hole's stroke (axis, normal, depth, approach, feed);
- ``collision``: every arm body against the sheet, bench and agents at every sample
  (``obstacles``, ``surface``, ``geometry`` and ``chain`` build what it measures);
- ``fixture``: the fixture's rules (``fixture_support``, ``fixture_steps``, ``fixture_motion``).

``plan.validate_plan`` runs them all; a plan is valid when it returns no violation.
"""

from coordplan.validator.collision import CollisionReport
from coordplan.validator.fixture import check_fixture, fixture_violations
from coordplan.validator.fixture_common import RULES
from coordplan.validator.plan import validate_plan, validate_plan_report

__all__ = ["RULES", "CollisionReport", "check_fixture", "fixture_violations", "validate_plan", "validate_plan_report"]
