"""Load workcells and jobs from TOML, and hole tables from CSV, with one-line errors.

Files for people carry degrees (keys end in ``_deg``); everything is converted to rad here.
Every error names the file, the field, the value and the allowed range.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from coordplan.errors import MISSING, ProblemError
from coordplan.kinematics.chain import Body, Shape
from coordplan.problem import checks
from coordplan.problem.job import Hole, Job, Order, Problem
from coordplan.problem.mesh import load_mesh
from coordplan.problem.surface import fit_surface
from coordplan.problem.workcell import (
    Bench,
    Collision,
    DHRow,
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


class _Table:
    """A TOML table being read: tracks which keys were used so unknown keys are refused."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ProblemError(path or "<root>", data, "expected a table")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = MISSING) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is MISSING:
                raise ProblemError(self._name(key), MISSING, "missing required field")
            return default
        return self.data[key]

    def num(self, key: str, default: Any = MISSING) -> float:
        return checks.finite(self._name(key), self.raw(key, default))

    def deg(self, key: str, default: Any = MISSING) -> float:
        return math.radians(self.num(key, default))

    def integer(self, key: str, default: Any = MISSING) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ProblemError(self._name(key), v, "expected an integer")
        return v

    def boolean(self, key: str, default: Any = MISSING) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise ProblemError(self._name(key), v, "expected true or false")
        return v

    def string(self, key: str, default: Any = MISSING) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            raise ProblemError(self._name(key), v, "expected a string")
        return v

    def vec(self, key: str, n: int, default: Any = MISSING) -> tuple[float, ...]:
        return checks.vector(self._name(key), self.raw(key, default), n)

    def vec_deg(self, key: str, n: int) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.vec(key, n))

    def table(self, key: str, required: bool = True) -> _Table | None:
        if key not in self.data and not required:
            self.used.add(key)
            return None
        return _Table(self.raw(key), self._name(key))

    def tables(self, key: str) -> list[_Table]:
        v = self.raw(key)
        if not isinstance(v, list):
            raise ProblemError(self._name(key), v, "expected an array of tables")
        return [_Table(item, f"{self._name(key)}[{i}]") for i, item in enumerate(v)]

    def finish(self) -> None:
        for key in self.data:
            if key not in self.used:
                raise ProblemError(self._name(key), self.data[key], "unknown field")


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ProblemError("file", str(path), "not found", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError("toml", MISSING, f"malformed TOML: {exc}", str(path)) from None
    except OSError as exc:
        raise ProblemError("file", str(path), f"cannot be read: {exc.strerror}", str(path)) from None


def _dh_row(t: _Table, theta_key: str) -> DHRow:
    row = DHRow(theta_offset=t.deg(theta_key), d=t.num("d_mm"), a=t.num("a_mm"), alpha=t.deg("alpha_deg"))
    t.finish()
    return row


def _tool(t: _Table) -> Tool:
    old = [k for k in OLD_TOOL_KEYS if t.has(k)]
    if old:
        raise ProblemError(t._name(old[0]), t.data[old[0]],
                           "the tool is no longer a DH row (that reading put the drill tip in the flange plane): "
                           "give the flange-to-TCP pose as xyz_mm and rpy_deg, and its spindle and bit sizes "
                           "(docs/conventions.md)")
    tool = Tool(
        xyz=t.vec("xyz_mm", 3),  # type: ignore[arg-type]
        rpy=t.vec_deg("rpy_deg", 3),  # type: ignore[arg-type]
        spindle_radius=t.num("spindle_radius_mm"),
        spindle_length=t.num("spindle_length_mm"),
        bit_radius=t.num("bit_radius_mm"),
        bit_stickout=t.num("bit_stickout_mm"),
    )
    t.finish()
    return tool


def _body(t: _Table) -> Body:
    shape = t.string("shape", "capsule")
    if shape not in [s.value for s in Shape]:
        raise ProblemError(t._name("shape"), shape, "must be 'capsule' or 'cylinder'")
    frame = t.integer("frame")
    body = Body(name=t.string("name"), frame=frame, shape=Shape(shape),
                a=t.vec("a_mm", 3), b=t.vec("b_mm", 3), radius=t.num("radius_mm"))  # type: ignore[arg-type]
    t.finish()
    return body


def _robot(t: _Table) -> Robot:
    dh_tables = t.tables("dh")
    dh = tuple(_dh_row(r, "theta_offset_deg") for r in dh_tables)
    tool_t = t.table("tool")
    assert tool_t is not None
    bodies = tuple(_body(b) for b in t.tables("bodies"))
    robot = Robot(
        name=t.string("name", "robot"),
        dh=dh,
        tool=_tool(tool_t),
        bodies=bodies,
        base_position=t.vec("base_position_mm", 3),  # type: ignore[arg-type]
        base_rpy=t.vec_deg("base_rpy_deg", 3),  # type: ignore[arg-type]
        lower=t.vec_deg("lower_limits_deg", 6),
        upper=t.vec_deg("upper_limits_deg", 6),
        velocity=t.vec_deg("velocity_limits_deg_s", 6),
        acceleration=t.vec_deg("acceleration_limits_deg_s2", 6),
        jerk=t.vec_deg("jerk_limits_deg_s3", 6),
        home=t.vec_deg("home_deg", 6),
        q1_nonnegative=t.boolean("q1_nonnegative", True),
    )
    t.finish()
    return robot


def _bench(t: _Table) -> Bench:
    b = Bench(
        pitch=t.num("pitch_mm"),
        rows=t.integer("rows"),
        cols=t.integer("cols"),
        origin=t.vec("origin_mm", 2, [0.0, 0.0]),  # type: ignore[arg-type]
        pin_z=t.num("pin_z_mm", 0.0),
        plate_margin=t.num("plate_margin_mm", Bench.plate_margin),
        plate_thickness=t.num("plate_thickness_mm", Bench.plate_thickness),
        pin_radius=t.num("pin_radius_mm", Bench.pin_radius),
        pin_height=t.num("pin_height_mm", Bench.pin_height),
    )
    t.finish()
    return b


def _sheet(t: _Table, base_dir: Path | None = None) -> Sheet:
    """``[sheet]``: a flat sheet (outline, height, thickness), or a mesh file of its top surface
    (``mesh``, relative to the file; outline and height then optional: the mesh's boundary and
    mean height)."""
    mesh = None
    if t.has("mesh"):
        name = t.string("mesh")
        mesh = load_mesh((base_dir or Path(".")) / name)
    if mesh is not None and not t.has("outline_mm"):
        outline = mesh.outline()
        t.used.add("outline_mm")
    else:
        outline_raw = t.raw("outline_mm")
        if not isinstance(outline_raw, list):
            raise ProblemError(t._name("outline_mm"), outline_raw, "expected a list of [x, y] points")
        pts = [checks.vector(f"{t._name('outline_mm')}[{i}]", p, 2) for i, p in enumerate(outline_raw)]
        outline = tuple((float(p[0]), float(p[1])) for p in pts)
    if mesh is not None:
        height = t.num("height_mm", float(np.mean(mesh.vertices[:, 2])))
        s = Sheet(outline=outline, height=height, thickness=t.num("thickness_mm"),
                  shape=mesh.fit.surface, shape_note=f"from the mesh {Path(mesh.source).name}: {mesh.fit.describe()}",
                  mesh=mesh)
        c = np.mean(np.asarray(outline), axis=0)
        for p in outline:  # each corner, a micrometre towards the middle, lies over the mesh
            q = np.asarray(p) + (c - np.asarray(p)) * 1e-3 / max(float(np.linalg.norm(c - np.asarray(p))), 1e-9)
            if not math.isfinite(float(mesh.height(q[0], q[1]))):
                raise ProblemError(t._name("outline_mm"), list(p), "lies off the mesh: the mesh must cover the outline")
    else:
        s = Sheet(outline=outline, height=t.num("height_mm"), thickness=t.num("thickness_mm"))
    t.finish()
    return s


def _fixture(t: _Table) -> Fixture:
    tt = t.table("timing", required=False)
    timing = LocomotionTiming()
    if tt is not None:
        d = LocomotionTiming()
        timing = LocomotionTiming(
            sad_fixed=tt.num("sad_fixed_s", d.sad_fixed),
            sad_per_60deg=tt.num("sad_per_60deg_s", d.sad_per_60deg),
            pkm_rotation_fixed=tt.num("pkm_rotation_fixed_s", d.pkm_rotation_fixed),
            pkm_rotation_per_rad=tt.num("pkm_rotation_per_rad_s", d.pkm_rotation_per_rad),
            release=tt.num("release_s", d.release),
            to_park=tt.num("to_park_s", d.to_park),
            to_approach=tt.num("to_approach_s", d.to_approach),
            engage=tt.num("engage_s", d.engage),
        )
        tt.finish()
    f = Fixture(
        agents=t.integer("agents"),
        base_side=t.num("base_side_mm"),
        reach_min=t.num("reach_min_mm"),
        reach_max=t.num("reach_max_mm"),
        head_z_min=t.num("head_z_min_mm"),
        head_z_max=t.num("head_z_max_mm"),
        head_side=t.num("head_side_mm", 100.0),
        max_steps=t.integer("max_steps", 5),
        timing=timing,
        base_height=t.num("base_height_mm", Fixture.base_height),
        pkm_radius=t.num("pkm_radius_mm", Fixture.pkm_radius),
        head_height=t.num("head_height_mm", Fixture.head_height),
    )
    t.finish()
    return f


def _process(t: _Table) -> Process:
    d = Process()
    p = Process(
        tool_feed=t.num("tool_feed_mm_s", d.tool_feed),
        clearance=t.num("clearance_mm", d.clearance),
        drill_depth=t.num("drill_depth_mm", d.drill_depth),
        dwell=t.num("dwell_s", d.dwell),
        safe_d=t.num("safe_d_mm", d.safe_d),
        max_support_d=t.num("max_support_d_mm", d.max_support_d),
        edge_margin=t.num("edge_margin_mm", d.edge_margin),
        hole_diameter=t.num("hole_diameter_mm", d.hole_diameter),
        min_hole_spacing=t.num("min_hole_spacing_mm", d.min_hole_spacing),
        position_tolerance=t.num("position_tolerance_mm", d.position_tolerance),
        axis_tolerance=t.deg("axis_tolerance_deg", math.degrees(d.axis_tolerance)),
        normal_agreement=t.deg("normal_agreement_deg", math.degrees(d.normal_agreement)),
    )
    t.finish()
    return p


def _collision(t: _Table) -> Collision:
    d = Collision()
    c = Collision(clearance=t.num("clearance_mm", d.clearance), bit_clearance=t.num("bit_clearance_mm", d.bit_clearance),
                  self_clearance=t.num("self_clearance_mm", d.self_clearance))
    t.finish()
    return c


def workcell_from_dict(data: dict[str, Any], base_dir: Path | None = None) -> Workcell:
    """Build a Workcell from a parsed TOML document (errors carry no file name); files it names
    (a sheet mesh) are relative to ``base_dir``."""
    root = _Table(data, "")
    robot_t, bench_t, sheet_t, fixture_t = (root.table(k) for k in ("robot", "bench", "sheet", "fixture"))
    process_t = root.table("process", required=False)
    collision_t = root.table("collision", required=False)
    wc = Workcell(
        name=root.string("name", "workcell"),
        robot=_robot(robot_t),  # type: ignore[arg-type]
        bench=_bench(bench_t),  # type: ignore[arg-type]
        sheet=_sheet(sheet_t, base_dir),  # type: ignore[arg-type]
        fixture=_fixture(fixture_t),  # type: ignore[arg-type]
        process=_process(process_t) if process_t is not None else Process(),
        collision=_collision(collision_t) if collision_t is not None else Collision(),
    )
    root.finish()
    return wc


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


def _hole_from_table(t: _Table, index: int) -> Hole:
    hid = t.raw("id", MISSING)
    if isinstance(hid, int) and not isinstance(hid, bool):
        hid = str(hid)
    if not isinstance(hid, str):
        raise ProblemError(f"holes[{index}].id", hid, "expected a string")
    t.path = f"holes[{hid}]"
    h = Hole(
        id=hid,
        x=t.num("x_mm"),
        y=t.num("y_mm"),
        z=t.num("z_mm") if t.has("z_mm") else None,
        diameter=t.num("diameter_mm") if t.has("diameter_mm") else None,
        normal=t.vec("normal", 3) if t.has("normal") else None,  # type: ignore[arg-type]
    )
    t.used.update({"z_mm", "diameter_mm", "normal"})
    t.finish()
    return h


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
        with path.open(newline="") as f:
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


def job_from_dict(data: dict[str, Any], base_dir: Path) -> tuple[Job, Path | None]:
    """Build a Job from a parsed job TOML; returns it with the workcell path it names."""
    root = _Table(data, "")
    name = root.string("name")
    description = root.string("description", "")
    wc_name = root.string("workcell", "")
    sheet_t = root.table("sheet", required=False)
    sheet = _sheet(sheet_t, base_dir) if sheet_t is not None else None
    holes: list[Hole] = []
    if root.has("holes"):
        holes.extend(_hole_from_table(t, i) for i, t in enumerate(root.tables("holes")))
    csv_name = root.string("holes_csv", "")
    if csv_name:
        holes.extend(load_holes_csv(base_dir / csv_name))
    order = root.string("order", Order.OPTIMIZE.value)
    if order not in [o.value for o in Order]:
        raise ProblemError("order", order, "must be 'keep' or 'optimize'")
    root.finish()
    job = Job(name=name, holes=tuple(holes), sheet=sheet, description=description, order=Order(order))
    return job, (base_dir / wc_name) if wc_name else None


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
    wc = load_workcell(wc_path)
    try:
        return Problem(workcell=wc, job=with_surface(job, wc), source=source)
    except ProblemError as exc:
        raise exc.with_source(source) from None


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
