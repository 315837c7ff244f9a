"""plan.json's ``physics`` block (typed, pydantic v2): the process physics at every hole.

Written by the planner (coordplan.physics.evaluate) for every plan; optional in the model, so plans
of formats 2-4 written before it still load. Units in the field names (mm, rad, N); docs/physics.md.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field


class _Block(BaseModel):
    # The same configuration as coordplan.planfile.model's blocks (finite numbers, frozen, strict).
    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False, strict=True)


class HeadHold(_Block):
    """One engaged head at one hole: its force on the sheet and whether its cup holds."""

    support: Annotated[int, Field(ge=0, description="the support's index in `supports`")]
    reaction_n: Annotated[float, Field(description="the head's upward force on the sheet under gravity and the "
                                                   "thrust [N] (negative: the cup must pull)")]
    holding_n: Annotated[float, Field(ge=0, description="what the cup may hold: area x vacuum / safety factor [N]")]
    margin: Annotated[float | None, Field(description="holding force over demand (null: nothing to hold); below 1 "
                                                      "the cup cannot hold")] = None
    holds: bool


class HolePhysics(_Block):
    """One hole's figures at its drilling instant, with the heads engaged then."""

    id: str
    thrust_n: Annotated[float, Field(ge=0, description="drilling thrust along the drill axis [N]")]
    torque_n_mm: Annotated[float, Field(ge=0, description="drilling torque [N mm] (0: thrust given)")]
    sheet_deflection_mm: Annotated[float, Field(description="the sheet's deflection at the hole under the thrust, "
                                                            "down positive [mm]")]
    sheet_slope_rad: Annotated[float, Field(ge=0, description="the sheet's slope at the hole under the thrust [rad]")]
    gravity_sag_mm: Annotated[float, Field(description="the sheet's sag at the hole under its weight, down "
                                                       "positive [mm]")]
    arm_axial_mm: Annotated[float, Field(description="the TCP's give along the drill axis, back out of the hole [mm]")]
    arm_lateral_mm: Annotated[float, Field(ge=0, description="the TCP's give across the drill axis [mm]")]
    arm_tilt_rad: Annotated[float, Field(ge=0, description="the drill axis's tilt from the arm's give [rad]")]
    normality_error_rad: Annotated[float, Field(ge=0, description="sheet slope + arm tilt [rad]")]
    edge_reaction_n: Annotated[float, Field(description="the edge's upward force on the sheet, gravity and "
                                                        "thrust [N]")]
    heads: list[HeadHold]
    ok: bool


class PhysicsTolerances(_Block):
    sheet_deflection_mm: Annotated[float, Field(gt=0)]
    normality_rad: Annotated[float | None, Field(gt=0, description="null: not checked")] = None
    arm_lateral_mm: Annotated[float | None, Field(gt=0, description="null: not checked")] = None


class PhysicsWorst(_Block):
    """The largest figures over the holes, and where."""

    sheet_deflection_mm: float
    sheet_deflection_hole: str
    normality_error_rad: float
    normality_error_hole: str
    arm_lateral_mm: float
    arm_lateral_hole: str
    gravity_sag_mm: float
    gravity_sag_hole: str
    cup_margin: Annotated[float | None, Field(description="the smallest cup margin (null: no cup had to pull)")] = None
    cup_margin_hole: str | None = None


class PhysicsInfo(_Block):
    """The models and their inputs (docs/physics.md)."""

    plate: Annotated[str, Field(description="the plate model: element, mesh, boundary conditions")]
    element: str
    mesh_size_mm: Annotated[float, Field(gt=0)]
    unknowns: Annotated[int, Field(ge=1)]
    edge: str
    material: str
    youngs_modulus_mpa: Annotated[float, Field(gt=0)]
    poisson: float
    density_kg_m3: Annotated[float, Field(gt=0)]
    thickness_mm: Annotated[float, Field(gt=0)]
    thrust_model: str
    spindle_speed_rpm: Annotated[float, Field(gt=0)]
    point_angle_rad: Annotated[float, Field(gt=0)]
    cup_vacuum_kpa: Annotated[float, Field(gt=0)]
    cup_safety_factor: Annotated[float, Field(ge=1)]
    joint_stiffness_nm_rad: Annotated[list[float], Field(min_length=6, max_length=6)]
    support_sets: Annotated[int, Field(ge=0, description="distinct sets of engaged heads (one factorisation "
                                                         "each)")]
    limits: Annotated[str | None, Field(description="what the model leaves out")] = None


class PhysicsBlock(_Block):
    """Process physics at every hole: thrust, the sheet's and the arm's give, the cups' hold."""

    model: PhysicsInfo
    tolerances: PhysicsTolerances
    holes: list[HolePhysics]
    worst: PhysicsWorst


__all__ = ["HeadHold", "HolePhysics", "PhysicsBlock", "PhysicsInfo", "PhysicsTolerances", "PhysicsWorst"]
