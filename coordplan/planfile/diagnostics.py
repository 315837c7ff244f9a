"""plan.json's ``diagnostics`` block: each stage's evidence (the NLP, the timing and its checks, the
placement, the fixture and SARSA, the time plan, the order search), typed.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from coordplan.planfile.blocks import Block, Evidence, NonNeg, Vec3


class NlpDiagnostics(Evidence):
    """The whole-path NLP's evidence (coordplan.manipulator.PathResult.summary)."""

    status: str
    solver_status: str
    iterations: int
    waypoints: int
    method: str | None = None
    seed_method: str | None = None
    objective: float | None = None
    max_position_residual_mm: float | None = None
    max_axis_error_rad: float | None = None
    max_step_rad: float | None = None
    max_step_over_eta: float | None = None
    joint_travel_rad: float | None = None
    min_limit_margin_rad: list[float] | None = None
    clearance_offset_mm: float | None = None
    min_clearance_over_offset_mm: float | None = None
    worst_clearance_body: str | None = None
    messages: list[str] | None = None
    history: Annotated[dict[str, list[float]] | None, Field(description="IPOPT's inf_pr, inf_du, obj per iteration")] = None
    per_waypoint: Annotated[dict[str, list[float]] | None,
                            Field(description="residual_mm, axis_error_rad, limit_margin_rad, eta_usage, "
                                              "clearance_over_offset_mm per waypoint")] = None
    build_time_s: float | None = None
    seed_time_s: float | None = None
    solve_time_s: float | None = None
    free_transfers: Annotated[int | None, Field(description="transfers planned in joint space, freed from the "
                                                             "straight TCP line (issue 28, fast mode)")] = None


class TimingChecks(Evidence):
    """The planner's own checks of the sampled trajectory (ratios of the limits; the validator
    re-checks every sample)."""

    max_velocity_ratio: float
    max_acceleration_ratio: float
    max_jerk_ratio: float
    max_feed_error: float
    max_waypoint_error_mm: float | None = None
    min_clearance_mm: float | None = None
    min_clearance_time_s: float | None = None
    min_clearance_body: str | None = None
    min_bit_height_mm: float | None = None


class TimingDiagnostics(Evidence):
    """The robot's timing (coordplan.timing.RobotTiming.summary) and its checks."""

    mode: str
    segments: int
    methods: Annotated[dict[str, int], Field(description="segments timed by each method")]
    robot_motion_s: float
    checks: TimingChecks
    notes: list[str] | None = None
    toppra_time_s: float | None = None
    ruckig_time_s: float | None = None
    feed_check_time_s: float | None = None
    retimed: Annotated[int | None, Field(description="pieces timed again where they were made because their first "
                                                      "timing broke a limit (timing/retime.py)")] = None
    retimed_pieces: Annotated[list[str] | None, Field(description="those pieces, one line each")] = None


class PlacementDiagnostics(Evidence):
    method: str
    status: str
    objective: float | None = None
    candidates: int | None = None
    blocks: int | None = None


class FixtureDiagnostics(Evidence):
    """The fixture's plan (coordplan.fixture.FixturePlan.summary)."""

    status: str
    placement: PlacementDiagnostics
    supports: int
    base_steps: int
    locomotion_time_s: float
    sarsa_moves: int
    sarsa_nonzero_gaps: int
    sarsa_max_gap_s: float | None = None
    sarsa_fallbacks: int | None = None
    body_conflicts: list[list[int]] | None = None
    notes: list[str] | None = None
    timings_s: dict[str, float] | None = None


class SarsaMove(Evidence):
    """SARSA against the exact optimum (Dijkstra) for one base move."""

    agent: int
    to_support: int
    sarsa_s: float
    optimum_s: float
    gap_s: float
    episodes: int
    used: Annotated[str, Field(description="sarsa, or the Dijkstra fallback")]
    note: str = ""
    curve: Annotated[list[float], Field(description="SARSA's return per episode [s]")]
    learning_time_s: float | None = None


class Wait(Evidence):
    before_segment: Annotated[int, Field(ge=0)]
    wait_s: NonNeg


class FixtureSchedule(Evidence):
    """The global fixture schedule (joint CP-SAT model) against turn by turn (docs/fixture.md)."""

    used: Annotated[str, Field(description="global or turn by turn")]
    why: str | None = None
    method: str | None = None
    status: str | None = None
    seed: int | None = None
    deterministic_time: float | None = None
    agents_in_turn: int | None = None
    models_solved: int | None = None
    model_makespan_s: float | None = None
    bound_s: float | None = None
    bound_method: str | None = None
    bound_scope: str | None = None
    global_makespan_s: float | None = None
    turn_by_turn_makespan_s: float | None = None
    turn_by_turn_refusal: str | None = None
    candidates_per_support: list[int] | None = None
    tried: list[dict[str, Any]] | None = None
    schedule_time_s: float | None = None
    build_time_s: float | None = None
    solve_time_s: float | None = None


class TimePlanDiagnostics(Evidence):
    """The time plan (LP): status, makespan, the robot's waits, the binding constraints."""

    solved: str
    status: str
    makespan_s: float
    robot_idle_s: float
    critical: list[str] | None = None
    waits: list[Wait] | None = None
    fixture_schedule: FixtureSchedule | None = None
    solve_time_s: float | None = None


class OrderDiagnostics(Evidence):
    """The hole order's evidence and the robot-alone bound (docs/benchmarks.md, issue 15)."""

    order: Literal["keep", "optimize"]
    method: str
    drilled_order: list[str]
    cost_kind: str | None = None
    costs: str | None = None
    tour_s: float | None = None
    file_order_tour_s: float | None = None
    transfer_bound_s: float | None = None
    sequencer_bound_s: float | None = None
    sequencer_gap: float | None = None
    strokes_s: float | None = None
    robot_alone_bound_s: float | None = None
    bound_method: str | None = None
    clusters: int | None = None
    clusters_contiguous: bool | None = None
    refused_orders: list[str] | None = None
    compared: list[dict[str, Any]] | None = None
    fixture_search: dict[str, Any] | None = None
    sequencing_time_s: float | None = None
    #: The plan's time limit and what it left out (issue 27, pipeline/budget.py).
    budget: dict[str, Any] | None = None


class Diagnostics(Block):
    nlp: NlpDiagnostics
    timing: TimingDiagnostics
    fixture: FixtureDiagnostics
    sarsa: list[SarsaMove]
    time_plan: TimePlanDiagnostics
    lower_bound_s: float | None = None
    lower_bound_method: str | None = None
    lower_bound_gap: float | None = None
    order: OrderDiagnostics | None = None
    collision_pass: dict[str, Any] | None = None
    home_tcp_mm: Vec3 | None = None
    stage_times_s: dict[str, float] | None = None
    physics_repair: list[dict[str, Any]] | None = None
