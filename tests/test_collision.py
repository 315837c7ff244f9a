"""Collision-free motion: the tool, the bodies, the NLP's clearance rows, the planner's sample
checks and the validator's coal pass, each against what the physical cell requires."""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import casadi as ca
import coal
import numpy as np
import plans
import pytest
import tolerances as tol
from conftest import WORKCELL

from coordplan.errors import InfeasibleError, ProblemError
from coordplan.kinematics.clearance import lowest_points, lowest_points_function
from coordplan.kinematics.dh import frames_numpy
from coordplan.kinematics.pinocchio_model import body_placements, geometry_model
from coordplan.kinematics.urdf import collision_model_from_urdf, model_from_urdf, to_urdf
from coordplan.manipulator import PathSettings
from coordplan.manipulator.nlp import POSE_ROWS, surface_key, waypoint_constraint
from coordplan.problem import Hole, Job, Problem, load_workcell
from coordplan.timing import Mode
from coordplan.validator import validate_plan


@pytest.fixture(scope="module")
def m3_fast():
    return plans.problem("mrroc_m3"), plans.plan_dict("mrroc_m3")  # shared (tests/plans.py)


def _random_q(robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(np.array(robot.lower_effective), np.array(robot.upper), size=(n, 6))


# --- the tool ------------------------------------------------------------------------------------

def test_the_drill_tip_is_not_in_the_flange_plane(workcell) -> None:
    """The default tool keeps the paper's TCP (120 mm from the J6 axis) and drills along the
    flange's -x axis: the flange is 120 mm above the tip, behind it along the drill axis."""
    robot = workcell.robot
    T = robot.tool_in_flange
    np.testing.assert_allclose(T[:3, 3], [-120.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [-1.0, 0.0, 0.0], atol=1e-12)  # drill axis = -x of the flange
    flange_in_tool = np.linalg.inv(T)[:3, 3]
    assert flange_in_tool[2] == pytest.approx(-120.0, abs=1e-9)  # 120 mm behind the tip, up the drill axis


def test_the_old_dh_row_tool_is_refused(tmp_path) -> None:
    text = WORKCELL.read_text()
    start = text.index("[robot.tool]")
    end = text.index("[[robot.bodies]]")
    old = text[:start] + "[robot.tool]\ntheta_deg = 0.0\nd_mm = 0.0\na_mm = -120.0\nalpha_deg = 0.0\n\n" + text[end:]
    p = tmp_path / "wc.toml"
    p.write_text(old)
    with pytest.raises(ProblemError, match=r"robot\.tool\.theta_deg .*no longer a DH row"):
        load_workcell(p)


def test_a_bit_too_short_for_the_clearance_is_refused(workcell) -> None:
    tool = dataclasses.replace(workcell.robot.tool, bit_stickout=15.0)
    with pytest.raises(ProblemError, match="bit_stickout_mm"):
        dataclasses.replace(workcell, robot=dataclasses.replace(workcell.robot, tool=tool))


# --- the bodies --------------------------------------------------------------------------------

def test_clearance_geometry_agrees_with_coal(workcell) -> None:
    """On seeded configurations, the lowest point of every body by the NLP's CasADi expressions
    equals coal's distance from the Pinocchio GeometryModel's shape to a slab far below."""
    chain = workcell.robot.chain
    gm = geometry_model(chain)
    shapes = {g.name: g.geometry for g in gm.geometryObjects}
    floor_top = -1.0e4
    slab = coal.Box(np.array([1e6, 1e6, 10.0]))
    slab_at = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, floor_top - 5.0]))
    Q = _random_q(workcell.robot, 200, seed=11)
    low, pts = lowest_points(chain, Q, prune=False)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    for k, q in enumerate(Q):
        M = body_placements(chain, q)
        for name in {cp.body for cp in pts}:
            cols = [i for i, cp in enumerate(pts) if cp.body == name]
            ours = float(low[k, 2, cols].min())
            res.clear()
            d = coal.distance(shapes[name], coal.Transform3s(M[name].rotation, M[name].translation), slab, slab_at, req, res)
            cyl = next(b for b in chain.bodies if b.name == name).shape.value == "cylinder"
            # Cylinders' rim is smoothed (conservative by at most r * 1e-3); capsules are exact.
            assert ours <= floor_top + d + tol.CLEARANCE_MM
            assert ours >= floor_top + d - (tol.CYLINDER_RIM_MM if cyl else tol.CLEARANCE_MM), (name, q)


def test_clearance_row_is_never_above_the_true_minimum_and_matches_fd(workcell) -> None:
    """The NLP's smooth-minimum clearance row: at most the lowest disc's height above the sheet
    (conservative), within log(P)/beta of it, and its gradient matches finite differences."""
    robot = workcell.robot
    surf = workcell.sheet.surface
    g = waypoint_constraint(robot, surface_key(surf))
    q = ca.SX.sym("q", 6)
    z = ca.DM.zeros(3)
    row = g(q, z, z, z, z, ca.DM(surf.coefficients))[POSE_ROWS]
    f = ca.Function("row", [q], [row, ca.gradient(row, q)])
    f_low, pts = lowest_points_function(robot.chain)
    for qv in _random_q(robot, 40, seed=12):
        val, grad = (np.asarray(v).ravel() for v in f(qv))
        heights = np.asarray(f_low(qv))[2] - surf.height(0.0, 0.0)
        assert val[0] <= heights.min() + 1e-9
        assert val[0] >= heights.min() - math.log(len(pts)) / 0.3 - 1e-9
        fd = np.array([(float(f(qv + h)[0]) - float(f(qv - h)[0])) / (2 * tol.FD_STEP_RAD)
                       for h in np.eye(6) * tol.FD_STEP_RAD])
        np.testing.assert_allclose(grad, fd, atol=tol.CLEARANCE_FD_MM_PER_RAD, rtol=1e-6)


def test_urdf_carries_the_collision_bodies(workcell) -> None:
    """export-urdf writes every body: a cylinder for each, and a capsule's two end spheres."""
    chain = workcell.robot.chain
    text = to_urdf(chain)
    model = model_from_urdf(text)
    gm = collision_model_from_urdf(text, model)
    capsules = sum(1 for b in chain.bodies if b.shape.value == "capsule")
    assert len(gm.geometryObjects) == len(chain.bodies) + 2 * capsules
    # A capsule's end sphere in the URDF sits at the body's end in the world (metres vs mm).
    import pinocchio as pin

    q = _random_q(workcell.robot, 1, seed=13)[0]
    data, gdata = model.createData(), gm.createData()
    pin.updateGeometryPlacements(model, data, gm, gdata, q)
    F = frames_numpy(chain, q)
    spheres = [gdata.oMg[i].translation * 1000.0 for i, g in enumerate(gm.geometryObjects)
               if isinstance(g.geometry, coal.Sphere)]
    for b in chain.bodies:
        if b.shape.value != "capsule":
            continue
        for end in (b.a, b.b):
            want = F[b.frame][:3, :3] @ np.array(end) + F[b.frame][:3, 3]
            assert min(np.linalg.norm(p - want) for p in spheres) < tol.URDF_POSITION_MM, b.name


# --- plans ---------------------------------------------------------------------------------------

def _independent_heights(plan: dict, every: int = 7) -> tuple[float, float, str]:
    """The smallest height above the sheet of any arm or spindle body, recomputed from the paper's
    DH table by plain numpy (no coal, no planner or validator code), at every ``every``-th sample;
    with its time and body. Capsules: lowest end minus the radius; cylinders: lowest end minus
    r sqrt(1 - u_z^2); the sheet's height under that point from the file's polynomial."""
    r = plan["robot"]
    t = np.asarray(r["trajectory"]["t"])
    Q = np.asarray(r["trajectory"]["q"])
    base, tool = np.asarray(r["base_in_world"]), np.asarray(r["tool"])
    dh = [(0.0, -600.0, 300.0, -90.0), (-90.0, 0.0, -700.0, 0.0), (0.0, 0.0, -185.0, -90.0), (0.0, 624.0, 0.0, 90.0),
          (0.0, 0.0, 0.0, -90.0), (0.0, 255.0, 0.0, 0.0)]  # paper, Table 1: theta offset, d, a, alpha (deg, mm)
    sh = plan["sheet"]
    surf = sh["surface"]

    def height(x: float, y: float) -> float:
        u = (x - surf["centre_mm"][0]) / surf["scale_mm"]
        v = (y - surf["centre_mm"][1]) / surf["scale_mm"]
        mons = [(i, d - i) for d in range(surf["degree"] + 1) for i in range(d, -1, -1)]
        return sum(c * u**i * v**j for c, (i, j) in zip(surf["coefficients_mm"], mons))

    best, when, who = math.inf, 0.0, ""
    for k in range(0, len(Q), every):
        T = base.copy()
        frames = [T]
        for qk, (th, d, a, al) in zip(Q[k], dh):
            th, al = qk + math.radians(th), math.radians(al)
            A = np.array([[math.cos(th), -math.sin(th) * math.cos(al), math.sin(th) * math.sin(al), a * math.cos(th)],
                          [math.sin(th), math.cos(th) * math.cos(al), -math.cos(th) * math.sin(al), a * math.sin(th)],
                          [0, math.sin(al), math.cos(al), d], [0, 0, 0, 1]])
            T = T @ A
            frames.append(T)
        frames.append(T @ tool)
        for b in r["bodies"]:
            if b["frame"] == 0 or b["cutting"]:
                continue
            F = frames[b["frame"]]
            ends = [F[:3, :3] @ np.array(p) + F[:3, 3] for p in (b["a_mm"], b["b_mm"])]
            low = min(ends, key=lambda e: e[2])
            if b["shape"] == "capsule":
                z = low[2] - b["radius_mm"]
            else:
                u = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
                z = low[2] - b["radius_mm"] * math.sqrt(max(0.0, 1 - u[2] ** 2))
            h = z - height(low[0], low[1])
            if h < best:
                best, when, who = h, float(t[k]), b["name"]
    return best, when, who


@pytest.mark.parametrize("mode", [Mode.FAST, Mode.PAPER], ids=lambda m: m.value)
def test_every_body_clears_the_sheet_by_the_dh_table(mode: Mode, m3_fast) -> None:
    """The validator's coal minimum, the planner's sample check and an independent recomputation
    from the paper's DH table agree that no body comes within the clearance of the sheet."""
    if mode == Mode.FAST:
        _, plan = m3_fast
    else:
        plan = plans.plan_dict("paper_close_even", plans.settings(mode.value))
    clearance = plan["collision"]["clearance_mm"]
    assert plan["clearance"]["min_mm"] >= clearance - tol.CLEARANCE_MM
    assert plan["diagnostics"]["timing"]["checks"]["min_clearance_mm"] >= clearance - tol.CLEARANCE_MM
    ours, when, who = _independent_heights(plan)
    # The height above the sheet bounds the distance to it from above (a tilted sheet: by cos).
    assert ours >= clearance - tol.CLEARANCE_MM, (who, when, ours)


def test_validator_bounds_never_exceed_coal(m3_fast) -> None:
    """The validator skips coal where its vectorised lower bound is above the clearance: on
    random placements of every body near every kind of obstacle of a real plan, the bound is at
    most coal's exact distance."""
    from coordplan.planfile.model import PlanFile
    from coordplan.validator import collision as vc
    from coordplan.validator import geometry as vg
    from coordplan.validator import obstacles as vo

    _, plan = m3_fast
    typed = PlanFile.model_validate(plan)
    rng = np.random.default_rng(21)
    bodies = [b for b in vc._bodies(typed.robot) if b.frame >= 1]
    obstacles = vo.sheet_obstacles(typed) + vo.bench_obstacles(typed) + vo.fixture_obstacles(typed)
    kinds: dict[str, Any] = {}
    for ob in obstacles:
        kinds.setdefault(ob.name.split(" ")[0], ob)
    assert {"sheet", "pin", "agent-base", "agent-pkm", "agent-head"} <= set(kinds)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    n = 300
    for body in bodies:
        L = float(np.linalg.norm(np.subtract(body.b, body.a)))
        for ob in kinds.values():
            if ob.xy is not None:
                xy = ob.xy[:2]
            elif ob.poly is not None:
                xy = np.mean(ob.poly, axis=0)
            else:
                xy = ob.placement.getTranslation()[:2]
            centre = np.array([*xy, ob.top])
            a = centre + rng.normal(0.0, 150.0, (n, 3)) + np.array([0.0, 0.0, body.radius])
            u = rng.normal(size=(n, 3))
            b = a + u / np.linalg.norm(u, axis=1)[:, None] * L
            low = vc._lowest(body, a, b)
            bound = vc._lower_bound(body, ob, a, b, low)
            shape = vc._shape(body)
            for k in range(n):
                res.clear()
                d = coal.distance(shape, vg.segment_placement(a[k], b[k]), ob.shape, ob.placement, req, res)
                if d > 0.0:  # coal reports penetration depth differently; only clear pairs matter
                    assert bound[k] <= d + tol.CLEARANCE_BOUND_MM, (body.name, ob.name, bound[k], d)


def test_validator_minimum_is_coal_minimum_over_every_sample(m3_fast, monkeypatch) -> None:
    """The reported clearance (branch and bound over samples, in chunks) equals the minimum of
    coal's distance from each arm body to the sheet computed at every sample: on the 500 samples
    around the plan's tightest spot, in chunks of 120 (so that the bound prunes across chunks; the
    brute force costs ~25 ms a sample)."""
    from coordplan.planfile.model import PlanFile
    from coordplan.validator import chain as vch
    from coordplan.validator import collision as vc
    from coordplan.validator import geometry as vg
    from coordplan.validator import obstacles as vo

    _, plan = m3_fast
    typed = PlanFile.model_validate(plan)
    t = np.asarray(plan["robot"]["trajectory"]["t"])
    Q = np.asarray(plan["robot"]["trajectory"]["q"])
    k0 = max(0, int(np.searchsorted(t, plan["clearance"]["time_s"])) - 250)
    t, Q = t[k0:k0 + 500], Q[k0:k0 + 500]
    monkeypatch.setattr(vc, "CHUNK", 120)
    _, report = vc.check_collisions(typed, t, Q, lambda *a: a)
    F = vch.dh_frames(typed.robot, Q)
    sheet = vo.sheet_obstacles(typed)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    brute = math.inf
    for body in vc._bodies(typed.robot):
        if body.frame < 1 or body.cutting:
            continue
        a, b = vc._ends(F, body)
        shape = vc._shape(body)
        for k in range(len(t)):
            for ob in sheet:
                res.clear()
                brute = min(brute, coal.distance(shape, vg.segment_placement(a[k], b[k]), ob.shape, ob.placement, req, res))
    assert report.minimum == pytest.approx(brute, abs=vc.REPORT_TOL_MM + vc.REPORT_TOL_MARGIN * (brute - plan["collision"]["clearance_mm"]))


def test_arm_pushed_into_the_sheet_is_rejected(m3_fast) -> None:
    """Edit the trajectory so the elbow drops: the validator names the time, the body and the
    sheet."""
    _, plan = m3_fast
    bad = copy.deepcopy(plan)
    q = np.asarray(bad["robot"]["trajectory"]["q"])
    t = np.asarray(bad["robot"]["trajectory"]["t"])
    mid = len(q) // 2
    # Lowering the upper arm (J2 towards 0) lowers every body after it.
    for k in range(mid - 20, mid + 20):
        q[k, 1] -= math.radians(25.0) * (1 - abs(k - mid) / 20)
    bad["robot"]["trajectory"]["q"] = q.tolist()
    v = [x for x in validate_plan(bad) if x.reason.endswith("mm)") and "sheet" in x.reason and x.what.startswith("robot body")]
    assert v, "an arm pushed into the sheet must be caught"
    assert all(t[mid - 20] - 1e-6 <= x.time <= t[mid + 20] + 1e-6 for x in v), [str(x) for x in v]
    assert any(("reaches into the sheet" in x.reason) or ("from the sheet" in x.reason) for x in v)


def test_bit_below_the_surface_outside_a_stroke_is_rejected(m3_fast) -> None:
    _, plan = m3_fast
    bad = copy.deepcopy(plan)
    t = np.asarray(bad["robot"]["trajectory"]["t"])
    q = np.asarray(bad["robot"]["trajectory"]["q"])
    # During a transfer (between the first two holes) drop the whole arm 8 mm: J2 and J3 together.
    h1, h2 = bad["holes"][0], bad["holes"][1]
    m = np.where((t > h1["drill_end_s"] + 0.05) & (t < h2["drill_start_s"] - 0.05))[0]
    assert len(m) > 4
    base = q.copy()
    for dq in np.linspace(0.0, 0.05, 11):
        q[m, 1] = base[m, 1] - dq
        bad["robot"]["trajectory"]["q"] = q.tolist()
        v = [str(x) for x in validate_plan(bad)]
        if any("robot body bit" in s for s in v):
            break
    assert any("robot body bit" in s and "sheet" in s for s in v), v[:5]


def test_wrist_folded_into_the_upper_arm_is_rejected(m3_fast) -> None:
    _, plan = m3_fast
    bad = copy.deepcopy(plan)
    q = np.asarray(bad["robot"]["trajectory"]["q"])
    q[3:6] = np.radians([180.0, 60.0, -170.0, 0.0, 180.0, 0.0])  # the tool folded back into the upper arm
    bad["robot"]["trajectory"]["q"] = q.tolist()
    v = [str(x) for x in validate_plan(bad)]
    assert any("robot body" in s and ("upper arm" in s or "column" in s or "elbow" in s) for s in v), v[:8]


def test_a_hole_no_pose_reaches_collision_free_is_refused_by_name(workcell) -> None:
    """A hole in the far corner of the default sheet (in its edge margin, issue 28): the refusal names
    the hole and the body."""
    from coordplan.pipeline.screen import screen

    pr = Problem(workcell, Job("corner", (Hole("C1", 700.0, 1600.0),)))
    with pytest.raises(InfeasibleError, match=r"^hole C1: (no collision-free pose: the \w[\w ]* would be|out of)"):
        screen(pr)


def test_a_home_pose_inside_the_sheet_is_refused(workcell) -> None:
    """The paper's home (180, 0, -90, 0, 0, 0) deg hangs the elbow below the sheet in this cell."""
    from coordplan.manipulator import solve_path

    robot = dataclasses.replace(workcell.robot, home=tuple(math.radians(v) for v in (180, 0, -90, 0, 0, 0)))
    pr = Problem(dataclasses.replace(workcell, robot=robot), Job("one", (Hole("A", 1250.0, 1200.0),)))
    with pytest.raises(InfeasibleError, match=r"^robot\.home_deg: the home pose is not clear of the sheet: the elbow"):
        solve_path(pr, PathSettings())
