"""All settings of one planning run, gathered (every stage keeps its own dataclass)."""

from __future__ import annotations

from dataclasses import dataclass, field

from coordplan.fixture.settings import FixtureSettings
from coordplan.manipulator.settings import PathSettings
from coordplan.pipeline.order import OrderSettings
from coordplan.problem.job import Order
from coordplan.timing.settings import Mode, TimingSettings

# The default time limit lives in pipeline/defaults.py (the command line reads it without the planners).


@dataclass(frozen=True)
class PlanSettings:
    """Settings of ``coordplan plan``: the stages' own settings and the trajectory's sampling.

    Attributes:
        assignment: ``round-robin`` (agents take supports in turn; the time plan is an LP) or
            ``milp`` (a MILP chooses which agent takes which support; the choice is re-planned
            exactly and kept only when its exact makespan is shorter).
        schedule: ``global`` (default: the joint model chooses every support's head and base pose
            together with the time plan, re-planned exactly and kept when shorter than turn by
            turn; schedule/joint.py) or ``turn`` (the fixture planner's turn-by-turn choice only).
        order: Overrides the job's ``order`` (keep the table's order, or sequence the holes);
            None: the job's own.
        ordering: How an ``optimize`` job is sequenced.
        time_limit_s: Bounds the whole plan [s] (pipeline/budget.py): the first order is always
            planned in full; the order search and the exact plans of other orders spend what is
            left. None (the default here; the CLI and ``coordplan.plan()`` use
            pipeline.defaults.DEFAULT_TIME_LIMIT_S): no limit, every search runs to its own
            deterministic limits.
        threads: Threads one plan may use [-], 1 or 2 (assumption: the 2 cores of the machines the
            planner is built on). 2 (default): the planner's own sample checks run beside the
            independent validator, and the order search estimates two orders at a time (the
            second in a worker process forked for the search, pipeline/side_by_side.py). 1: one
            thread, for a batch worker (coordplan/plant/), where the batch already runs one job per
            core and a second thread only takes a core from the other worker (docs/batch.md).
            The plan is the same either way (tests/test_threads.py); its timings differ, and so may
            the count of orders the search estimated (two at a time estimates one more order
            when an improvement is the first of its pair).
        physics_repairs: How many times a plan the process physics refuses for the sheet's give
            (its deflection or normality error at a hole: the heads too far from it) is planned
            again with the heads held closer [-] (assumption: 4 takes the default's 90 mm down to
            the 40 mm safe_d's neighbourhood; issue 28: a user's 150 mm was refused at 2.1 mm
            for a 2 mm limit, although closer heads were allowed).
        physics_repair_factor: Each repair's ``process.max_support_d_mm`` as a share of the one
            before [-] (assumption: 0.85; never below safe_d plus the placement's ring step).
    """

    path: PathSettings = field(default_factory=PathSettings)
    timing: TimingSettings = field(default_factory=TimingSettings)
    fixture: FixtureSettings = field(default_factory=FixtureSettings)
    assignment: str = "round-robin"
    schedule: str = "global"
    order: Order | None = None
    ordering: OrderSettings = field(default_factory=OrderSettings)
    time_limit_s: float | None = None
    threads: int = 2
    physics_repairs: int = 4
    physics_repair_factor: float = 0.85

    def __post_init__(self) -> None:
        if self.time_limit_s is not None:
            from coordplan.problem import checks

            checks.positive("--time-limit", self.time_limit_s)
        from coordplan.errors import ProblemError

        if not (isinstance(self.physics_repairs, int) and self.physics_repairs >= 0):
            raise ProblemError("physics_repairs", self.physics_repairs, "must be an integer >= 0")
        if not 0.0 < self.physics_repair_factor < 1.0:
            raise ProblemError("physics_repair_factor", self.physics_repair_factor, "must lie in (0, 1)")
        if self.threads not in (1, 2):
            raise ProblemError("threads", self.threads, "must be 1 or 2")
        if self.assignment not in ("round-robin", "milp"):
            raise ProblemError("--assignment", self.assignment, "must be 'round-robin' or 'milp'")
        if self.schedule not in ("global", "turn"):
            raise ProblemError("--schedule", self.schedule, "must be 'global' or 'turn'")

    @property
    def mode(self) -> Mode:
        """Timing mode."""
        return self.timing.mode
