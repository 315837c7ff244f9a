"""Curved sheets and true surface normals: hole-table normals, mesh and fitted surfaces, the
refusals, and plans drilled along each hole's own normal, checked by the validator against the
problem, not the planner's copy."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import plans
import pytest
import tolerances as tol
from conftest import PROBLEMS, WORKCELL

from coordplan.errors import ProblemError
from coordplan.kinematics.pinocchio_model import tool_pose
from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile.io import split_timings
from coordplan.problem import load_problem
from coordplan.problem.mesh import MESH_FIT_TOLERANCE_MM, load_mesh, mesh_from_arrays
from coordplan.timing import Mode, TimingSettings
from coordplan.validator import validate_plan

CYL_R, CYL_Y0, CROWN = 3500.0, 1200.0, 1591.6  # problems/make_problems.py, skin_cylinder


def _job(tmp_path: Path, csv_text: str, sheet: str = "") -> Path:
    (tmp_path / "holes.csv").write_text(csv_text)
    (tmp_path / "job.toml").write_text(f'name = "t"\nworkcell = "{WORKCELL}"\nholes_csv = "holes.csv"\n{sheet}')
    return tmp_path / "job.toml"


# --- hole normals ------------------------------------------------------------------------------

def test_csv_normals_are_read_and_drive_the_hole_normal(tmp_path: Path) -> None:
    n = np.array([0.02, -0.01, 1.0])
    n /= np.linalg.norm(n)
    p = _job(tmp_path, f"id,x_mm,y_mm,nx,ny,nz\nA,1200,1200,{n[0]:.6f},{n[1]:.6f},{n[2]:.6f}\nB,1300,1200,,,\n")
    pr = load_problem(p)
    a, b = pr.job.holes
    np.testing.assert_allclose(pr.hole_normal(a), n, atol=1e-6)
    assert np.linalg.norm(pr.hole_normal(a)) == pytest.approx(1.0, abs=1e-12)  # stored exactly unit
    np.testing.assert_allclose(pr.hole_normal(b), [0.0, 0.0, 1.0])  # no normal: the flat sheet's


@pytest.mark.parametrize("row, match", [
    ("A,1200,1200,0,0,1.01", r"holes\[A\]\.normal.*not a unit vector \(length 1\.010000"),
    ("A,1200,1200,0,0.1,-0.995", r"holes\[A\]\.normal.*points down"),
    ("A,1200,1200,0,,1", r"holes\[A\]\.ny.*all of nx, ny, nz"),
    ("A,1200,1200,0.0698,0,0.9976", r"holes\[A\]\.normal.*4\.00 deg from the sheet surface's normal"),
])
def test_bad_csv_normals_are_refused_in_one_line(tmp_path: Path, row: str, match: str) -> None:
    p = _job(tmp_path, f"id,x_mm,y_mm,nx,ny,nz\n{row}\n")
    with pytest.raises(ProblemError, match=match) as e:
        load_problem(p)
    assert "\n" not in str(e.value)


def test_a_normal_needs_all_three_columns(tmp_path: Path) -> None:
    p = _job(tmp_path, "id,x_mm,y_mm,nx,ny\nA,1200,1200,0,0\n")
    with pytest.raises(ProblemError, match=r"header\.nz.*all three columns"):
        load_problem(p)


def test_toml_hole_normal(tmp_path: Path) -> None:
    (tmp_path / "job.toml").write_text(f'name = "t"\nworkcell = "{WORKCELL}"\n[[holes]]\nid = "A"\nx_mm = 1200.0\n'
                                       f'y_mm = 1200.0\nnormal = [0.0, 0.01, 0.99995]\n')
    pr = load_problem(tmp_path / "job.toml")
    np.testing.assert_allclose(pr.hole_normal(pr.job.holes[0]), np.array([0.0, 0.01, 0.99995]) / math.hypot(0.01, 0.99995))


# --- surfaces ----------------------------------------------------------------------------------

def test_m3_surface_is_fitted_to_its_holes() -> None:
    """The real M3 job gives heights only: a tilted plane through them, slope ~1 deg."""
    pr = load_problem(PROBLEMS / "mrroc_m3.toml")
    sh = pr.sheet
    assert sh.shape is not None and sh.shape.degree == 1
    assert "tilted plane" in sh.shape_note and "19 holes" in sh.shape_note
    for h in pr.job.holes:
        assert abs(sh.surface.height(h.x, h.y) - h.z) < pr.workcell.process.position_tolerance
    slope = math.degrees(math.acos(float(pr.hole_normal(pr.job.holes[0])[2])))
    assert 0.8 < slope < 3.0


def test_cylinder_mesh_is_read_fitted_and_outlined() -> None:
    pr = load_problem(PROBLEMS / "skin_cylinder.toml")
    sh = pr.sheet
    assert sh.mesh is not None and sh.mesh.fit.max_residual <= MESH_FIT_TOLERANCE_MM
    # The outline is the mesh's boundary: its bounding box.
    xy = np.array(sh.outline)
    np.testing.assert_allclose(xy.min(axis=0), [700.0, CYL_Y0 - 440.0], atol=1e-6)
    np.testing.assert_allclose(xy.max(axis=0), [1740.0, CYL_Y0 + 440.0], atol=1e-6)
    rng = np.random.default_rng(3)
    x, y = rng.uniform(710, 1730, 200), rng.uniform(770, 1630, 200)
    exact = CROWN - CYL_R + np.sqrt(CYL_R**2 - (y - CYL_Y0) ** 2)
    # Facets are chords: at most cell^2 / (8 R) = 0.014 mm under the cylinder.
    assert np.abs(sh.mesh.height(x, y) - exact).max() < 0.02
    assert np.abs(sh.surface.height(x, y) - exact).max() < 0.02
    for h in pr.job.holes:  # the CAD normals agree with the fitted surface's
        ang = math.acos(min(1.0, float(np.dot(pr.hole_normal(h), sh.normal_at(h.x, h.y)))))
        assert ang < math.radians(0.05)
    tilt = max(math.degrees(math.acos(pr.hole_normal(h)[2])) for h in pr.job.holes)
    assert 5.0 < tilt < 10.0


def test_holes_without_z_lie_on_the_mesh() -> None:
    pr = load_problem(PROBLEMS / "skin_double.toml")
    for h in pr.job.holes:
        exact = 1591.6 - (h.x - 1217.0) ** 2 / 12000.0 - (h.y - 1200.0) ** 2 / 8000.0
        # Flat facets under a paraboloid of radii 4 and 6 m: chords of 28 mm sag 0.025 mm at most.
        assert pr.hole_z(h) == pytest.approx(exact, abs=0.03)
        n = np.array([(h.x - 1217.0) / 6000.0, (h.y - 1200.0) / 4000.0, 1.0])
        np.testing.assert_allclose(pr.hole_normal(h), n / np.linalg.norm(n), atol=1e-6)


def test_a_hole_off_the_mesh_surface_is_refused(tmp_path: Path) -> None:
    for f in ("skin_cylinder.stl",):
        (tmp_path / f).write_bytes((PROBLEMS / f).read_bytes())
    z = CROWN - CYL_R + math.sqrt(CYL_R**2 - 100.0**2) + 0.5
    p = _job(tmp_path, f"id,x_mm,y_mm,z_mm\nA,1200,1300,{z:.4f}\n", '[sheet]\nmesh = "skin_cylinder.stl"\nthickness_mm = 1.6\n')
    with pytest.raises(ProblemError, match=r"holes\[A\]\.z_mm.*\+0\.50\d mm off the sheet's top surface"):
        load_problem(p)


def test_mesh_refusals(tmp_path: Path) -> None:
    # A mesh that is not a height field: two layers over the same square.
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 5], [1, 0, 5], [1, 1, 5], [0, 1, 5]], float) * 100
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    with pytest.raises(ProblemError, match=r"sheet\.mesh.*(overlap|boundary)"):
        mesh_from_arrays(V, F, MESH_FIT_TOLERANCE_MM, "two.stl")
    # A wall: a facet on its edge seen from above.
    V2 = np.array([[0, 0, 0], [100, 0, 0], [100, 0, 50]], float)
    with pytest.raises(ProblemError, match=r"sheet\.mesh.*on its edge"):
        mesh_from_arrays(V2, np.array([[0, 1, 2]]), MESH_FIT_TOLERANCE_MM, "wall.stl")
    # A surface no smooth polynomial follows: a 5 mm step.
    xs, ys = np.meshgrid(np.linspace(0, 400, 21), np.linspace(0, 400, 21), indexing="ij")
    Z = np.where(xs > 200, 5.0, 0.0)
    V3 = np.column_stack([xs.ravel(), ys.ravel(), Z.ravel()])
    F3 = []
    for i in range(20):
        for j in range(20):
            a, b, c, d = i * 21 + j, (i + 1) * 21 + j, (i + 1) * 21 + j + 1, i * 21 + j + 1
            F3 += [(a, b, c), (a, c, d)]
    with pytest.raises(ProblemError, match=r"sheet\.mesh.*no smooth surface of degree <= 6"):
        mesh_from_arrays(V3, np.array(F3), MESH_FIT_TOLERANCE_MM, "step.stl")
    (tmp_path / "m.txt").write_text("x")
    with pytest.raises(ProblemError, match=r"sheet\.mesh.*STL, OBJ or PLY"):
        load_mesh(tmp_path / "m.txt")


def test_head_range_refuses_a_hole_out_of_reach_of_the_heads(tmp_path: Path) -> None:
    """Lift the whole cylinder 40 mm: its underside leaves the heads' 1545-1595 mm range; the
    refusal names a hole."""
    text = (PROBLEMS / "skin_cylinder.stl").read_text()
    out = []
    for line in text.splitlines():
        if line.strip().startswith("vertex"):
            _, x, y, z = line.split()
            line = f"      vertex {x} {y} {float(z) + 40.0:.4f}"
        out.append(line)
    (tmp_path / "up.stl").write_text("\n".join(out) + "\n")
    rows = (PROBLEMS / "skin_cylinder_holes.csv").read_text().splitlines()
    lifted = [rows[0], "id,x_mm,y_mm,nx,ny,nz"] + [",".join(r.split(",")[:3] + r.split(",")[4:]) for r in rows[2:]]
    p = _job(tmp_path, "\n".join(lifted) + "\n", '[sheet]\nmesh = "up.stl"\nthickness_mm = 1.6\n')
    pr = load_problem(p)
    with pytest.raises(Exception, match=r"hole C\d+.*height range"):
        make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST)))


# --- plans -------------------------------------------------------------------------------------

def _every(request: pytest.FixtureRequest, stem: str) -> int:
    """The share of the skin's holes planned (tests/plans.py: CI_EVERY; every hole with --slow)."""
    return plans.every(request.config, stem)


def _cylinder_settings(every: int):  # noqa: ANN202
    """The share's settings: the tour alone (plans.tour_only: these tests are about the normals,
    the mesh and the heads, not the order; the order search on a curved sheet: the doubly curved
    panel); with --slow, the whole job with every default."""
    return plans.tour_only() if every > 1 else None


@pytest.fixture(scope="module")
def cylinder_fast(request):
    every = _every(request, "skin_cylinder")
    return plans.problem("skin_cylinder", every), plans.plan_dict("skin_cylinder", _cylinder_settings(every),
                                                                  every=every)  # shared


def _drilled_along_normals(pr, plan: dict) -> None:
    """Every hole within 0.1 mm of its drill line and 0.5 deg of its own normal, at every
    stroke sample, by Pinocchio from the file's joints."""
    t = np.asarray(plan["robot"]["trajectory"]["t"])
    Q = np.asarray(plan["robot"]["trajectory"]["q"])
    chain = pr.workcell.robot.chain
    by_id = {h.id: h for h in pr.job.holes}
    for h in plan["holes"]:
        hole = by_id[h["id"]]
        n = pr.hole_normal(hole)
        p0 = np.array([hole.x, hole.y, pr.hole_z(hole)])
        m = np.where((t >= h["drill_start_s"]) & (t <= h["drill_end_s"]))[0]
        for k in m[:: max(1, len(m) // 25)]:
            M = tool_pose(chain, Q[k])
            rel = M.translation - p0
            assert np.linalg.norm(rel - (rel @ n) * n) < pr.workcell.process.position_tolerance
            assert math.acos(min(1.0, float(-M.rotation[:, 2] @ n))) < pr.workcell.process.axis_tolerance


def test_cylinder_plans_collision_free_along_each_normal(cylinder_fast, request) -> None:
    pr, plan = cylinder_fast
    assert validate_plan(plan) == []
    assert plan["clearance"]["min_mm"] >= plan["collision"]["clearance_mm"] - tol.CLEARANCE_MM
    # 40 holes with --slow, 10 in the default run.
    assert "mesh" in plan["sheet"] and len(plan["problem"]["hole_table"]) == -(-40 // _every(request, "skin_cylinder"))
    _drilled_along_normals(pr, plan)


def test_validator_checks_the_hole_table_normal_not_the_planners_copy(cylinder_fast) -> None:
    """Tilt one hole's normal in the problem's hole table by 1 deg (the planner's holes[] copy
    untouched): the validator names the hole and the hole table's normal."""
    _, plan = cylinder_fast
    bad = copy.deepcopy(plan)
    row = bad["problem"]["hole_table"][7]
    n = np.asarray(row["normal"])
    a = math.radians(1.0)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    row["normal"] = (R @ n).tolist()
    v = [str(x) for x in validate_plan(bad)]
    assert any(f"hole {row['id']}" in s and "hole table's normal" in s for s in v), v[:5]
    # The planner's copy tilted instead (the table untouched): the 3D view and the exports read
    # it, so the validator holds it to the table's normal too.
    bad = copy.deepcopy(plan)
    bad["holes"][7]["normal"] = (R @ np.asarray(bad["holes"][7]["normal"])).tolist()
    v = [str(x) for x in validate_plan(bad)]
    assert any(f"hole {bad['holes'][7]['id']}" in s and "holes[].normal is 1.000 deg off" in s for s in v), v[:5]
    bad = copy.deepcopy(plan)
    bad["holes"][7]["normal"] = [2.0 * c for c in bad["holes"][7]["normal"]]
    v = [str(x) for x in validate_plan(bad)]
    assert any("holes[].normal has length 2.000000, not a unit vector" in s for s in v), v[:5]
    # A sheet thicker than the stroke is deep: the holes would be blind.
    bad = copy.deepcopy(plan)
    bad["sheet"]["thickness_mm"] = bad["process"]["drill_depth_mm"] + 0.5
    v = [str(x) for x in validate_plan(bad)]
    assert any("not through the" in s and f"hole {bad['holes'][0]['id']}" in s for s in v), v[:5]
    bad = copy.deepcopy(plan)
    bad["problem"]["hole_table"][3]["x_mm"] += 0.5
    v = [str(x) for x in validate_plan(bad)]
    assert any(f"hole {bad['problem']['hole_table'][3]['id']}" in s and "not at the hole table's" in s for s in v), v[:5]


def test_validator_checks_the_mesh_surface(cylinder_fast) -> None:
    """Raise the file's mesh 1 mm: every hole lies off it and the heads no longer touch it."""
    _, plan = cylinder_fast
    bad = copy.deepcopy(plan)
    bad["sheet"]["mesh"]["vertices_mm"] = [[x, y, z + 1.0] for x, y, z in bad["sheet"]["mesh"]["vertices_mm"]]
    v = [str(x) for x in validate_plan(bad)]
    assert any("off the sheet's surface" in s for s in v), v[:5]
    assert any("head" in s and "underside" in s for s in v), v[:8]


def test_heads_hold_the_sheet_in_its_tangent_plane(cylinder_fast) -> None:
    """The validator's head solids conform to the sheet (a head on its spherical joint): the top
    face's corners lie on the underside within the cylinder's sag over the cup (57.7 mm from the
    centre at R 3500 mm: 0.48 mm) and the head's contact tolerance, where a level head would stand
    up to 6 mm through the sheet."""
    from coordplan.planfile.model import PlanFile
    from coordplan.validator import geometry as vg
    from coordplan.validator import obstacles as vo

    pr, plan = cylinder_fast
    typed = PlanFile.model_validate(plan)
    sag = (pr.workcell.fixture.head_side / math.sqrt(3.0)) ** 2 / (2 * 3500.0)
    worst_level = 0.0
    for s in plan["supports"]:
        head = np.asarray(s["head_position"], dtype=float)
        solid = vo.agent_solids(typed, s["base_pins"], head, "t", float(s.get("head_yaw_rad", 0.0)))[-1]
        corners = vg.cup_corners(head, pr.workcell.fixture.head_side, float(s.get("head_yaw_rad", 0.0)))
        for x, y in corners:
            under = _top(pr, x, y) - pr.sheet.thickness
            worst_level = max(worst_level, abs(head[2] - under))
        # The sag grows as 1 / cos^3 of the slope (6 deg: +1.6 %); the head's normal is the mesh's
        # (ring-averaged facets, ~0.05 deg off: 0.05 mm at the corners); the head's centre lies
        # within the contact tolerance (0.1 mm) of the underside: 1.5 x the sag and that covers all.
        tol_z = pr.workcell.process.position_tolerance
        assert solid.top <= max(_top(pr, x, y) for x, y in corners) - pr.sheet.thickness + 1.5 * sag + tol_z
    assert worst_level > 2.0  # a level head would be this far off the underside somewhere


def _top(pr, x: float, y: float) -> float:
    return float(pr.sheet.top_height(x, y))


def test_support_distances_are_measured_on_the_surface(cylinder_fast) -> None:
    """Every hole's head lies safe_d or more from it in x, y and max_support_d or less on the
    surface (the chord between the hole and the top surface over the head), recomputed from the
    problem's mesh; and a head moved to where it is inside max_support_d in x, y but not on the
    surface is refused (stroke support)."""
    pr, plan = cylinder_fast
    p = pr.workcell.process
    owner = {hid: s for s in plan["supports"] for hid in s["holes"]}
    for h in plan["holes"]:
        s = owner[h["id"]]
        hx, hy = s["head_position"][:2]
        pos = np.asarray(h["position"])
        assert np.hypot(hx - pos[0], hy - pos[1]) >= p.safe_d - 1e-6
        assert np.linalg.norm(np.array([hx, hy, _top(pr, hx, hy)]) - pos) <= p.max_support_d + 1e-6
    # The hole whose normal leans most: move its head downhill to 0.01 mm inside max_support_d in x, y.
    h = max(plan["holes"], key=lambda h: math.acos(min(1.0, h["normal"][2])))
    lean = math.degrees(math.acos(h["normal"][2]))
    assert lean > 2.0  # the cylinder's normals lean up to ~6 deg: the chord differs from x, y
    pos = np.asarray(h["position"])
    u = np.asarray(h["normal"][:2]) / np.linalg.norm(h["normal"][:2])
    r = p.max_support_d - 0.01
    head_xy = pos[:2] + r * u
    top = np.array([*head_xy, _top(pr, *head_xy)])
    assert np.linalg.norm(top - pos) > p.max_support_d + 0.1  # out of reach on the surface
    bad = copy.deepcopy(plan)
    s = next(s for s in bad["supports"] if h["id"] in s["holes"])
    s["head_position"][:2] = [float(head_xy[0]), float(head_xy[1])]
    s["head_position"][2] = _top(pr, *head_xy) - pr.sheet.thickness
    msgs = [str(v) for v in validate_plan(bad)]
    assert any(f"hole {h['id']}" in m and "[rule: stroke support]" in m for m in msgs), msgs[:6]


@pytest.mark.parametrize("mode", [Mode.FAST, Mode.PAPER], ids=lambda m: m.value)
def test_doubly_curved_panel_plans_in_both_modes(mode: Mode, request) -> None:
    every = _every(request, "skin_double")
    pr = plans.problem("skin_double", every)
    plan = plans.plan_dict("skin_double", plans.settings(mode.value), every)  # shared (test_model.py: fast)
    assert validate_plan(plan) == []
    assert plan["clearance"]["min_mm"] >= plan["collision"]["clearance_mm"] - tol.CLEARANCE_MM
    _drilled_along_normals(pr, plan)


@pytest.mark.slow
def test_cylinder_plans_in_paper_mode() -> None:
    pr = plans.problem("skin_cylinder")
    plan = plans.plan_dict("skin_cylinder", plans.settings("paper"))
    assert validate_plan(plan) == []
    _drilled_along_normals(pr, plan)


def test_a_steep_held_out_cylinder_plans_valid(tmp_path: Path, request) -> None:
    """A cylinder not among the reference problems: radius 2500 mm along x, a PLY mesh written
    here, six holes on its flanks (three a side, the tour alone; ten with --slow, every default)
    with CAD normals up to ~9 deg off vertical. It plans, and the plan passes the validator (before the heads were tilted with the
    sheet, the bit met a level head standing through the sheet beside a hole)."""
    import trimesh

    R, crown, y0 = 2500.0, 1591.6, 1200.0

    def z(x: float, y: float) -> float:
        return crown - R + math.sqrt(R * R - (y - y0) ** 2)

    xs, ys = np.linspace(720.0, 1720.0, 51), np.linspace(780.0, 1620.0, 43)
    V = np.array([(x, y, z(x, y)) for x in xs for y in ys])
    F = [(i * len(ys) + j, (i + 1) * len(ys) + j, (i + 1) * len(ys) + j + 1) for i in range(len(xs) - 1)
         for j in range(len(ys) - 1)] + [(i * len(ys) + j, (i + 1) * len(ys) + j + 1, i * len(ys) + j + 1)
                                         for i in range(len(xs) - 1) for j in range(len(ys) - 1)]
    trimesh.Trimesh(vertices=V, faces=np.array(F), process=False).export(tmp_path / "skin.ply")
    rows = ["id,x_mm,y_mm,z_mm,nx,ny,nz"]
    k = 0
    for y in (860.0, 1540.0):  # both flanks, 340 mm off the crown line: 7.8 deg
        for x in np.linspace(900.0, 1500.0, 5 if request.config.getoption("--slow") else 3):
            k += 1
            n = np.array([0.0, (y - y0) / R, math.sqrt(R * R - (y - y0) ** 2) / R])
            rows.append(f"S{k},{x:.3f},{y:.3f},{z(x, y):.4f},{n[0]:.6f},{n[1]:.6f},{n[2]:.6f}")
    p = _job(tmp_path, "\n".join(rows) + "\n", '[sheet]\nmesh = "skin.ply"\nthickness_mm = 1.6\n')
    pr = load_problem(p)
    lean = max(math.degrees(math.acos(pr.hole_normal(h)[2])) for h in pr.job.holes)
    assert lean > 7.5
    # The tour alone by default (plans.tour_only: the test is about the heads on a steep sheet, not
    # the order); with --slow, every default (the order search too).
    slow = request.config.getoption("--slow")
    plan, _ = split_timings(make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST)) if slow
                                      else plans.tour_only()).plan)
    assert validate_plan(plan) == []
