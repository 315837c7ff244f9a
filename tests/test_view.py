"""coordplan view: the 3D page of a plan, from the plan file alone, checked in numpy and in a real
browser (headless Chromium with WebGL by SwiftShader, the network off; tests/cdp.py)."""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
import time
from pathlib import Path

import numpy as np
import plans
import pytest
from cdp import CHROMIUM, Browser
from tolerances import VIEW_FK_MM, VIEW_KEY_MM, VIEW_PAGE_FK_MM

from coordplan.cli import EXIT_INVALID, main
from coordplan.planfile import load_plan, write_plan
from coordplan.view import VIEW_FILE, ViewSettings, view_html, write_view
from coordplan.view.frames import plan_frames, select
from coordplan.view.kinematics import tcp

VENDOR = Path(__file__).resolve().parent.parent / "coordplan" / "view" / "vendor"
#: How long a test waits for the open page to take a new ``#t=`` hash: polls of the page's state,
#: and the pause between them [s] (a hashchange is handled within a frame; 20 s on a busy machine).
HASH_POLLS, HASH_POLL_S = 200, 0.1
#: The vendored bundle's SHA-256 (coordplan/view/vendor/README.md says how it was made).
THREE_SHA256 = "a77e68f13f04a7ee219344bbffbbedc9c97ea0ecfa466b0fb06a73693bd57eba"
#: The issue's bound on mrroc_m3's page in fast mode [bytes].
M3_PAGE_MAX_BYTES = 5_000_000
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")


@pytest.fixture(scope="module")
def m3(tmp_path_factory) -> Path:
    """mrroc_m3 planned in fast mode (two agents, one base step), written, with its view.html."""
    d = tmp_path_factory.mktemp("m3")
    write_plan(d, plans.model("mrroc_m3"))  # shared (tests/plans.py)
    write_view(d / "plan.json")
    return d / "plan.json"


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("Debian's chromium is not installed")
    b = Browser(1200, 800)
    yield b
    b.close()


def _open(browser: Browser, page: Path, t: float) -> dict:
    browser.events.clear()
    browser.open(f"{page.resolve().as_uri()}#t={t!r}")
    return browser.evaluate("coordplanView.state()")


# --- numpy: the plan's own chain puts the TCP on the holes ---------------------------------------

def test_fk_puts_the_tcp_on_every_hole_at_its_drilling(m3: Path) -> None:
    plan = load_plan(m3)
    s = plan.samples()
    P, Z = tcp(plan.robot, s["q"])
    depth = plan.process.drill_depth_mm
    for h in plan.holes:
        m = (s["t"] >= h.drill_start_s) & (s["t"] <= h.drill_end_s)
        n, x = np.asarray(h.normal), np.asarray(h.position)
        d = P[m] - x
        along = d @ n
        off_axis = np.linalg.norm(d - along[:, None] * n, axis=1)
        assert off_axis.max() <= VIEW_FK_MM, h.id
        # the deepest sample reaches the drill depth within one sample's travel at the feed
        reach = plan.process.tool_feed_mm_s * float(np.diff(s["t"][m]).max())
        assert -depth - VIEW_FK_MM <= along.min() <= -depth + reach, h.id
        tilt = np.arccos(np.clip(-(Z[m] @ n), -1.0, 1.0))  # the drill axis along -normal
        assert tilt.max() <= plan.process.axis_tolerance_rad, h.id


# --- frames --------------------------------------------------------------------------------------

def test_frames_keep_every_segment_end_at_the_rate(m3: Path) -> None:
    plan = load_plan(m3)
    settings = ViewSettings()
    f = plan_frames(plan, settings)
    t = plan.samples()["t"]
    period = float(np.diff(t).max())
    ends = np.array([x for seg in plan.segments or [] for x in (seg.start_s, seg.end_s)])
    gap = np.abs(f.t[None, :] - ends[:, None]).min(axis=1)
    assert gap.max() <= 1e-8  # every segment boundary is a sample (to 1e-9 s), and a frame
    assert f.t[0] == t[0] and f.t[-1] == t[-1]
    assert np.diff(f.t).max() <= 1.0 / settings.rate_hz + period + 1e-9
    assert len(f.t) < len(t) / 5  # 25 Hz of 250 Hz samples, plus the ends
    assert f.rate_hz == settings.rate_hz


def test_a_long_plan_is_kept_at_a_lower_rate_with_every_end() -> None:
    t = np.arange(0.0, 1000.0, 0.004)
    q = np.column_stack([np.sin(t * k) for k in range(1, 7)])
    keep = np.arange(0.5, 1000.0, 7.3)
    f = select(t, q, keep, ViewSettings(max_frames=2000))
    assert len(f.t) <= 2000 + 2
    assert np.abs(f.t[None, :] - keep[:, None]).min(axis=1).max() <= 0.002  # the nearest sample, 4 ms apart
    assert f.rate_hz < 2.0
    assert np.array_equal(f.q, q[np.searchsorted(t, f.t)])  # frames are the plan's own samples


# --- the page's text -----------------------------------------------------------------------------

def test_page_is_one_small_file_that_names_no_other(m3: Path) -> None:
    page = m3.parent / VIEW_FILE
    assert page.stat().st_size < M3_PAGE_MAX_BYTES
    text = page.read_text()
    outside_scripts = re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S)
    assert not re.search(r"\b(src|href|srcset|action)\s*=", outside_scripts, flags=re.I)
    assert not re.search(r"<script\b[^>]*\bsrc\s*=", text, flags=re.I)
    assert not re.search(r"<link\b", text, flags=re.I)
    assert hashlib.sha256((VENDOR / "three.min.js").read_bytes()).hexdigest() == THREE_SHA256
    assert "MIT License" in (VENDOR / "three.LICENSE").read_text()
    found = re.search(r'<script type="application/json" id="scene-data">(.*?)</script>', text, re.S)
    assert found is not None
    scene = json.loads(found.group(1).replace("<\\/", "</"))
    plan = load_plan(m3)
    assert plan.clearance is not None
    assert scene["holes"]["ids"] == [h.id for h in sorted(plan.holes, key=lambda h: h.drill_start_s)]
    assert len(scene["robot"]["bodies"]) == len(plan.robot.bodies or [])
    assert scene["clearance"]["min_mm"] == pytest.approx(plan.clearance.min_mm, abs=1e-3)


# --- refusals ------------------------------------------------------------------------------------

@pytest.mark.parametrize("damage", ["truncated", "missing", "no samples"])
def test_a_broken_plan_is_refused_in_one_line(m3: Path, tmp_path: Path, capsys, damage: str) -> None:
    bad = tmp_path / "plan.json"
    if damage == "truncated":
        bad.write_text(m3.read_text()[:5000])
    elif damage == "no samples":  # plan.json without its trajectory.npz
        shutil.copy(m3, bad)
    assert main(["view", str(bad)]) == EXIT_INVALID
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("coordplan view: error:") and "Traceback" not in err
    assert not (tmp_path / VIEW_FILE).exists()


def test_a_plan_without_bodies_is_refused_naming_the_field(m3: Path, tmp_path: Path, capsys) -> None:
    d = json.loads(m3.read_text())
    del d["robot"]["bodies"]
    (tmp_path / "plan.json").write_text(json.dumps(d))
    shutil.copy(m3.parent / "trajectory.npz", tmp_path / "trajectory.npz")
    assert main(["view", str(tmp_path / "plan.json")]) == EXIT_INVALID
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot.bodies: missing" in err[0]
    assert not (tmp_path / VIEW_FILE).exists()


def test_cli_writes_beside_the_plan_and_the_api_where_told(m3: Path, tmp_path: Path, capsys) -> None:
    import coordplan

    for name in ("plan.json", "trajectory.npz"):
        shutil.copy(m3.parent / name, tmp_path / name)
    assert main(["view", str(tmp_path / "plan.json")]) == 0
    assert (tmp_path / VIEW_FILE).read_text() == (m3.parent / VIEW_FILE).read_text()  # the same plan, the same page
    out = coordplan.load_plan(tmp_path / "plan.json").view(tmp_path / "api.html")
    assert out.read_text() == view_html(load_plan(m3))[0]


# --- in the browser ------------------------------------------------------------------------------

@needs_chromium
def test_page_loads_offline_without_errors_and_poses_the_arm_by_the_plan(m3: Path, browser: Browser, tmp_path) -> None:
    from PIL import Image

    plan = load_plan(m3)
    h = sorted(plan.holes, key=lambda h: h.drill_start_s)[2]
    st = _open(browser, m3.parent / VIEW_FILE, h.drill_start_s)
    assert browser.evaluate("coordplanView.status.ok") is True
    assert st["errors"] == [] and browser.console_problems() == []
    assert [u for u in browser.requested_urls() if not u.startswith("file://")] == []  # nothing but the page
    assert st["t"] == pytest.approx(h.drill_start_s, abs=1e-9)
    s = plan.samples()
    k = int(np.argmin(np.abs(s["t"] - h.drill_start_s)))
    P, Z = tcp(plan.robot, s["q"][k:k + 1])
    assert np.linalg.norm(np.array(st["tcp"]) - P[0]) <= VIEW_PAGE_FK_MM
    assert np.linalg.norm(np.array(st["tcp"]) - np.asarray(h.position)) <= plan.process.clearance_mm + 1.0
    assert np.degrees(math.acos(min(1.0, float(np.dot(st["axis"], Z[0]))))) < 1e-3
    shot = browser.screenshot(tmp_path / "shot.png")
    with Image.open(shot) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=float)
    assert rgb.shape[:2] == (800, 1200)
    canvas = rgb[350:700, 400:1000]  # right of the panel, above the time bar
    assert canvas.std() > 20.0  # drawn, not one colour
    assert len(np.unique((canvas // 16).reshape(-1, 3), axis=0)) > 20  # bench, sheet, arm, agents


@needs_chromium
def test_two_instants_differ_where_the_arm_is_and_not_elsewhere(m3: Path, browser: Browser, tmp_path) -> None:
    from PIL import Image, ImageDraw

    plan = load_plan(m3)
    holes = sorted(plan.holes, key=lambda h: h.drill_start_s)
    t1, t2 = ((holes[i].drill_start_s + holes[i].drill_end_s) / 2 for i in (1, 2))
    s1 = _open(browser, m3.parent / VIEW_FILE, t1)
    a = browser.screenshot(tmp_path / "t1.png")
    browser.evaluate(f"location.hash = '#t={t2!r}'")  # a shared instant, opened in the open page
    # The page takes the new hash in its own task (hashchange): wait for it, on a busy machine too.
    for _ in range(HASH_POLLS):
        s2 = browser.evaluate("coordplanView.state()")
        if s2["t"] == pytest.approx(t2, abs=1e-9):
            break
        time.sleep(HASH_POLL_S)
    b = browser.screenshot(tmp_path / "t2.png")
    assert s2["t"] == pytest.approx(t2, abs=1e-9) and s2["errors"] == []
    for g1, g2 in zip(s1["agents"], s2["agents"]):  # the agents stand still between the two: only the arm moves
        assert np.allclose(g1["head"], g2["head"], atol=VIEW_KEY_MM) and np.allclose(g1["pins"], g2["pins"], atol=VIEW_KEY_MM)
    with Image.open(a) as ia, Image.open(b) as ib:
        A, B = np.asarray(ia.convert("RGB"), dtype=int), np.asarray(ib.convert("RGB"), dtype=int)
    diff = np.abs(A - B).max(axis=2) > 24
    allowed = Image.new("1", (A.shape[1], A.shape[0]), 0)
    draw = ImageDraw.Draw(allowed)
    margin = 4
    for st in (s1, s2):
        x0, y0, x1, y1 = st["screen"]["arm"]
        draw.rectangle([x0 - margin, y0 - margin, x1 + margin, y1 + margin], fill=1)
        for r in st["screen"]["overlays"]:  # the panel, the time bar, the labels
            draw.rectangle([r[0] - margin, r[1] - margin, r[2] + margin, r[3] + margin], fill=1)
    for (x, y, st1), (_, _, st2) in zip(s1["screen"]["holes"], s2["screen"]["holes"]):
        if st1 != st2:  # a hole whose colour changed (drilling, drilled)
            draw.ellipse([x - 12, y - 12, x + 12, y + 12], fill=1)
    inside = np.asarray(allowed, dtype=bool)
    assert diff[~inside].sum() == 0, f"{diff[~inside].sum()} pixels changed away from the arm"
    x0, y0, x1, y1 = (int(v) for v in s1["screen"]["arm"])
    assert diff[max(y0, 0):y1, max(x0, 0):x1].sum() > 200  # the arm moved on screen


@needs_chromium
def test_agents_stand_at_their_supports_and_swing_about_the_pivot(m3: Path, browser: Browser) -> None:
    plan = load_plan(m3)
    xy = {(p.row, p.col): np.asarray(p.xy) for p in plan.bench.pins}
    page = m3.parent / VIEW_FILE
    _open(browser, page, 0.0)
    for s in plan.supports:
        browser.evaluate(f"coordplanView.setTime({(s.engaged_s + s.released_s) / 2!r})")
        st = browser.evaluate("coordplanView.state()")
        ag = st["agents"][s.agent]
        assert np.linalg.norm(np.array(ag["head"]) - np.asarray(s.head_position)) <= VIEW_KEY_MM
        pins = np.array(ag["pins"]).reshape(3, 2)
        want = np.array([xy[(p[0], p[1])] for p in s.base_pins])
        assert max(float(np.linalg.norm(want - p, axis=1).min()) for p in pins) <= VIEW_KEY_MM
    settings = ViewSettings()
    steps = [(mv.agent, st) for mv in plan.base_moves for st in mv.steps]
    assert steps  # mrroc_m3 has a base step
    for agent, step in steps:
        n = max(2, math.ceil(abs(60.0 * step.k) / settings.swing_step_deg))
        j = n // 2
        t = step.start_s + j / n * (step.end_s - step.start_s)  # a key instant of the swing
        browser.evaluate(f"coordplanView.setTime({t!r})")
        pins = np.array(browser.evaluate("coordplanView.state()")["agents"][agent]["pins"]).reshape(3, 2)
        pivot = xy[(step.pivot[0], step.pivot[1])]
        src = np.array([xy[(p[0], p[1])] for p in step.from_pins])
        assert float(np.linalg.norm(pins - pivot, axis=1).min()) <= VIEW_KEY_MM  # the pivot leg stays docked
        order = np.argsort(np.linalg.norm(src - pivot, axis=1))
        assert np.allclose(np.sort(np.linalg.norm(pins - pivot, axis=1)), np.linalg.norm(src - pivot, axis=1)[order],
                           atol=VIEW_KEY_MM)  # a rigid swing about the pivot
        k = int(order[-1])  # a leg off the pivot: turned by j/n of the step's angle
        u, v = src[k] - pivot, pins[k] - pivot
        turned = math.degrees(math.atan2(u[0] * v[1] - u[1] * v[0], float(u @ v)))
        assert abs(abs(turned) - abs(60.0 * step.k) * j / n) <= 1e-3


# --- the sheet's mesh ----------------------------------------------------------------------------

def _edges_twice(faces: np.ndarray) -> bool:
    from collections import Counter

    c = Counter(tuple(sorted((int(f[i]), int(f[(i + 1) % 3])))) for f in faces for i in range(3))
    return set(c.values()) == {2}


@pytest.mark.parametrize("kind", ["polynomial", "mesh"])
def test_the_sheet_is_a_closed_solid_of_its_thickness_over_its_outline(kind: str) -> None:
    from coordplan.planfile.model import SheetInfo
    from coordplan.view.scene import sheet_mesh, surface_z

    outline = [[100.0, 200.0], [900.0, 150.0], [1000.0, 700.0], [150.0, 800.0]]
    surface = {"kind": "polynomial", "degree": 2, "coefficients_mm": [1500.0, 10.0, -5.0, 30.0, 2.0, -20.0],
               "centre_mm": [500.0, 450.0], "scale_mm": 500.0}
    d: dict = {"outline": outline, "height_mm": 1500.0, "thickness_mm": 2.0, "surface": surface}
    if kind == "mesh":
        vs = [[0.0, 0.0, 1500.0], [1000.0, 0.0, 1510.0], [1000.0, 900.0, 1520.0], [0.0, 900.0, 1505.0], [500.0, 450.0, 1530.0]]
        d["mesh"] = {"vertices_mm": vs, "faces": [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]}
    sheet = SheetInfo.model_validate(d)
    m = sheet_mesh(sheet, 16)
    V = np.asarray(m["vertices"]).reshape(-1, 3)
    F = np.asarray(m["faces"]).reshape(-1, 3)
    assert _edges_twice(F)  # watertight: top, underside and walls
    top, bottom = V[: len(V) // 2], V[len(V) // 2:]
    assert np.allclose(top[:, :2], bottom[:, :2]) and np.allclose(top[:, 2] - bottom[:, 2], 2.0)
    if kind == "polynomial":
        assert np.allclose(top[:, 2], surface_z(sheet.surface, top[:, 0], top[:, 1]), atol=0.01)  # rounded to 0.01 mm
        from coordplan.view.scene import _inside, _nearest_on_outline

        poly = np.asarray(outline)
        off = ~_inside(poly, top[:, :2])
        assert np.linalg.norm(top[off, :2] - _nearest_on_outline(poly, top[off, :2]), axis=1).max() <= 0.01  # on it
        assert all(np.linalg.norm(top[:, :2] - c, axis=1).min() <= 0.01 for c in poly)  # its corners drawn
