"""``coordplan export`` on a real plan: every format read back and compared with the plan file,
resampling checked against the plan's limits, refusals in one line (issue 17, item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import plans
import pytest
from conftest import main_cli, run_cli

from coordplan.export import read_csv, read_pdl2, read_ros2_yaml
from coordplan.export.from_plan import LIMIT_SLACK, check_against_limits, trajectory_from_plan
from coordplan.planfile import load_plan

#: ROS 2 round trip [rad]: the issue's bar.
ROS_RAD = 1e-6
#: Times [s]: ROS 2 Duration resolves 1 ns; the plan file 1e-9 s.
TIME_S = 2e-9
#: PDL2 joint targets [deg]: the issue's bar.
PDL2_DEG = 1e-3
#: CSV [rad]: repr floats, exact.
CSV_RAD = 1e-9


#: ``coordplan export`` in this process (conftest.main_cli, the console script's ``main``); the ROS 2
#: export runs in a fresh process (``run_cli``), as a user runs it.
_cli = main_cli


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    # As `coordplan plan problems/paper_close_uneven.toml --mode fast` writes it (tests/test_plan.py
    # plans it so through the CLI): the session's shared plan, written once (tests/plans.py).
    return plans.written("paper_close_uneven")


def test_ros2_export_is_the_plan(planned: Path, tmp_path: Path) -> None:
    out = tmp_path / "traj.yaml"
    r = run_cli("export", str(planned), "--format", "ros2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    plan = load_plan(planned)
    tr = plan.samples()
    back = read_ros2_yaml(out.read_text())
    assert back.joint_names == ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
    assert back.t[0] == 0.0
    assert np.abs(back.q[0] - np.asarray(plan.robot.home)).max() <= ROS_RAD  # starts at home, at rest
    # Every plan sample is exported, but for the earlier of two written 1e-9 s apart (one instant).
    t = tr["t"] - tr["t"][0]
    kept = np.append(np.diff(t) > TIME_S, True)
    assert len(back.t) == kept.sum() and (~kept).sum() <= len(plan.segments or [])
    for a, b in ((back.q, tr["q"]), (back.qd, tr["qd"]), (back.qdd, tr["qdd"])):
        assert np.abs(a - b[kept]).max() <= ROS_RAD
    assert np.abs(back.t - t[kept]).max() <= TIME_S


def test_pdl2_export_has_every_hole_and_the_stroke_states(planned: Path, tmp_path: Path) -> None:
    out = tmp_path / "prog.pdl"
    r = _cli("export", str(planned), "--format", "pdl2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    plan = load_plan(planned)
    prog = read_pdl2(out.read_text())
    assert list(prog.holes) == [h.id for h in plan.holes]
    tr = plan.samples()
    t = tr["t"]
    strokes = {k: s for k, s in enumerate(plan.segments or []) if s.kind == "stroke"}
    seen = 0
    for tg in prog.targets:
        if tg.kind != "stroke":
            continue
        seen += 1
        i = int(np.argmin(np.abs(t - tg.t_s)))
        assert abs(t[i] - tg.t_s) <= TIME_S
        assert np.abs(tg.q_deg - np.degrees(tr["q"][i])).max() <= PDL2_DEG
        assert tg.lin_spd_m_s == pytest.approx(plan.process.tool_feed_mm_s / 1000, abs=1e-12)
    assert seen == 2 * len(strokes)  # bottom and back up, per hole


def test_csv_export_and_resampling_keep_the_limits(planned: Path, tmp_path: Path) -> None:
    plan = load_plan(planned)
    for rate in (None, 50.0, 125.0, 1000.0):
        out = tmp_path / f"traj_{rate}.csv"
        args = ["export", str(planned), "--format", "csv", "--out", str(out)]
        if rate is not None:
            args += ["--rate-hz", str(rate)]
        r = _cli(*args)
        assert r.returncode == 0, r.stderr
        back = read_csv(out.read_text())
        if rate is None:
            tr = plan.samples()
            kept = np.append(np.diff(tr["t"]) > TIME_S, True)  # one instant written twice: once
            assert np.abs(back.q - tr["q"][kept]).max() <= CSV_RAD
            continue
        # On the new grid (plus every segment boundary), and within the plan's limits.
        assert np.all(np.diff(back.t) <= 1.0 / rate + TIME_S)
        vmax = np.asarray(plan.robot.velocity_limits)
        amax = np.asarray(plan.robot.acceleration_limits)
        assert (np.abs(back.qd) <= vmax * (1 + LIMIT_SLACK)).all()
        assert (np.abs(back.qdd) <= amax * (1 + LIMIT_SLACK)).all()
        # Every segment boundary is a sample, with the plan's state there.
        tr = plan.samples()
        for s in plan.segments or []:
            i = int(np.argmin(np.abs(back.t - s.start_s)))
            assert abs(back.t[i] - s.start_s) <= TIME_S
            j = int(np.argmin(np.abs(tr["t"] - s.start_s)))
            assert np.abs(back.q[i] - tr["q"][j]).max() <= CSV_RAD


def test_a_resampling_over_the_limits_is_refused_by_name(planned: Path, tmp_path: Path) -> None:
    """The limit check is real: with J2's acceleration limit below what the plan uses, the plan file
    is refused by the validator before anything is resampled (one line, the joint named, no file);
    the resampled motion's own check, reached with the validator skipped, names the joint and the
    --rate-hz field."""
    from coordplan.export.from_plan import export_plan
    from coordplan.export.model import ExportError

    plan = json.loads(planned.read_text())
    plan["robot"]["acceleration_limits"][1] = 0.01
    d = tmp_path / "edited"
    d.mkdir()
    (d / "plan.json").write_text(json.dumps(plan))
    (d / "trajectory.npz").write_bytes(planned.with_name("trajectory.npz").read_bytes())
    out = tmp_path / "x.yaml"
    r = _cli("export", str(d / "plan.json"), "--format", "ros2", "--rate-hz", "100", "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "not valid" in line and "joint J2" in line and "acceleration limit" in line, line
    assert not out.exists()
    loaded = load_plan(d / "plan.json")
    with pytest.raises(ExportError, match=r"--rate-hz = 100.*joint2 acceleration"):
        export_plan(loaded, "ros2", 100.0, "--rate-hz", validate=False)
    over = check_against_limits(trajectory_from_plan(loaded), loaded)
    assert over and over[0].what == "joint2 acceleration"


def test_export_refuses_a_plan_without_velocities(planned: Path, tmp_path: Path) -> None:
    plan = load_plan(planned).to_dict()
    tr = plan["robot"]["trajectory"]
    from coordplan.planfile.io import dumps

    plan["robot"]["trajectory"] = {"t": tr["t"], "q": tr["q"]}
    (tmp_path / "plan.json").write_text(dumps(plan))
    r = _cli("export", str(tmp_path / "plan.json"), "--format", "ros2", "--out", str(tmp_path / "x.yaml"))
    assert r.returncode == 2 and "robot.trajectory.qd" in r.stderr and "Traceback" not in r.stderr


def test_export_refuses_a_plan_the_validator_refuses(planned: Path, tmp_path: Path) -> None:
    """A plan file edited by hand (the tool feed raised tenfold: every stroke now runs at a tenth
    of it) is re-checked before it is exported: refused in one line naming the first violation,
    and no controller file is written. The unedited plan exports."""
    plan = json.loads(planned.read_text())
    plan["process"]["tool_feed_mm_s"] *= 10.0
    d = tmp_path / "edited"
    d.mkdir()
    (d / "plan.json").write_text(json.dumps(plan))
    (d / "trajectory.npz").write_bytes(planned.with_name("trajectory.npz").read_bytes())
    for fmt in ("ros2", "pdl2"):
        out = tmp_path / f"x.{fmt}"
        r = _cli("export", str(d / "plan.json"), "--format", fmt, "--out", str(out))
        assert r.returncode == 2 and "Traceback" not in r.stderr
        line = r.stderr.strip()
        assert "\n" not in line and "plan: not valid, not exported" in line and "during the stroke" in line, line
        assert not out.exists()
    ok = _cli("export", str(planned), "--format", "ros2", "--out", str(tmp_path / "ok.yaml"))
    assert ok.returncode == 0 and (tmp_path / "ok.yaml").exists()


def _edited(planned: Path, tmp_path: Path, edit) -> Path:
    plan = json.loads(planned.read_text())
    edit(plan)
    d = tmp_path / "edited"
    d.mkdir(exist_ok=True)
    (d / "plan.json").write_text(json.dumps(plan))
    (d / "trajectory.npz").write_bytes(planned.with_name("trajectory.npz").read_bytes())
    return d / "plan.json"


def test_resampling_evaluates_the_segments_laws(planned: Path, tmp_path: Path) -> None:
    """--rate-hz computes the motion again from plan.json's segment laws (Ruckig, TOPP-RA, constant
    feed; docs/plan_format.md), which reproduce every stored sample first: the exported samples at
    250 Hz (between the plan's 4 ms samples) are the laws' own."""
    from coordplan.export.from_plan import motion_of
    from coordplan.timing.motion import REPRODUCE_TOL, motion_sampler, reproduction_error

    plan = load_plan(planned)
    segs = plan.segments or []
    assert segs and all(s.motion is not None for s in segs)
    laws = motion_sampler([(s.start_s, s.end_s, s.motion.model_dump()) for s in segs])  # type: ignore[union-attr]
    tr = plan.samples()
    err, _ = reproduction_error(laws, tr["t"], tr["q"], tr["qd"], tr["qdd"])
    assert all(e <= tol for e, tol in zip(err, REPRODUCE_TOL)), err
    out = tmp_path / "250.csv"
    r = _cli("export", str(planned), "--format", "csv", "--rate-hz", "250", "--out", str(out))
    assert r.returncode == 0, r.stderr
    back = read_csv(out.read_text())
    assert motion_of(plan, trajectory_from_plan(plan)) is not None
    inside = np.ones(len(back.t), dtype=bool)  # boundary instants hold the later state (either side's value)
    for s in segs:
        inside &= (np.abs(back.t - s.start_s) > TIME_S) & (np.abs(back.t - s.end_s) > TIME_S)
    q, qd, qdd = laws(back.t[inside])
    assert np.abs(back.q[inside] - q).max() <= CSV_RAD
    assert np.abs(back.qd[inside] - qd).max() <= CSV_RAD
    assert np.abs(back.qdd[inside] - qdd).max() <= CSV_RAD


def test_an_edited_motion_law_is_refused_when_resampling(planned: Path, tmp_path: Path) -> None:
    """The laws are checked against the samples before they are used: a stroke's feed edited in one
    segment's law is refused in one line naming that segment; the samples themselves are untouched,
    so the plan's own samples still export."""
    plan = json.loads(planned.read_text())
    k = next(i for i, s in enumerate(plan["segments"]) if s["motion"]["law"] == "chain")

    def edit(p: dict) -> None:
        p["segments"][k]["motion"]["parts"][0]["feed_mm_s"] *= 1.01

    path = _edited(planned, tmp_path, edit)
    out = tmp_path / "x.yaml"
    r = _cli("export", str(path), "--format", "ros2", "--rate-hz", "125", "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and f"segments[{k}].motion" in line and "does not reproduce the plan's samples" in line, line
    assert not out.exists()
    r = _cli("export", str(path), "--format", "ros2", "--out", str(out))
    assert r.returncode == 0, r.stderr


def test_a_plan_without_laws_resamples_its_samples(planned: Path, tmp_path: Path) -> None:
    """A format-3 plan (no motion laws) still exports at any rate, from its samples, within the
    limits."""
    def edit(p: dict) -> None:
        p["format_version"] = 3
        for s in p["segments"]:
            del s["motion"]

    path = _edited(planned, tmp_path, edit)
    out = tmp_path / "125.csv"
    r = _cli("export", str(path), "--format", "csv", "--rate-hz", "125", "--out", str(out))
    assert r.returncode == 0, r.stderr
    plan = load_plan(path)
    assert all(s.motion is None for s in plan.segments or [])
    back = read_csv(out.read_text())
    assert (np.abs(back.qdd) <= np.asarray(plan.robot.acceleration_limits) * (1 + LIMIT_SLACK)).all()


def test_a_law_that_wanders_between_samples_is_refused(planned: Path) -> None:
    """A law may reproduce every 4 ms sample and still wander between two of them; the resampled
    motion is held to the samples' cubic interpolant there (BETWEEN_SAMPLES_RAD): a 1e-4 rad
    detour at one instant between two samples is named by segment and time."""
    from dataclasses import replace

    from coordplan.export.from_plan import BETWEEN_SAMPLES_RAD, check_between_samples, motion_of
    from coordplan.export.model import ExportError
    from coordplan.export.resample import resample_trajectory

    plan = load_plan(planned)
    old = trajectory_from_plan(plan)
    laws = motion_of(plan, old)
    assert laws is not None
    new = resample_trajectory(old, 1000.0, laws)
    check_between_samples(new, old, laws)  # the plan's own laws pass
    stroke = next(s for s in old.segments if s.kind == "stroke")
    i = int(np.searchsorted(new.t, stroke.start_s + 0.5 * (stroke.end_s - stroke.start_s)))
    assert not np.any(np.abs(old.t - new.t[i]) < 1e-6)  # between two stored samples
    q = new.q.copy()
    q[i, 3] += 2 * BETWEEN_SAMPLES_RAD
    bad = replace(new, q=q)
    k = old.segments.index(stroke)
    with pytest.raises(ExportError, match=rf"segments\[{k}\]\.motion: between the plan's samples: q .* at t = "):
        check_between_samples(bad, old, laws)


def test_a_plan_with_one_law_missing_is_refused_when_resampling(planned: Path, tmp_path: Path) -> None:
    def edit(p: dict) -> None:
        del p["segments"][3]["motion"]

    path = _edited(planned, tmp_path, edit)
    r = _cli("export", str(path), "--format", "csv", "--rate-hz", "125", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "segments[3].motion: missing, while" in line, line


def test_an_absurd_law_number_is_refused_by_the_model(planned: Path, tmp_path: Path) -> None:
    """1e300 overflowed the law's evaluation (a traceback); the model bounds every law number."""
    plan = json.loads(planned.read_text())
    k = next(i for i, s in enumerate(plan["segments"]) if s["motion"]["law"] == "chain")

    def edit(p: dict) -> None:
        p["segments"][k]["motion"]["parts"][0]["feed_mm_s"] = 1e300

    path = _edited(planned, tmp_path, edit)
    r = _cli("export", str(path), "--format", "csv", "--rate-hz", "125", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and f"segments.{k}.motion.chain.parts.0.feed.feed_mm_s" in line, line
