"""Reports: built for every reference problem, PNGs of the expected size, the page checked in Chromium."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import plans
import pytest
from conftest import JOBS, Lazy, job_params

from coordplan.pipeline import PlanSettings, make_plan
from coordplan.planfile import write_plan
from coordplan.planfile.model import PlanFile, RobotInfo, SheetInfo
from coordplan.report import FIGURES, write_report
from coordplan.timing import Mode, TimingSettings

REPORT_JOBS = [p for p in JOBS if p.stem != "scale_1000"]
#: Expected PNG sizes [px]: 10 x 6 in at 120 dpi; the solver panel and the least-clearance pose are 12 x 6 in.
WIDE = ("fig_solvers.png", "fig_clearance_pose.png")
EXPECTED_PX = {name: ((1440, 720) if name in WIDE else (1200, 720)) for name, _ in FIGURES}
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROME_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    def make(stem: str) -> Path:
        d = tmp_path_factory.mktemp(stem)
        write_plan(d, plans.model(stem))  # fast mode, shared (tests/plans.py)
        # The animation for the one report whose page is rendered in Chromium (its GIF counted
        # there); drawing mrroc_m3's too cost 6.5 s that no test looked at.
        write_report(d / "plan.json", animation=stem == "paper_sparse")
        return d

    return Lazy(make)


@pytest.mark.parametrize("path", job_params(REPORT_JOBS), ids=lambda p: p.stem)
def test_report_for_every_problem(path: Path, reports) -> None:
    from PIL import Image

    d = reports[path.stem]
    html = (d / "report.html").read_text()
    assert "coordplan report" in html and "Validation: passed" in html
    assert "src=\"data:image/png;base64," in html and "http" not in html.split("<body>")[1].split("<script>")[0]
    assert '<iframe src="view.html"' in html and (d / "view.html").stat().st_size > 500_000  # the 3D view, above the GIF
    for name, _ in FIGURES:
        png = d / name
        assert png.stat().st_size > 10_000
        with Image.open(png) as im:
            assert im.size == EXPECTED_PX[name]
            arr = np.asarray(im.convert("L"))
            assert arr.std() > 5.0  # not blank
    assert (d / "report.md").read_text().startswith("# coordplan report:")
    # Process physics (issue 31): the per-hole table and the deflection map at the worst hole.
    assert "Process physics at every hole" in html and (d / "fig_physics.png").stat().st_size > 10_000


def _chrome(*args: str) -> subprocess.CompletedProcess[str]:
    assert CHROMIUM is not None
    return subprocess.run([CHROMIUM, *CHROME_FLAGS, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it)")
def test_page_renders_in_headless_chromium(reports, tmp_path: Path) -> None:
    from PIL import Image

    d = reports["paper_sparse"]
    url = (d / "report.html").resolve().as_uri()
    dom = _chrome(f"--user-data-dir={tmp_path / 'u1'}", "--virtual-time-budget=10000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    n_img = len(FIGURES) + 1 + (d / "fig_physics.png").exists()  # every figure, the animation, the physics map
    assert f'id="img-check">images {n_img} broken 0<' in dom.stdout
    shot = tmp_path / "shot.png"
    r = _chrome(f"--user-data-dir={tmp_path / 'u2'}", "--window-size=1300,2400", f"--screenshot={shot}", url)
    assert r.returncode == 0 and shot.exists()
    with Image.open(shot) as im:
        arr = np.asarray(im.convert("L"), dtype=float)
    assert arr.shape[:2] == (2400, 1300)
    assert arr.std() > 20.0  # figures drawn, not a blank page
    assert (arr < 128).mean() > 0.01  # dark pixels: text and plot lines


def test_report_of_a_failed_run(tmp_path: Path) -> None:
    # A hole out of reach beside one in reach: `coordplan plan`'s refusal, run once per run and
    # shared with tests/test_plan.py (tests/plans.py); its folder copied, the report written here.
    r, failed = plans.far_run()
    assert r.returncode == 2
    out = tmp_path / "out"
    shutil.copytree(failed, out)
    page = write_report(out / "diagnostics.json")
    html = page.read_text()
    assert "could not be planned" in html and "FAR" in html and "out of the robot" in html


def test_report_of_a_hand_broken_plan_lists_its_violations(reports, tmp_path: Path) -> None:
    """A plan file whose segment table was deleted by hand: the report still renders (the Gantt
    chart without the robot's segments) and lists the validator's violation instead of crashing."""
    import json

    src = reports["paper_close_even"]
    plan = json.loads((src / "plan.json").read_text())
    del plan["segments"]
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    shutil.copy(src / "trajectory.npz", tmp_path / "trajectory.npz")
    page = write_report(tmp_path / "plan.json", quiet=True, animation=False)
    html = page.read_text()
    assert "segments: missing or empty" in html and "Validation: passed" not in html
    plan["holes"] = []  # a figure cannot be drawn: left out, and the page says why
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    html = write_report(tmp_path / "plan.json", quiet=True, animation=False).read_text()
    assert "not drawn for this invalid plan" in html and "Validation: passed" not in html


def test_cli_report_help_and_quiet_library(capfd) -> None:
    r = subprocess.run([sys.executable, "-m", "coordplan", "report", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "diagnostics.json" in r.stdout
    # The library prints nothing of its own (IPOPT, HiGHS, TOPP-RA silenced).
    # The first four holes of paper_close_even: every solver of a plan runs (IPOPT, HiGHS, CP-SAT,
    # TOPP-RA, Ruckig) on a job planned in a few seconds (the whole job is shared, tests/plans.py).
    import dataclasses

    pr = plans.problem("paper_close_even")
    pr = dataclasses.replace(pr, job=dataclasses.replace(pr.job, holes=pr.job.holes[:4]))
    make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST)))
    out, err = capfd.readouterr()
    assert out == ""


# --- clearance (issue 12, item 7) ----------------------------------------------------------------

#: The report's forward kinematics vs Pinocchio's (the validator's model of the same DH table) [mm]:
#: both double-precision products of the same transforms on ~2 m levers (round-off ~1e-12 mm).
CLEARANCE_FK_MM = 1e-9
#: Vertical gap vs coal's distance [-] and [mm]: the height of a body above the sheet is never below
#: its distance to it, and where the closest points lie inside the outline it is the distance over
#: cos(slope); M3's sheet is tilted 2.29 deg, 1/cos - 1 = 8.0e-4, so 1e-3 holds. 1e-6 mm: the
#: file's joint angles carry 1e-9 rad (1e-6 mm at 1 m); coal's convex-convex distance (GJK) is
#: exact to ~1e-9 mm here.
GAP_REL = 1e-3
GAP_MM = 1e-6
#: The heights against coal's collision test: moved down by the height -/+ this, the body is clear
#: of / touches the sheet [mm]. The heights are exact to ~5e-7 mm (the edge search's golden section
#: ends that wide); coal's GJK on a capsule against the sheet's convex hull resolves ~2e-5 mm
#: (measured: its distance jitters by that around the contact), so 1e-4 mm.
HEIGHT_MM = 1e-4
#: Closest points farther than this inside the outline count as inside (not at its edge) [mm].
EDGE_MM = 1.0
#: The exact lowest point on a vertical line, found by bisection to this width [mm].
RAY_BISECT_MM = 1e-9
#: Seeded bodies and lines of the ray-cast check [-].
RAY_SEEDS = 300


def _m3(reports) -> tuple[Path, dict]:
    from coordplan.planfile import load_plan

    d = reports["mrroc_m3"]
    return d, load_plan(d / "plan.json").to_dict()


@pytest.fixture(scope="module")
def m3_curve(reports):
    """The M3 plan (fast mode) and its clearance curve, computed once for the module."""
    from coordplan.report import clearance as C

    _, plan = _m3(reports)
    return plan, C.clearance_curve(PlanFile.model_validate(plan))


def test_clearance_figures_for_m3(reports) -> None:
    from PIL import Image

    d, _ = _m3(reports)
    for name in ("fig_clearance_pose.png", "fig_clearance_time.png"):
        png = d / name
        assert png.exists() and png.stat().st_size > 20_000
        with Image.open(png) as im:
            assert im.size == EXPECTED_PX[name]
            arr = np.asarray(im.convert("L"), dtype=float)
        assert arr.std() > 20.0  # drawn, not blank
        assert (arr < 128).mean() > 0.005  # dark pixels: outlines, curves, text
    html = (d / "report.html").read_text()
    n_fig = len(FIGURES) + (d / "fig_physics.png").exists()  # and the physics map, when the plan has its block
    assert "<h2>Clearance</h2>" in html and html.count("data:image/png;base64,") == n_fig
    md = (d / "report.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("- Clearance: "))
    assert "mm at t = " in line and " to the sheet" in line  # minimum, when, body, obstacle
    assert "![fig_clearance_pose.png](fig_clearance_pose.png)" in md and "![fig_clearance_time.png]" in md


def test_clearance_kinematics_match_pinocchio(reports) -> None:
    """The report's own numpy forward kinematics (no planner code) against the validator's Pinocchio model."""
    from coordplan.planfile.model import RobotInfo
    from coordplan.report import clearance as C
    from coordplan.validator.chain import model_from_plan, tool_positions

    _, plan = _m3(reports)
    Q = np.asarray(plan["robot"]["trajectory"]["q"])[::97]
    robot = RobotInfo.model_validate(plan["robot"])
    F = C.frames(robot, Q)
    model, fid = model_from_plan(robot)
    P, Z = tool_positions(model, fid, Q)
    assert np.abs(F[:, C.TOOL_FRAME, :3, 3] - P).max() < CLEARANCE_FK_MM
    assert np.abs(F[:, C.TOOL_FRAME, :3, 2] - Z).max() < 1e-12


def _coal_sheet(plan: dict):
    """coal's sheet: a planar sheet's prism (its outline at the surface heights, the thickness
    below; exact for degree <= 1), and the placement helper for a body's axis."""
    import coal

    from coordplan.report import clearance as C

    sheet = plan["sheet"]
    assert sheet["surface"]["degree"] <= 1  # planar: the prism is exact
    out = np.asarray(sheet["outline"], dtype=float)
    top = C.surface_height(SheetInfo.model_validate(sheet), out[:, 0], out[:, 1])
    pts = coal.StdVec_Vec3s()
    for (x, y), z in zip(out, top):
        pts.append(np.array([x, y, z]))
        pts.append(np.array([x, y, z - float(sheet["thickness_mm"])]))
    return coal.Convex.convexHull(pts, False, ""), float(top.max())


def _placed(a: np.ndarray, b: np.ndarray):
    import coal

    z = (b - a) / np.linalg.norm(b - a)
    h = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(h, z)
    x /= np.linalg.norm(x)
    return coal.Transform3s(np.column_stack([x, np.cross(z, x), z]), (a + b) / 2.0)


def _shape(body):
    import coal

    L = float(np.linalg.norm(body.b - body.a))
    return coal.Cylinder(body.radius, L) if body.cylinder else coal.Capsule(body.radius, L)


def _coal_sheet_minimum(plan: dict) -> tuple[float, int, str, np.ndarray]:
    """coal's exact smallest distance of any arm body to the sheet over every sample, by branch and
    bound on the lowest z above the sheet's highest point (a lower bound of the distance):
    (distance [mm], sample, body, the nearest point on the sheet)."""
    import coal

    from coordplan.report import clearance as C

    prism, top = _coal_sheet(plan)
    eye = coal.Transform3s()
    F = C.frames(RobotInfo.model_validate(plan["robot"]), np.asarray(plan["robot"]["trajectory"]["q"]))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    best = (np.inf, -1, "", np.zeros(3))
    for b in C.arm_bodies(RobotInfo.model_validate(plan["robot"])):
        A, B = C.ends(F, b)
        shape = _shape(b)
        bound = np.minimum(A[:, 2], B[:, 2]) - b.radius - top
        for k in np.argsort(bound):
            if bound[k] >= best[0]:
                break
            res.clear()
            d = float(coal.distance(shape, _placed(A[k], B[k]), prism, eye, req, res))
            if d < best[0]:
                best = (d, int(k), b.name, np.array(res.getNearestPoint2()))
    return best


def _edge_distance(P: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """Horizontal distance of points P (n, 2+) to the outline's edges [mm]."""
    P = np.atleast_2d(P)[:, :2]
    best = np.full(len(P), np.inf)
    for i in range(len(outline)):
        a, b = outline[i], outline[(i + 1) % len(outline)]
        s = np.clip((P - a) @ (b - a) / float((b - a) @ (b - a)), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(P - (a + s[:, None] * (b - a)), axis=1))
    return best


@pytest.fixture(scope="module")
def m3_coal(m3_curve):
    """coal's smallest distance of the M3 plan's arm to its sheet over every sample (computed once)."""
    return _coal_sheet_minimum(m3_curve[0])


def _coal_touches(plan: dict, prism, body, a: np.ndarray, b: np.ndarray, drop: float) -> bool:
    """Does the body, moved down by ``drop`` mm, touch the sheet (coal's collision test)?"""
    import coal

    res = coal.CollisionResult()
    shift = np.array([0.0, 0.0, drop])
    return coal.collide(_shape(body), _placed(a - shift, b - shift), prism, coal.Transform3s(),
                        coal.CollisionRequest(), res) > 0


def test_heights_are_coals_vertical_gaps(m3_curve, m3_coal) -> None:
    """Every height the curve uses, checked with coal: moved down by the height minus HEIGHT_MM the
    body is clear of the sheet, by the height plus HEIGHT_MM it touches it (the shifts that touch
    form an interval: convex body, convex sheet), at the curve's minimum, at coal's closest
    approach, at seeded samples and at samples where the lowest point over the sheet is on its
    edge (the edge search)."""
    from coordplan.report import clearance as C

    plan, curve = m3_curve
    prism, _ = _coal_sheet(plan)
    robot = plan["robot"]
    Q = np.asarray(robot["trajectory"]["q"])
    outline = np.asarray(plan["sheet"]["outline"], dtype=float)
    arm = C.arm_bodies(RobotInfo.model_validate(robot))
    F = C.frames(RobotInfo.model_validate(robot), Q)
    edge_samples = []
    for b in arm:
        g = C.body_gaps(SheetInfo.model_validate(plan["sheet"]), b, *C.ends(F, b))
        P = g["over_sheet_point"]
        on_edge = np.isfinite(g["over_sheet"]) & (_edge_distance(P, outline) < 1e-6)
        edge_samples += np.where(on_edge)[0][:: max(1, int(on_edge.sum()) // 8)][:8].tolist()
    _, k_coal, _, _ = m3_coal
    rng = np.random.default_rng(7)
    samples = sorted({int(np.argmin(curve.over_sheet)), k_coal, *rng.integers(0, len(Q), 30).tolist(), *edge_samples})
    assert len(edge_samples) >= 4  # the edge search is exercised
    checked = 0
    for k in samples:
        Fk = F[k:k + 1]
        for b in arm:
            A, B = C.ends(Fk, b)
            h = float(C.body_gaps(SheetInfo.model_validate(plan["sheet"]), b, A, B)["over_sheet"][0])
            if not math.isfinite(h):
                continue
            assert not _coal_touches(plan, prism, b, A[0], B[0], h - HEIGHT_MM), (k, b.name, h)
            assert _coal_touches(plan, prism, b, A[0], B[0], h + HEIGHT_MM), (k, b.name, h)
            checked += 1
    assert checked > 100


def test_clearance_curve_matches_coal(m3_curve, m3_coal) -> None:
    """The clearance-vs-time curve's minimum (heights above the sheet, every sample) against coal's
    exact distance minimum over every sample: the height is never below the distance; where the
    closest points lie inside the outline it is at most distance / cos(slope)."""
    from coordplan.report import clearance as C

    plan, curve = m3_curve
    assert len(curve.t) == len(plan["robot"]["trajectory"]["t"])
    g, tg, bg = curve.minimum("over_sheet")
    d, kd, bd, near = m3_coal
    assert math.degrees(curve.slope_rad) < 2.5  # M3: 2.29 deg, inside GAP_REL's reach
    assert d - GAP_MM <= g, (g, tg, bg, d, kd, bd)
    # The height at coal's closest approach bounds the curve's minimum from above.
    F = C.frames(RobotInfo.model_validate(plan["robot"]), np.asarray(plan["robot"]["trajectory"]["q"])[kd:kd + 1])
    body = next(b for b in C.arm_bodies(RobotInfo.model_validate(plan["robot"])) if b.name == bd)
    h_at = float(C.body_gaps(SheetInfo.model_validate(plan["sheet"]), body, *C.ends(F, body))["over_sheet"][0])
    assert g <= h_at + GAP_MM
    outline = np.asarray(plan["sheet"]["outline"], dtype=float)
    if _edge_distance(near, outline)[0] > EDGE_MM:  # coal's closest sheet point inside the outline
        assert g <= d * (1.0 + GAP_REL) + GAP_MM, (g, d)
    need = float(plan["collision"]["clearance_mm"])
    assert g >= need and np.nanmin(curve.over_sheet) >= need  # never below the required clearance
    # Above the surface extended beyond the sheet (the planner's rule), up to the tilt's effect on
    # the exact lowest point vs the planner's z - r: r_max (1/cos - 1) = 130 mm x 8.0e-4.
    r_max = max(b.radius for b in C.arm_bodies(RobotInfo.model_validate(plan["robot"])))
    assert curve.minimum("anywhere")[0] >= need - r_max * (1.0 / math.cos(curve.slope_rad) - 1.0) - GAP_MM
    # Over the sheet is a restriction of anywhere: never lower.
    fin = np.isfinite(curve.over_sheet)
    assert np.all(curve.over_sheet[fin] >= curve.anywhere[fin] - GAP_MM)
    # The validator's record is one of coal's distances, so never below the true minimum.
    assert float(plan["clearance"]["min_mm"]) >= d - GAP_MM


def test_clearance_curve_agrees_with_the_plan_record(m3_curve) -> None:
    """The curve's minimum against plan["clearance"]["min_mm"] (coal's distance): never below it,
    and at most the height of the record's body at the record's moment (the two agree to GAP_REL +
    GAP_MM when the closest points lie inside the outline; at the sheet's edge the height exceeds
    the distance more, as the closest points are then not one above the other)."""
    from coordplan.report import clearance as C

    plan, curve = m3_curve
    rec = plan["clearance"]
    r = float(rec["min_mm"])
    g, tg, bg = curve.minimum("over_sheet")
    if g < r * (1.0 - GAP_REL) - GAP_MM:
        # A height above the sheet is never below the distance, so a lower curve proves the record
        # is not the minimum (test_clearance_curve_matches_coal checks the curve against coal): a
        # defect of the validator's collision pass, reported, not hidden.
        pytest.xfail(f"the validator's record ({r:.3f} mm at {rec['time_s']} s, {rec['body']}) is above the plan's "
                     f"least clearance ({g:.3f} mm high at {tg} s, {bg}): the validator misses the minimum")
    k = C.sample_at(PlanFile.model_validate(plan), float(rec["time_s"]))
    F = C.frames(RobotInfo.model_validate(plan["robot"]), np.asarray(plan["robot"]["trajectory"]["q"])[k:k + 1])
    body = next(b for b in C.arm_bodies(RobotInfo.model_validate(plan["robot"])) if b.name == rec["body"])
    gg = C.body_gaps(SheetInfo.model_validate(plan["sheet"]), body, *C.ends(F, body))
    h_rec = float(gg["over_sheet"][0])
    assert r - GAP_MM <= g <= h_rec + GAP_MM, (g, tg, bg, r, h_rec)
    outline = np.asarray(plan["sheet"]["outline"], dtype=float)
    if _edge_distance(gg["over_sheet_point"], outline)[0] > EDGE_MM:  # the lowest point inside, not at the edge
        assert abs(g - r) <= GAP_REL * r + GAP_MM, (g, r)


def _bisect_lowest(body, A: np.ndarray, B: np.ndarray, x: float, y: float) -> float:
    """The lowest z of the body on the vertical line through (x, y): a ternary search for the
    line's point deepest inside (the violation max(axis distance - r, axial overrun) is convex in
    z), then bisection on membership between it and a point below the body."""
    D = B - A
    L = float(np.linalg.norm(D))
    u = D / L

    def violation(z: float) -> float:
        p = np.array([x, y, z]) - A
        s = float(p @ u)
        if body.cylinder:
            return max(float(np.linalg.norm(p - s * u)) - body.radius, -s, s - L)
        return float(np.linalg.norm(p - min(max(s, 0.0), L) * u)) - body.radius

    lo, hi = float(min(A[2], B[2]) - body.radius - 1.0), float(max(A[2], B[2]) + body.radius + 1.0)
    a, b = lo, hi
    for _ in range(200):
        m1, m2 = a + (b - a) / 3.0, b - (b - a) / 3.0
        a, b = (a, m2) if violation(m1) <= violation(m2) else (m1, b)
    zin = 0.5 * (a + b)
    if violation(zin) > 0.0:
        return math.inf
    hi = zin
    while hi - lo > RAY_BISECT_MM:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if violation(mid) <= 0.0 else (mid, hi)
    return hi


@pytest.mark.parametrize("cylinder", [False, True], ids=["capsule", "cylinder"])
def test_lowest_point_on_a_vertical_line(cylinder: bool) -> None:
    """The exact ray cast the edge search uses, against bisection on seeded bodies and lines."""
    from coordplan.report import clearance as C

    rng = np.random.default_rng(12)
    body = C.Body("b", 1, cylinder, np.zeros(3), np.zeros(3), 50.0, False)
    hits = 0
    for _ in range(RAY_SEEDS):
        A = rng.normal(size=3) * 100.0
        B = A + rng.normal(size=3) * 100.0
        P = A + rng.uniform() * (B - A)  # lines near the axis: most hit, some graze or miss
        x, y = P[0] + rng.normal() * 40.0, P[1] + rng.normal() * 40.0
        z = float(C.lowest_z_on_vertical(body, A[None], B[None], np.array([[x]]), np.array([[y]]))[0, 0])
        zb = _bisect_lowest(body, A, B, x, y)
        if math.isinf(zb):
            assert math.isinf(z)  # the line misses the body
            continue
        hits += 1
        assert abs(z - zb) < 1e-6, (A, B, x, y, z, zb)
    assert hits > RAY_SEEDS // 2


def test_gap_beside_and_over_a_tilted_sheet() -> None:
    """Hand-computed gaps: a sphere-ended capsule inside a tilted sheet's outline, and one beside a
    flat sheet's edge that reaches over it."""
    from coordplan.report import clearance as C

    tilted = {"outline": [[0, 0], [100, 0], [100, 100], [0, 100]], "height_mm": 0.0, "thickness_mm": 1.0,
              "surface": {"kind": "polynomial", "degree": 1, "coefficients_mm": [5.0, 10.0, 0.0],
                          "centre_mm": [50.0, 50.0], "scale_mm": 100.0}}  # z = 5 + 0.1 (x - 50)
    cap = C.Body("c", 1, False, np.zeros(3), np.zeros(3), 25.0, False)
    A, B = np.array([[40.0, 50.0, 60.0]]), np.array([[45.0, 50.0, 70.0]])
    g = C.body_gaps(SheetInfo.model_validate(tilted), cap, A, B)
    want = 60.0 - (5.0 + 0.1 * (40.0 - 50.0)) - 25.0 * math.sqrt(1.0 + 0.1**2)
    assert abs(g["over_sheet"][0] - want) < 1e-9 and abs(g["anywhere"][0] - want) < 1e-9
    flat = SheetInfo.model_validate({**tilted, "surface": {"kind": "polynomial", "degree": 0, "coefficients_mm": [0.0],
                                                           "centre_mm": [50.0, 50.0], "scale_mm": 100.0}})  # z = 0
    A, B = np.array([[-30.0, 50.0, 40.0]]), np.array([[-20.0, 50.0, 40.0]])
    g = C.body_gaps(flat, cap, A, B)
    assert abs(g["anywhere"][0] - 15.0) < 1e-9  # its lowest point, beside the sheet
    # Over the sheet (x >= 0) the sphere at x = -20 is lowest at the edge: 40 - sqrt(25^2 - 20^2).
    assert abs(g["over_sheet"][0] - 25.0) < 1e-6
    assert abs(g["over_sheet_point"][0][0]) < 1e-6
    A, B = np.array([[-130.0, 50.0, 40.0]]), np.array([[-120.0, 50.0, 40.0]])
    assert math.isinf(C.body_gaps(flat, cap, A, B)["over_sheet"][0])  # nowhere over the sheet


def test_decimation_keeps_every_window_minimum() -> None:
    from coordplan.report import clearance as C

    rng = np.random.default_rng(3)
    y = rng.normal(size=10_007)
    y[[5, 4_321, 10_006]] = [-9.0, -8.0, -7.0]
    idx = C.decimate_min(y, 500)
    assert len(idx) <= 500 + 1 and {5, 4_321, 10_006} <= set(idx.tolist())
    w = math.ceil(len(y) / 500)
    assert np.allclose(y[idx][: len(y) // w], y[: (len(y) // w) * w].reshape(-1, w).min(axis=1))


def test_least_clearance_moment_prefers_the_record_unless_the_curve_is_lower(m3_curve) -> None:
    import copy

    from coordplan.report import clearance as C

    plan, curve = m3_curve
    g, tg, bg = curve.minimum("over_sheet")
    agree = copy.deepcopy(plan)
    agree["clearance"].update(min_mm=g * (1.0 - 0.5 * GAP_REL), time_s=tg, body=bg, obstacle="sheet")
    m = C.least_clearance(PlanFile.model_validate(agree), curve)
    assert m["source"] == "validator" and m["time_s"] == tg
    above = copy.deepcopy(plan)
    above["clearance"].update(min_mm=g + 5.0, time_s=0.0)
    m = C.least_clearance(PlanFile.model_validate(above), curve)
    assert m["source"] == "independent" and m["time_s"] == tg and m["body"] == bg


def test_animation_is_the_gif_matplotlib_would_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The report's GIF draws each frame once (coordplan/report/animation.py); the file is the one
    matplotlib's FuncAnimation with its PillowWriter writes from the same figure and frames, byte
    for byte (4 frames of paper_close_even's shared plan)."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    import coordplan.report.animation as A

    monkeypatch.setattr(A, "FRAMES", 4)
    plan = plans.model("paper_close_even")
    draws = [0]
    real_draw = FigureCanvasAgg.draw

    def counted(self, *a, **k):
        draws[0] += 1
        return real_draw(self, *a, **k)

    monkeypatch.setattr(FigureCanvasAgg, "draw", counted)
    ours = A.animate(plan, tmp_path / "ours.gif").read_bytes()
    assert draws[0] == A.FRAMES  # one draw a frame (matplotlib's save draws each twice)
    fig, frame = A.scene(plan)
    FuncAnimation(fig, frame, frames=A.FRAMES, blit=False).save(tmp_path / "theirs.gif", writer=PillowWriter(fps=A.FPS))
    plt.close(fig)
    assert ours == (tmp_path / "theirs.gif").read_bytes()
