"""The one-call Python API: ``coordplan.plan``, ``coordplan.validate``, ``coordplan.load_plan``.

    import coordplan

    p = coordplan.plan("problems/paper_close_uneven.toml", mode="fast")
    print(p.makespan_s, p.holes[:3])
    p.write("out/")                     # plan.json, trajectory.npz, timings.json
    assert coordplan.validate("out/plan.json") == []
    yaml_text = p.export("ros2", rate_hz=125.0)

``coordplan.plan`` is this module's plain function, re-exported by the package. Everything here is
a thin layer over the stages (coordplan.pipeline.make_plan, coordplan.planfile.write_plan and
load_plan, coordplan.validator.validate_plan, coordplan.export); the command line does the same.
The module itself imports nothing heavy: each call imports the stages it needs.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from coordplan.pipeline.assemble import PlanBundle
    from coordplan.planfile.model import PlanFile
    from coordplan.plant.runner import BatchResult
    from coordplan.plant.study import StudyResult
    from coordplan.problem import Problem
    from coordplan.violation import Violation



@dataclass(frozen=True)
class Plan:
    """A validated plan: the typed plan (plan.json's model), and the stage results when planned in
    this process.

    Attributes:
        model: The plan (coordplan.planfile.model.PlanFile, docs/plan_format.md): ``plan.model.robot.home``,
            ``plan.model.supports[0].head_position``; its samples as numpy arrays in
            ``plan.model.robot.trajectory`` (t, q, qd, qdd).
        bundle: Every stage's result (path, timing, fixture, schedule) when planned here; None
            for a plan read from a file.
        source: The plan file it was read from, if any.
        wall_time_s: Planning wall time [s] (0 for a plan read from a file).
    """

    model: PlanFile
    bundle: PlanBundle | None = field(default=None, repr=False, compare=False)
    source: Path | None = None
    wall_time_s: float = 0.0

    @property
    def makespan_s(self) -> float:
        """End of the robot's last motion home [s]."""
        return self.model.makespan_s

    @property
    def robot_idle_s(self) -> float:
        """Total time the robot waits for the fixture [s]."""
        return self.model.robot_idle_s or 0.0

    @property
    def mode(self) -> str:
        """``paper`` or ``fast``."""
        return self.model.mode.value

    @property
    def holes(self) -> tuple[str, ...]:
        """Hole ids in drilling order."""
        return tuple(h.id for h in sorted(self.model.holes, key=lambda h: h.drill_start_s))

    @property
    def lower_bound_s(self) -> float:
        """A valid lower bound on the makespan [s] (diagnostics.lower_bound_s; 0, the trivial bound,
        for a file without one)."""
        lb = self.model.diagnostics.lower_bound_s
        return 0.0 if lb is None else lb

    def to_dict(self) -> dict[str, Any]:
        """The plan as a plain dict in plan.json's shape, a copy to edit (e.g. to break it on purpose
        and see ``coordplan.validate`` catch it)."""
        return self.model.to_dict()

    def write(self, out_dir: str | Path, csv: bool = False) -> list[Path]:
        """Write plan.json, trajectory.npz, timings.json (and trajectory.csv with ``csv``) into ``out_dir``."""
        from coordplan.planfile.io import write_plan

        return write_plan(Path(out_dir), self.model, {"total_s": self.wall_time_s} if self.wall_time_s else None,
                          csv=csv, packed=self.bundle.packed if self.bundle is not None and self.bundle.plan is self.model else None)

    def validate(self) -> list[Violation]:
        """Re-check the plan independently (the validator of ``coordplan validate``)."""
        from coordplan.validator import validate_plan

        return validate_plan(self.model)

    def export(self, format: str, path: str | Path | None = None, rate_hz: float | None = None) -> str:
        """The robot's motion for a controller: ``ros2`` (JointTrajectory YAML), ``pdl2`` (COMAU C5G
        program) or ``csv``; resampled at ``rate_hz`` [Hz] and checked against the limits when given.

        Returns:
            The text (also written atomically to ``path`` when given).

        Raises:
            ExportError: unknown format, a plan not planned here breaks a rule (the validator's
                first violation), or the resampled motion breaks a joint limit (named).
        """
        from coordplan.atomic import write_atomic
        from coordplan.export.from_plan import export_plan

        planned_here = self.bundle is not None and self.bundle.plan is self.model  # validated by make_plan
        text, _ = export_plan(self.model, format, rate_hz, "rate_hz", str(self.source) if self.source else None,
                              validate=not planned_here)
        if path is not None:
            write_atomic(Path(path), text)
        return text

    def view(self, path: str | Path) -> Path:
        """Write the plan's offline 3D page (one HTML file, docs/view.md) to ``path``; returns it.

        Raises:
            PlanFileError: the plan lacks what the view draws (its robot bodies, sheet, bench plate),
                naming the field.
        """
        from coordplan.atomic import write_atomic
        from coordplan.view import view_html

        text, _ = view_html(self.model)
        return write_atomic(Path(path), text)


def plan(problem: Problem | str | Path, mode: str = "fast", order: str | None = None, *,
         workcell: str | Path | None = None, seed: int = 0, period_s: float | None = None,
         schedule: str = "global", progress: Callable[[str], None] | None = None,
         time_limit_s: float | None | Literal["default"] = "default") -> Plan:
    """Plan both robots for a job and return the validated plan.

    Args:
        problem: A Problem, or the path of a job TOML (or of a hole CSV, with ``workcell``).
        mode: ``fast`` (Ruckig/TOPP-RA transfers) or ``paper`` (constant tool feed throughout, Eq. 12).
        order: ``keep`` the hole table's order or ``optimize`` it; None: the job's own ``order``.
        workcell: Workcell TOML for a hole CSV (or to override the job's).
        seed: Seed of SARSA's exploration (same inputs and seed: the same plan, byte for byte).
        period_s: Controller sampling period of the trajectory [s]; None: the default (4 ms).
        schedule: ``global`` (the joint CP-SAT model chooses the fixture's goals with the time plan,
            kept when shorter) or ``turn`` (turn by turn only).
        progress: Called with each stage's name as it starts.
        time_limit_s: Bounds the whole plan [s]: the first order is planned in full, the order
            search and the exact plans of other orders spend what is left (None: no limit;
            ``"default"``: pipeline.defaults.DEFAULT_TIME_LIMIT_S).

    Raises:
        ProblemError: a bad input, naming the file and field.
        InfeasibleError, SolverError: the job cannot be planned (naming the hole or constraint).
    """
    from coordplan.fixture.settings import FixtureSettings
    from coordplan.pipeline import PlanSettings, make_plan
    from coordplan.problem import Order, load_job
    from coordplan.timing.settings import Mode, TimingSettings

    if isinstance(problem, (str, Path)):
        problem = load_job(problem, workcell)
    timing = TimingSettings(mode=Mode(mode)) if period_s is None else TimingSettings(mode=Mode(mode), period=period_s)
    settings = PlanSettings(timing=timing, fixture=FixtureSettings(seed=seed),
                            schedule=schedule, order=None if order is None else Order(order))
    from coordplan.pipeline.defaults import DEFAULT_TIME_LIMIT_S

    settings = dataclasses.replace(settings, time_limit_s=DEFAULT_TIME_LIMIT_S if time_limit_s == "default" else time_limit_s)
    t0 = time.perf_counter()
    bundle = make_plan(problem, settings, progress=progress)
    return Plan(bundle.plan, bundle, None, time.perf_counter() - t0)


def load_plan(path: str | Path) -> Plan:
    """Read a plan file (plan.json and the trajectory.npz it names), schema-checked.

    Raises:
        PlanFileError: missing, truncated, edited or not a plan file (naming the field).
    """
    from coordplan.planfile.io import load_plan as _load

    return Plan(_load(Path(path)), None, Path(path))


def validate(plan: Plan | PlanFile | dict[str, Any] | str | Path) -> list[Violation]:
    """Every violation of a plan (a Plan, the typed model, a plan dict, or a plan.json path); empty
    when valid. A dict that does not fit the plan format gives one violation naming the field."""
    from coordplan.validator import validate_plan

    if isinstance(plan, (str, Path)):
        plan = load_plan(plan)
    return validate_plan(plan.model if isinstance(plan, Plan) else plan)


def batch(jobs: str | Path | list[str | Path], out: str | Path, mode: str = "fast", *, workers: int = 2,
          scheduler: str | None = None, workcell: str | Path | None = None) -> BatchResult:
    """Plan many jobs on a Dask cluster (``coordplan batch``, docs/batch.md): each plan written to
    ``out/plans/MODE/JOB/`` atomically, one row per job in ``out/results.parquet`` (and .csv), a
    summary page beside it. Jobs already finished with the same inputs are kept.

    Args:
        jobs: Job TOMLs, hole CSVs, or folders of them.
        out: Output folder.
        mode: ``fast`` or ``paper``.
        workers: Worker processes of the local cluster.
        scheduler: A running Dask scheduler's address instead of a local cluster.
        workcell: Workcell TOML for the hole CSVs (and overriding the job TOMLs' own).

    Raises:
        ProblemError: no jobs, a missing file, two jobs of one name.
    """
    from coordplan.plant.jobs import discover
    from coordplan.plant.runner import BatchSettings, run_batch
    from coordplan.plant.summary import write_summary

    paths = [Path(j) for j in (jobs if isinstance(jobs, list) else [jobs])]
    specs = discover(paths, mode, workcell=None if workcell is None else Path(workcell))
    result = run_batch(specs, out, BatchSettings(workers=workers, scheduler=scheduler))
    write_summary(Path(out), list(result.rows))
    return result


def study(workcell: str | Path, jobs: str | Path | list[str | Path], vary: list[str], out: str | Path,
          mode: str = "fast", *, workers: int = 2, scheduler: str | None = None) -> StudyResult:
    """A layout study (``coordplan study``, docs/batch.md): every combination of ``vary``
    (``"KEY=V1,V2"``, e.g. ``"robot.base_position_mm=1250,550,2900;1300,550,2900"``) times the jobs,
    planned as one batch, with a reachability map per robot placement; ``result.best`` names the
    best variant and ``result.verdict`` says by how much it beats the given workcell.

    Raises:
        ProblemError: a bad ``vary`` option or variant workcell, no jobs.
    """
    from coordplan.plant.runner import BatchSettings
    from coordplan.plant.study import run_study

    job_list = jobs if isinstance(jobs, list) else [jobs]
    return run_study(workcell, job_list, vary, out, mode, BatchSettings(workers=workers, scheduler=scheduler))


__all__ = ["Plan", "batch", "load_plan", "plan", "study", "validate"]
