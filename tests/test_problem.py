"""Problem-definition API: loading, validation and one-line errors."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import JOBS, PROBLEMS, WORKCELL, main_cli

from coordplan.errors import ProblemError
from coordplan.problem import Bench, Hole, Job, Problem, load_holes_csv, load_problem, load_workcell

#: ``coordplan check`` runs in this process (conftest.main_cli: the console script's ``main``, its
#: output captured); the demo's job is checked in a fresh process too (``_fresh_cli``), as a user
#: runs it.
run_cli = main_cli


def _fresh_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "coordplan", *args], capture_output=True, text=True)


@pytest.mark.parametrize("path", [WORKCELL, *JOBS, *sorted(PROBLEMS.glob("*.csv"))], ids=lambda p: p.name)
def test_every_problem_file_passes_check(path: Path) -> None:
    r = (_fresh_cli if path.name == "paper_sparse.toml" else run_cli)("check", str(path))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("check     ok")


def test_units_are_converted_to_radians(workcell) -> None:
    assert workcell.robot.home[0] == pytest.approx(3.141592653589793)
    assert workcell.robot.dh[1].theta_offset == pytest.approx(-3.141592653589793 / 2)
    assert workcell.process.axis_tolerance == pytest.approx(0.5 * 3.141592653589793 / 180)


def test_dataclasses_are_frozen(workcell) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        workcell.bench.pitch = 1.0


def test_negative_pitch_refused_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "wc.toml"
    bad.write_text(WORKCELL.read_text().replace("pitch_mm = 340.0", "pitch_mm = -340.0"))
    r = run_cli("check", str(bad))
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line == f"coordplan check: error: {bad}: bench.pitch_mm = -340.0: must be > 0"


def test_non_numeric_hole_coordinate_refused(tmp_path: Path) -> None:
    csv = tmp_path / "h.csv"
    csv.write_text("id,x_mm,y_mm\nA,1200,1100\nB,12o0,1150\n")
    r = run_cli("check", "--workcell", str(WORKCELL), "--holes", str(csv))
    assert r.returncode == 2
    assert r.stderr.strip() == f"coordplan check: error: {csv}: holes[B].x_mm = '12o0': expected a number"


def test_csv_positional_uses_workcell_beside_it() -> None:
    holes = load_holes_csv(PROBLEMS / "mrroc_m3_holes.csv")
    assert len(holes) == 19 and holes[0].id == "H1" and holes[0].z == pytest.approx(1574.0)


def test_a_csv_saved_with_a_byte_order_mark_reads_as_without(tmp_path) -> None:
    """Spreadsheets save "CSV UTF-8" with a byte-order mark; it was read into the first column's
    name and the table refused (header.\ufeffid: unknown column)."""
    plain = tmp_path / "plain.csv"
    plain.write_text("id,x_mm,y_mm\nA,1200,1100\n", encoding="utf-8")
    marked = tmp_path / "marked.csv"
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    assert load_holes_csv(marked) == load_holes_csv(plain) and load_holes_csv(marked)[0].id == "A"


def test_reference_problem_sizes() -> None:
    sizes = {p.stem: len(load_problem(p).job.holes) for p in JOBS}
    assert sizes["mrroc_m3"] == 19
    assert sizes["mrroc_50x100"] == 37
    assert sizes["scale_100"] == 100
    assert sizes["scale_1000"] == 1000
    assert {"paper_close_even", "paper_close_uneven", "paper_sparse"} <= set(sizes)


def test_mrroc_holes_keep_their_spacing() -> None:
    # The rigid motion keeps the real job's 44.72 mm spacing on its first line (DOMAIN.md).
    hs = load_problem(PROBLEMS / "mrroc_m3.toml").job.holes
    import math

    assert math.hypot(hs[1].x - hs[0].x, hs[1].y - hs[0].y) == pytest.approx(44.721, abs=1e-3)


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        ("rows = 8", "bench.rows = 0: must be an integer [2, 100]"),
        ("tool_feed_mm_s = 5.0", "process.tool_feed_mm_s = 0.0: must be > 0"),
    ],
)
def test_bad_workcell_values(tmp_path: Path, replace: str, message: str) -> None:
    new = replace.replace("8", "0") if "rows" in replace else replace.replace("5.0", "0.0")
    bad = tmp_path / "wc.toml"
    bad.write_text(WORKCELL.read_text().replace(replace, new, 1))
    with pytest.raises(ProblemError) as e:
        load_workcell(bad)
    assert str(e.value) == f"{bad}: {message}"


def test_unknown_field_refused(tmp_path: Path) -> None:
    bad = tmp_path / "wc.toml"
    bad.write_text(WORKCELL.read_text().replace("rows = 8", "rows = 8\nrowz = 8"))
    with pytest.raises(ProblemError, match=r"bench.rowz = 8: unknown field"):
        load_workcell(bad)


def test_duplicate_and_empty_holes(workcell) -> None:
    with pytest.raises(ProblemError, match=r"holes\[A\].id = 'A': duplicate hole id"):
        Job("j", (Hole("A", 1200, 1100), Hole("A", 1300, 1100)))
    with pytest.raises(ProblemError, match="the hole list is empty"):
        Job("j", ())


def test_a_sheet_the_drill_does_not_pass_through_is_refused(workcell) -> None:
    """The stroke ends process.drill_depth_mm (2.5) below the top: a 4 mm sheet would get blind
    holes, so the problem is refused naming the depth and the thickness."""
    thick = dataclasses.replace(workcell.sheet, thickness=4.0)
    with pytest.raises(ProblemError, match=r"process.drill_depth_mm = 2.5: does not drill through the sheet: "
                                           r"the workcell's sheet.thickness_mm is 4 mm") as e:
        Problem(dataclasses.replace(workcell, sheet=thick), Job("j", (Hole("A", 1200.0, 1100.0),)))
    assert "\n" not in e.value.one_line()
    # Within the position tolerance below the depth (a stroke may stop 0.1 mm short): refused too.
    near = dataclasses.replace(workcell.sheet, thickness=2.45)
    with pytest.raises(ProblemError, match=r"sheet.thickness_mm is 2.45 mm; the stroke must end more than"):
        Problem(workcell, Job("j", (Hole("A", 1200.0, 1100.0),), sheet=near))


def test_hole_off_sheet_and_too_close(workcell) -> None:
    with pytest.raises(ProblemError, match=r"holes\[F\] = \(5000.0, 1100.0\): lies off the sheet outline"):
        Problem(workcell, Job("j", (Hole("F", 5000.0, 1100.0),)))
    with pytest.raises(ProblemError, match=r"holes\[B\].*closer than process.min_hole_spacing_mm"):
        Problem(workcell, Job("j", (Hole("A", 1200.0, 1100.0), Hole("B", 1203.0, 1100.0))))


def test_bench_lattice_geometry() -> None:
    b = Bench(pitch=340.0, rows=8, cols=8, origin=(170.0, 170.0))
    (x11, y11), (x12, y12), (x21, y21) = b.pin_xy(1, 1), b.pin_xy(1, 2), b.pin_xy(2, 1)
    import math

    assert (x11, y11) == (170.0, 170.0)
    assert math.hypot(x12 - x11, y12 - y11) == pytest.approx(340.0)
    assert math.hypot(x21 - x11, y21 - y11) == pytest.approx(340.0)  # triangle of adjacent pins
    assert y21 - y11 == pytest.approx(294.449, abs=1e-3)


def test_check_help() -> None:
    r = run_cli("check", "--help")
    assert r.returncode == 0 and "--workcell" in r.stdout


_WC_EDITS = [
    (lambda d: d["robot"].update(base_position_mm=[1, 2]), "robot.base_position_mm = [1, 2]: expected a list of 3 numbers"),
    (lambda d: d["robot"]["dh"][2].update(d_mm=True), "robot.dh[2].d_mm = True: expected a number"),
    (lambda d: d["robot"]["bodies"][0].update(shape="sphere"),
     "robot.bodies[0].shape = 'sphere': must be 'capsule' or 'cylinder'"),
    (lambda d: d["fixture"].update(agents=2.0), "fixture.agents = 2.0: expected an integer"),
    (lambda d: d["fixture"].setdefault("timing", {}).update(engage_s="x"), "fixture.timing.engage_s = 'x': expected a number"),
    (lambda d: d["sheet"].pop("height_mm"), "sheet.height_mm: missing required field"),
    (lambda d: d.update(robot=3), "robot = 3: expected a table"),
]


@pytest.mark.parametrize("edit, message", _WC_EDITS)
def test_the_workcell_file_model_names_the_field(edit, message: str) -> None:
    # The TOML is read through its typed model (coordplan.problem.files): one line naming the
    # nested field by its path, the value and why.
    import copy
    import tomllib

    from coordplan.problem.loading import workcell_from_dict

    data = tomllib.loads((PROBLEMS / "workcell_default.toml").read_text())
    broken = copy.deepcopy(data)
    edit(broken)
    with pytest.raises(ProblemError) as e:
        workcell_from_dict(broken, PROBLEMS)
    assert e.value.one_line() == message


def test_a_hole_error_names_the_hole_by_id() -> None:
    import tomllib

    from coordplan.problem.loading import job_from_dict

    data = tomllib.loads((PROBLEMS / "paper_close_even.toml").read_text())
    hid = data["holes"][1]["id"]
    data["holes"][1]["x_mm"] = float("nan")
    with pytest.raises(ProblemError, match=rf"^holes\[{hid}\]\.x_mm = nan: must be finite"):
        job_from_dict(data, PROBLEMS)


def test_file_defaults_are_the_workcell_defaults() -> None:
    # A workcell without [process], [collision] or [fixture.timing] gets exactly the dataclasses'
    # defaults (the file model takes its defaults from them).
    import tomllib

    from coordplan.problem.files import job_schema
    from coordplan.problem.loading import workcell_from_dict
    from coordplan.problem.workcell import Collision, LocomotionTiming, Process

    data = tomllib.loads((PROBLEMS / "workcell_default.toml").read_text())
    for key in ("process", "collision"):
        data.pop(key, None)
    data["fixture"].pop("timing", None)
    wc = workcell_from_dict(data, PROBLEMS)
    assert wc.process == Process() and wc.collision == Collision() and wc.fixture.timing == LocomotionTiming()
    schema = job_schema()
    assert "tool_feed_mm_s" in schema["workcell"]["$defs"]["ProcessT"]["properties"]
    assert schema["job"]["properties"]["order"]["enum"] == ["keep", "optimize"]


def test_planner_outline_geometry_agrees_with_the_validators_own() -> None:
    # The planner's outline checks (shapely) against the validator's hand-written crossing number
    # and edge distance (which share no code with it), on a non-convex outline, seeded points.
    import numpy as np

    from coordplan.problem.outline import inside_with_margin
    from coordplan.problem.workcell import Sheet
    from coordplan.validator.geometry import edge_distance, point_in_polygon

    outline = ((0.0, 0.0), (1000.0, 0.0), (1000.0, 600.0), (500.0, 250.0), (0.0, 600.0))  # a notch from above
    sheet = Sheet(outline=outline, height=900.0, thickness=2.0)
    rng = np.random.default_rng(7)
    pts = rng.uniform([-100.0, -100.0], [1100.0, 700.0], size=(400, 2))
    poly = np.asarray(outline)
    ref_in = np.array([point_in_polygon(poly, x, y) for x, y in pts])
    ref_d = np.array([edge_distance(poly, x, y) for x, y in pts])
    assert ref_in.any() and not ref_in.all()
    for margin in (0.0, 60.0):
        got = inside_with_margin(poly, pts, margin)
        assert np.array_equal(got, ref_in & (ref_d >= margin))
    assert np.allclose([sheet.edge_distance(x, y) for x, y in pts], ref_d, atol=1e-9)
    assert [sheet.contains(x, y) for x, y in pts] == list(ref_in)
    assert sheet.signed_area == pytest.approx(1000.0 * 600.0 - 0.5 * 1000.0 * 350.0)
    with pytest.raises(ProblemError, match=r"sheet.outline_mm = \[\[0.0, 0.0\], .*\]: not a simple polygon: Self-intersection"):
        Sheet(outline=((0.0, 0.0), (1000.0, 600.0), (1000.0, 0.0), (0.0, 300.0)), height=900.0, thickness=2.0)


def _job_copy(tmp_path: Path, edit) -> Path:  # noqa: ANN001
    text = (PROBLEMS / "paper_sparse.toml").read_text().replace(
        'workcell = "workcell_default.toml"', f'workcell = "{WORKCELL}"')
    p = tmp_path / "job.toml"
    out = edit(text)
    p.write_bytes(out.encode("utf-8") if isinstance(out, str) else out)
    return p


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("sparsely", "sparsely \udcff").encode("utf-8", "surrogateescape"),
     r"toml: not UTF-8 text \(byte \d+\): TOML files are UTF-8"),
    (lambda t: t.replace('id = "P2"', 'id = " "', 1), r"holes\[1\]\.id = ' ': must be a non-empty string"),
    (lambda t: t.replace(f'workcell = "{WORKCELL}"', f'workcell = "{WORKCELL}"\nholes_csv = "nope.csv"'),
     r"holes_csv = 'nope.csv': not found: .*nope\.csv"),
    (lambda t: t.replace(f'workcell = "{WORKCELL}"', 'workcell = "nope.toml"'), r"workcell = 'nope.toml': not found"),
])
def test_job_file_refusals_name_the_key(tmp_path: Path, edit, message: str) -> None:
    p = _job_copy(tmp_path, edit)
    with pytest.raises(ProblemError, match=message) as e:
        load_problem(p)
    assert str(p) in e.value.one_line() and "\n" not in e.value.one_line()


def test_joint_limit_refusals_name_the_file_key_and_position(tmp_path: Path) -> None:
    text = WORKCELL.read_text()
    lo = next(line for line in text.splitlines() if line.startswith("lower_limits_deg"))
    vals = [float(v) for v in lo.split("[")[1].split("]")[0].split(",")]
    vals[3] = 400.0
    p = tmp_path / "wc.toml"
    p.write_text(text.replace(lo, f"lower_limits_deg = {vals}"))
    with pytest.raises(ProblemError, match=r"robot\.lower_limits_deg\[3\] = 400\.0: must be below the upper limit "
                                           r"upper_limits_deg\[3\]"):
        load_workcell(p)


def test_a_whole_table_as_the_culprit_is_cut_short() -> None:
    e = ProblemError("robot", {f"key{i}": i for i in range(100)}, "expected a table")
    assert len(e.one_line()) < 120 and e.one_line().endswith("...: expected a table")


def test_check_tells_a_workcell_file_with_a_stray_key(tmp_path: Path) -> None:
    p = tmp_path / "wc.toml"
    p.write_text('holes_csv = "x.csv"\n' + WORKCELL.read_text())
    r = run_cli("check", str(p))
    assert r.returncode == 2 and r.stderr.strip().endswith("holes_csv = 'x.csv': unknown field")
