"""Load workcells and jobs from TOML, and hole tables from CSV, with one-line errors.

The TOML files are read through their typed model (coordplan.problem.files, pydantic), then built
into the workcell and job dataclasses, whose checks hold the ranges. Files for people carry
degrees (keys end in ``_deg``); everything is converted to rad here. Every error names the file,
the field, the value and the allowed range.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from pydantic import BaseModel
from pydantic import ValidationError as PydanticValidationError

from coordplan.errors import MISSING, ProblemError
from coordplan.kinematics.chain import Body, DHRow, Shape
from coordplan.problem import checks
from coordplan.problem.files import (
    BenchT,
    CollisionT,
    FixtureT,
    JobFile,
    PhysicsT,
    ProcessT,
    RobotT,
    SheetT,
    WorkcellFile,
    problem_error,
)
from coordplan.problem.job import Hole, Job, Order, Problem
from coordplan.problem.mesh import load_mesh
from coordplan.problem.physics import Arm, Cup, Drill, EdgeSupport, Material, PhysicsSettings, Tolerances
from coordplan.problem.surface import fit_surface
from coordplan.problem.workcell import (
    Bench,
    Collision,
    Fixture,
    LocomotionTiming,
    Process,
    Robot,
    Sheet,
    Tool,
    Workcell,
)

#: The tool keys of the old reading (a DH row: the tip in the flange plane), refused by name.
OLD_TOOL_KEYS = ("theta_deg", "d_mm", "a_mm", "alpha_deg")

_File = TypeVar("_File", bound=BaseModel)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ProblemError("file", str(path), "not found", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError("toml", MISSING, f"malformed TOML: {exc}", str(path)) from None
    except UnicodeDecodeError as exc:
        raise ProblemError("toml", MISSING, f"not UTF-8 text (byte {exc.start}): TOML files are UTF-8", str(path)) from None
    except OSError as exc:
        raise ProblemError("file", str(path), f"cannot be read: {exc.strerror}", str(path)) from None


def _validated(model: type[_File], data: Any) -> _File:
    """``data`` read as the file model, or the first error as a one-line ProblemError."""
    if not isinstance(data, dict):
        raise ProblemError("<root>", data, "expected a table")
    try:
        return model.model_validate(data)
    except PydanticValidationError as exc:
        raise problem_error(exc, data) from None


def _refuse_old_tool(data: dict[str, Any]) -> None:
    robot = data.get("robot")
    tool = robot.get("tool") if isinstance(robot, dict) else None
    old = [k for k in OLD_TOOL_KEYS if isinstance(tool, dict) and k in tool]
    if old:
        raise ProblemError(f"robot.tool.{old[0]}", tool[old[0]],  # type: ignore[index]
                           "the tool is no longer a DH row (that reading put the drill tip in the flange plane): "
                           "give the flange-to-TCP pose as xyz_mm and rpy_deg, and its spindle and bit sizes "
                           "(docs/conventions.md)")


def _rad(values: list[float]) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


def _robot(r: RobotT) -> Robot:
    t = r.tool
    tool = Tool(xyz=tuple(t.xyz_mm), rpy=_rad(t.rpy_deg),  # type: ignore[arg-type]
                spindle_radius=t.spindle_radius_mm, spindle_length=t.spindle_length_mm,
                bit_radius=t.bit_radius_mm, bit_stickout=t.bit_stickout_mm)
    return Robot(
        name=r.name,
        dh=tuple(DHRow(theta_offset=math.radians(d.theta_offset_deg), d=d.d_mm, a=d.a_mm, alpha=math.radians(d.alpha_deg))
                 for d in r.dh),
        tool=tool,
        bodies=tuple(Body(name=b.name, frame=b.frame, shape=Shape(b.shape), a=tuple(b.a_mm), b=tuple(b.b_mm),  # type: ignore[arg-type]
                          radius=b.radius_mm) for b in r.bodies),
        base_position=tuple(r.base_position_mm),  # type: ignore[arg-type]
        base_rpy=_rad(r.base_rpy_deg),  # type: ignore[arg-type]
        lower=_rad(r.lower_limits_deg),
        upper=_rad(r.upper_limits_deg),
        velocity=_rad(r.velocity_limits_deg_s),
        acceleration=_rad(r.acceleration_limits_deg_s2),
        jerk=_rad(r.jerk_limits_deg_s3),
        home=_rad(r.home_deg),
        q1_nonnegative=r.q1_nonnegative,
    )


def _bench(b: BenchT) -> Bench:
    return Bench(pitch=b.pitch_mm, rows=b.rows, cols=b.cols, origin=tuple(b.origin_mm),  # type: ignore[arg-type]
                 pin_z=b.pin_z_mm, plate_margin=b.plate_margin_mm, plate_thickness=b.plate_thickness_mm,
                 pin_radius=b.pin_radius_mm, pin_height=b.pin_height_mm)


def _sheet(t: SheetT, where: str, base_dir: Path | None = None) -> Sheet:
    """``[sheet]``: a flat sheet (outline, height, thickness), or a mesh file of its top surface
    (``mesh``, relative to the file; outline and height then optional: the mesh's boundary and
    mean height)."""
    if t.mesh is not None and not t.mesh.strip():
        raise ProblemError(f"{where}.mesh", t.mesh, "must name a mesh file (STL, OBJ or PLY)")
    mesh = load_mesh((base_dir or Path(".")) / t.mesh) if t.mesh is not None else None
    if t.outline_mm is not None:
        outline = tuple((float(p[0]), float(p[1])) for p in t.outline_mm)
    elif mesh is not None:
        outline = mesh.outline()
    else:
        raise ProblemError(f"{where}.outline_mm", MISSING, "missing required field")
    if mesh is None:
        if t.height_mm is None:
            raise ProblemError(f"{where}.height_mm", MISSING, "missing required field")
        return Sheet(outline=outline, height=t.height_mm, thickness=t.thickness_mm)
    height = t.height_mm if t.height_mm is not None else float(np.mean(mesh.vertices[:, 2]))
    c = np.mean(np.asarray(outline), axis=0)
    for p in outline:  # each corner, a micrometre towards the middle, lies over the mesh
        q = np.asarray(p) + (c - np.asarray(p)) * 1e-3 / max(float(np.linalg.norm(c - np.asarray(p))), 1e-9)
        if not math.isfinite(float(mesh.height(q[0], q[1]))):
            raise ProblemError(f"{where}.outline_mm", list(p), "lies off the mesh: the mesh must cover the outline")
    return Sheet(outline=outline, height=height, thickness=t.thickness_mm, shape=mesh.fit.surface,
                 shape_note=f"from the mesh {Path(mesh.source).name}: {mesh.fit.describe()}", mesh=mesh)


def _fixture(f: FixtureT) -> Fixture:
    tt = f.timing
    timing = LocomotionTiming(
        sad_fixed=tt.sad_fixed_s, sad_per_60deg=tt.sad_per_60deg_s, pkm_rotation_fixed=tt.pkm_rotation_fixed_s,
        pkm_rotation_per_rad=tt.pkm_rotation_per_rad_s, release=tt.release_s, to_park=tt.to_park_s,
        to_approach=tt.to_approach_s, engage=tt.engage_s)
    return Fixture(agents=f.agents, base_side=f.base_side_mm, reach_min=f.reach_min_mm, reach_max=f.reach_max_mm,
                   head_z_min=f.head_z_min_mm, head_z_max=f.head_z_max_mm, head_side=f.head_side_mm,
                   max_steps=f.max_steps, timing=timing, base_height=f.base_height_mm, pkm_radius=f.pkm_radius_mm,
                   head_height=f.head_height_mm)


def _process(p: ProcessT) -> Process:
    return Process(
        tool_feed=p.tool_feed_mm_s, clearance=p.clearance_mm, drill_depth=p.drill_depth_mm, dwell=p.dwell_s,
        safe_d=p.safe_d_mm, max_support_d=p.max_support_d_mm, edge_margin=p.edge_margin_mm,
        hole_diameter=p.hole_diameter_mm, min_hole_spacing=p.min_hole_spacing_mm,
        position_tolerance=p.position_tolerance_mm, axis_tolerance=math.radians(p.axis_tolerance_deg),
        normal_agreement=math.radians(p.normal_agreement_deg))


def _collision(c: CollisionT) -> Collision:
    return Collision(clearance=c.clearance_mm, bit_clearance=c.bit_clearance_mm, self_clearance=c.self_clearance_mm)


def _physics(t: PhysicsT) -> PhysicsSettings:
    """``[physics]`` as the settings (degrees to rad, kPa to N/mm^2, kg/m^3 to t/mm^3, N m to N mm)."""
    m, d, c, a, tol = t.material, t.drill, t.cup, t.arm, t.tolerances
    return PhysicsSettings(
        enabled=t.enabled, edge=EdgeSupport(t.edge), thrust=t.thrust_n, mesh_size=t.mesh_size_mm,
        material=Material(name=m.name, youngs_modulus=m.youngs_modulus_mpa, poisson=m.poisson,
                          density=m.density_kg_m3 * 1e-12, kc1=m.kc1_mpa, mc=m.mc),
        drill=Drill(point_angle=math.radians(d.point_angle_deg), spindle_speed=d.spindle_speed_rpm / 60.0,
                    diameter=d.diameter_mm),
        cup=Cup(vacuum=c.vacuum_kpa * 1e-3, safety_factor=c.safety_factor, friction=c.friction),
        arm=Arm(joint_stiffness=tuple(k * 1e3 for k in a.joint_stiffness_nm_rad)),
        tolerances=Tolerances(sheet_deflection=tol.sheet_deflection_mm,
                              normality=None if tol.normality_deg is None else math.radians(tol.normality_deg),
                              arm_lateral=tol.arm_lateral_mm))


def workcell_from_dict(data: dict[str, Any], base_dir: Path | None = None) -> Workcell:
    """Build a Workcell from a parsed TOML document (errors carry no file name); files it names
    (a sheet mesh) are relative to ``base_dir``.

    Raises:
        ProblemError: the first field that does not fit ``WorkcellFile`` or the workcell's checks.
    """
    if isinstance(data, dict):
        _refuse_old_tool(data)
    w = _validated(WorkcellFile, data)
    return Workcell(name=w.name, robot=_robot(w.robot), bench=_bench(w.bench), sheet=_sheet(w.sheet, "sheet", base_dir),
                    fixture=_fixture(w.fixture), process=_process(w.process), collision=_collision(w.collision),
                    physics=_physics(w.physics))


def load_workcell(path: str | Path) -> Workcell:
    """Load and validate a workcell TOML file.

    Raises:
        ProblemError: naming the file, field, value and allowed range.
    """
    path = Path(path)
    try:
        return workcell_from_dict(_read_toml(path), path.parent)
    except ProblemError as exc:
        raise exc.with_source(str(path)) from None


def _parse_float(text: str, field: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ProblemError(field, text, "expected a number") from None
    return checks.finite(field, v)


def load_holes_csv(path: str | Path) -> tuple[Hole, ...]:
    """Read a hole table ``id,x_mm,y_mm[,z_mm][,diameter_mm][,nx,ny,nz]`` (a header row is
    required; the normal's three columns come together, and a row may leave all three empty).

    Raises:
        ProblemError: naming the file, the row's hole id, the column and the value.
    """
    path = Path(path)
    try:
        # utf-8-sig: a table saved by a spreadsheet as "CSV UTF-8" begins with a byte-order mark,
        # which would otherwise be read as part of the first column's name ("\ufeffid").
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise ProblemError("file", str(path), "not found", str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError("file", str(path), f"cannot be read: {exc}", str(path)) from None
    rows = [r for r in rows if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ProblemError("holes", [], "the hole list is empty", str(path))
    header = [c.strip() for c in rows[0]]
    allowed = ["id", "x_mm", "y_mm", "z_mm", "diameter_mm", "nx", "ny", "nz"]
    try:
        for col in header:
            if col not in allowed:
                raise ProblemError(f"header.{col}", col, f"unknown column (allowed: {', '.join(allowed)})")
        for col in ("id", "x_mm", "y_mm"):
            if col not in header:
                raise ProblemError(f"header.{col}", MISSING, "missing required column")
        normal_cols = [c for c in ("nx", "ny", "nz") if c in header]
        if normal_cols and len(normal_cols) != 3:
            missing = next(c for c in ("nx", "ny", "nz") if c not in header)
            raise ProblemError(f"header.{missing}", MISSING, "a normal needs all three columns nx, ny, nz")
        holes = []
        for line_no, r in enumerate(rows[1:], start=2):
            if len(r) != len(header):
                raise ProblemError(f"line {line_no}", ",".join(r), f"expected {len(header)} columns")
            cells = dict(zip(header, (c.strip() for c in r)))
            hid = cells["id"]
            if not hid:
                raise ProblemError(f"line {line_no}.id", hid, "must be a non-empty string")
            vals = {k: _parse_float(cells[k], f"holes[{hid}].{k}") for k in header if k != "id" and cells[k] != ""}
            for k in ("x_mm", "y_mm"):
                if k not in vals:
                    raise ProblemError(f"holes[{hid}].{k}", "", "missing value")
            normal = None
            if normal_cols:
                given = [k for k in ("nx", "ny", "nz") if k in vals]
                if given and len(given) != 3:
                    missing = next(k for k in ("nx", "ny", "nz") if k not in vals)
                    raise ProblemError(f"holes[{hid}].{missing}", "", "a normal needs all of nx, ny, nz (or none)")
                if given:
                    normal = (vals["nx"], vals["ny"], vals["nz"])
            holes.append(Hole(hid, vals["x_mm"], vals["y_mm"], vals.get("z_mm"), vals.get("diameter_mm"), normal))
        if not holes:
            raise ProblemError("holes", [], "the hole list is empty")
        return tuple(holes)
    except ProblemError as exc:
        raise exc.with_source(str(path)) from None


_Loaded = TypeVar("_Loaded")


def _named_file(key: str, value: Any, path: Path, load: Callable[[Path], _Loaded]) -> _Loaded:
    """``load(path)``, where a file that cannot be opened is told as the fault of ``key`` (the job
    file's key that names it); every other refusal stays the named file's own."""
    try:
        return load(path)
    except ProblemError as exc:
        if exc.field != "file":
            raise
        raise ProblemError(key, value, f"{exc.reason}: {path}") from None


def job_from_dict(data: dict[str, Any], base_dir: Path) -> tuple[Job, Path | None]:
    """Build a Job from a parsed job TOML; returns it with the workcell path it names.

    Raises:
        ProblemError: the first field that does not fit ``JobFile`` or the hole checks.
    """
    j = _validated(JobFile, data)
    for i, h in enumerate(j.holes):
        if not str(h.id).strip():
            raise ProblemError(f"holes[{i}].id", h.id, "must be a non-empty string")
    sheet = _sheet(j.sheet, "sheet", base_dir) if j.sheet is not None else None
    holes = [Hole(id=str(h.id), x=h.x_mm, y=h.y_mm, z=h.z_mm, diameter=h.diameter_mm,
                  normal=tuple(h.normal) if h.normal is not None else None)  # type: ignore[arg-type]
             for h in j.holes]
    if j.holes_csv:
        holes.extend(_named_file("holes_csv", j.holes_csv, base_dir / j.holes_csv, load_holes_csv))
    job = Job(name=j.name, holes=tuple(holes), sheet=sheet, description=j.description, order=Order(j.order))
    return job, (base_dir / j.workcell) if j.workcell else None


def load_problem(
    path: str | Path | None = None,
    *,
    workcell: str | Path | None = None,
    holes_csv: str | Path | None = None,
) -> Problem:
    """Load a problem: a job TOML (naming its workcell), or a workcell TOML plus a hole CSV.

    Args:
        path: A job TOML file. Its ``workcell`` key names the workcell file (relative to it).
        workcell: A workcell TOML; overrides the job's, or goes with ``holes_csv``.
        holes_csv: A CSV hole table used instead of a job file.

    Raises:
        ProblemError: one line naming the file, field, value and allowed range.
    """
    if path is None and holes_csv is None:
        raise ProblemError("arguments", MISSING, "give a problem TOML or --workcell with --holes")
    if path is not None:
        path = Path(path)
        data = _read_toml(path)
        try:
            job, wc_path = job_from_dict(data, path.parent)
        except ProblemError as exc:
            raise (exc if exc.source else exc.with_source(str(path))) from None
        wc_path = Path(workcell) if workcell is not None else wc_path
        if wc_path is None:
            raise ProblemError("workcell", MISSING, "missing required field (or pass --workcell)", str(path))
        source = str(path)
    else:
        assert holes_csv is not None
        if workcell is None:
            raise ProblemError("workcell", MISSING, "--holes needs --workcell")
        try:
            job = Job(name=Path(holes_csv).stem, holes=load_holes_csv(holes_csv))
        except ProblemError as exc:
            raise (exc if exc.source else exc.with_source(str(holes_csv))) from None
        wc_path = Path(workcell)
        source = str(holes_csv)
    if workcell is None:  # the job's own key names the file: one that cannot be opened is that key's fault
        try:
            wc = _named_file("workcell", data.get("workcell"), wc_path, load_workcell)
        except ProblemError as exc:
            raise (exc if exc.source else exc.with_source(source)) from None
    else:
        wc = load_workcell(wc_path)
    try:
        return Problem(workcell=wc, job=with_surface(job, wc), source=source)
    except ProblemError as exc:
        raise exc.with_source(source) from None


def load_job(path: str | Path, workcell: str | Path | None = None) -> Problem:
    """Load a job file: a hole CSV (with ``workcell``) or a job TOML (its own workcell, unless
    ``workcell`` overrides it), by the file's suffix.

    Raises:
        ProblemError: one line naming the file, field, value and allowed range.
    """
    p = Path(path)
    if p.suffix.lower() == ".csv":
        return load_problem(None, workcell=workcell, holes_csv=p)
    return load_problem(p, workcell=workcell)


def with_surface(job: Job, wc: Workcell) -> Job:
    """The job with its sheet's top surface fitted to the holes' heights when they are given and
    do not all lie on the sheet's flat height (within the position tolerance).

    Raises:
        ProblemError: naming the hole farthest from the best smooth surface, when no polynomial
            surface of degree 3 or less passes within the position tolerance of every hole.
    """
    sheet = job.sheet if job.sheet is not None else wc.sheet
    tol = wc.process.position_tolerance
    given = [h for h in job.holes if h.z is not None]
    if not given or sheet.shape is not None or all(abs(h.z - sheet.height) <= tol for h in given):  # type: ignore[operator]
        return job
    pts = np.array([[h.x, h.y, h.z] for h in given])
    fit = fit_surface(pts, tol)
    if fit.max_residual > tol:
        r = np.abs(fit.surface.height(pts[:, 0], pts[:, 1]) - pts[:, 2])
        worst = given[int(np.argmax(r))]
        raise ProblemError(f"holes[{worst.id}].z_mm", worst.z,
                           f"{float(r.max()):.3f} mm off the best smooth surface through the holes ({fit.describe()}); "
                           f"the holes must lie on one sheet within {tol:g} mm")
    fitted = dataclasses.replace(sheet, height=float(np.mean(pts[:, 2])), shape=fit.surface, shape_note=fit.describe())
    return dataclasses.replace(job, sheet=fitted)
