"""coordplan batch and study (issue 30): jobs and hashes, the Dask runner on a two-process
LocalCluster (a killed worker, Ctrl-C, re-runs), crashes recorded, the study's reach."""

from __future__ import annotations

import csv
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from conftest import WORKCELL

from coordplan.errors import ProblemError
from coordplan.plant.jobs import discover, inputs_hash
from coordplan.plant.runner import BatchSettings, run_batch
from coordplan.plant.table import read_rows
from coordplan.plant.task import Outcome, run_job
from coordplan.plant.variants import make_variants, parse_vary

#: Holes of the tiny jobs: 100-250 mm apart on the middle of the default sheet, each job
#: a different pair (a job of two holes plans in a few seconds).
PAIRS = [((1150.0, 1100.0), (1250.0, 1150.0)), ((1100.0, 1000.0), (1300.0, 1050.0)),
         ((1200.0, 1250.0), (1350.0, 1200.0)), ((1000.0, 1150.0), (1150.0, 1250.0))]


def job_toml(path: Path, name: str, holes: list[tuple[float, float]], workcell: Path = WORKCELL) -> Path:
    """A job file in the format of problems/*.toml."""
    lines = [f'name = "{name}"', f'workcell = "{workcell}"', 'order = "keep"', ""]
    for k, (x, y) in enumerate(holes):
        lines += ["[[holes]]", f'id = "H{k + 1}"', f"x_mm = {x}", f"y_mm = {y}", ""]
    path.write_text("\n".join(lines))
    return path


@pytest.fixture(scope="module")
def client():
    """One LocalCluster of two single-threaded worker processes for the module."""
    from coordplan.plant.runner import dask_client, warm_up

    with dask_client(BatchSettings(workers=2)) as c:
        c.run(warm_up)
        yield c


def test_discover_folders_csvs_and_hashes(tmp_path):
    a = job_toml(tmp_path / "a.toml", "a", [PAIRS[0][0]])
    (tmp_path / "b_holes.csv").write_text("id,x_mm,y_mm\nB1,1200,1100\n")
    (tmp_path / "b.toml").write_text(f'name = "b"\nworkcell = "{WORKCELL}"\nholes_csv = "b_holes.csv"\n')
    (tmp_path / "c.csv").write_text("id,x_mm,y_mm\nC1,1200,1100\n")
    wc = tmp_path / "workcell_default.toml"
    wc.write_text(WORKCELL.read_text())
    specs = discover([tmp_path], "fast")
    # b_holes.csv belongs to b.toml; the workcell file is not a job; c.csv takes the workcell beside it.
    assert [s.name for s in specs] == ["a", "b", "c"]
    assert specs[2].workcell == str(wc.resolve())
    h = {s.name: s.inputs_hash for s in specs}
    assert inputs_hash(a, None, "paper") != h["a"]  # the mode is an input
    (tmp_path / "b_holes.csv").write_text("id,x_mm,y_mm\nB1,1200,1101\n")
    assert discover([tmp_path], "fast")[1].inputs_hash != h["b"]  # so is the CSV a job names
    wc.write_text(WORKCELL.read_text().replace("pitch_mm = 340.0", "pitch_mm = 341.0"))
    assert discover([tmp_path], "fast")[2].inputs_hash != h["c"]  # and its workcell
    assert discover([tmp_path], "fast")[0].inputs_hash == h["a"]
    (tmp_path / "sub").mkdir()
    job_toml(tmp_path / "sub" / "a.toml", "a2", [PAIRS[0][0]])
    with pytest.raises(ProblemError, match="two jobs are named 'a'"):
        discover([tmp_path, tmp_path / "sub"], "fast")


def test_vary_syntax(tmp_path):
    import tomllib

    data = tomllib.loads(WORKCELL.read_text())
    v = parse_vary("robot.base_position_mm=1250,550,2900;1300,550,2900", data)
    assert v.values == ([1250.0, 550.0, 2900.0], [1300.0, 550.0, 2900.0])
    assert parse_vary("fixture.agents=2,3", data).values == (2, 3)
    with pytest.raises(ProblemError, match="robot.base_postion_mm.*no such key"):
        parse_vary("robot.base_postion_mm=1,2,3", data)
    with pytest.raises(ProblemError, match="expected 3 components"):
        parse_vary("robot.base_position_mm=1250,550", data)
    with pytest.raises(ProblemError, match="expected a int"):
        parse_vary("fixture.agents=2.5", data)
    vs = make_variants(WORKCELL, ["fixture.agents=3", "bench.pitch_mm=340,350"], tmp_path)
    # The given workcell (agents 2, pitch 340) is not in the product: it is added first.
    assert [(v.name, v.given) for v in vs] == [("given", True), ("v1", False), ("v2", False)]
    from coordplan.problem import load_workcell

    wc = load_workcell(vs[2].workcell)
    assert (wc.fixture.agents, wc.bench.pitch) == (3, 350.0)
    with pytest.raises(ProblemError, match="fixture.agents.*variant fixture.agents=0"):
        make_variants(WORKCELL, ["fixture.agents=0"], tmp_path / "bad")


def test_reach_map_agrees_with_the_screen():
    from coordplan.plant.reach import ReachSettings, holes_reachable, reach_map

    m = reach_map(WORKCELL, ReachSettings(spacing_mm=100.0, strips=1))
    assert m.points == 108 and m.inside.all()  # 1200 x 920 mm at 100 mm, cell centres
    # Issue 28: the default sheet ends where the robot's reach does (docs/conventions.md).
    assert m.share == 1.0
    # Beyond its far edge (the old sheet's far corner, y = 1650 mm) the screen's full search (40
    # random starts) finds no pose, as the old map did; the middle has one.
    assert holes_reachable(WORKCELL, [(700.0, 1650.0, None, None), (1200.0, 1150.0, None, None)]) == [False, True]


def test_refusal_and_crash_are_rows(tmp_path, monkeypatch):
    off = discover([job_toml(tmp_path / "off.toml", "off", [(100.0, 100.0)])], "fast")[0]
    row = run_job(off, str(tmp_path))
    assert row["status"] == Outcome.REFUSED.value
    assert "holes[H1]" in row["error"] and "off the sheet" in row["error"] and "\n" not in row["error"]
    import coordplan.problem

    def boom(*_a, **_k):
        raise ZeroDivisionError("float division by zero\nin the planner")

    monkeypatch.setattr(coordplan.problem, "load_job", boom)  # the task imports it from the package
    row = run_job(off, str(tmp_path))
    assert row["status"] == Outcome.CRASHED.value
    assert row["error"] == "ZeroDivisionError: float division by zero in the planner"


@pytest.mark.slow
def test_batch_interrupt_resume_and_rerun(client, tmp_path):
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    for k, pair in enumerate(PAIRS[:3]):
        job_toml(jobs / f"j{k}.toml", f"j{k}", list(pair))
    job_toml(jobs / "off.toml", "off", [(100.0, 100.0)])
    specs = discover([jobs], "fast")
    out = tmp_path / "out"

    def interrupt(row, done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # Ctrl-C after the first finished job
        run_batch(specs, out, client=client, on_row=interrupt)
    first = read_rows(out)
    assert len(first) == 1
    with (out / "results.csv").open() as f:
        assert [r["key"] for r in csv.DictReader(f)] == [first[0]["key"]]
    r2 = run_batch(specs, out, client=client)
    assert sorted(r2.ran) == sorted(s.key for s in specs if s.key != first[0]["key"])
    assert r2.kept == (first[0]["key"],)
    rows = read_rows(out)
    assert sorted(r["key"] for r in rows) == sorted(s.key for s in specs)
    by = {r["job"]: r for r in rows}
    assert by["off"]["status"] == "refused" and "off the sheet" in by["off"]["error"]
    import coordplan

    for k in range(3):
        r = by[f"j{k}"]
        assert r["status"] == "planned" and r["holes"] == 2
        assert r["makespan_s"] >= r["lower_bound_s"] - 1e-6
        assert coordplan.validate(out / r["plan_path"]) == []
    assert not [p for p in (out / "plans" / "fast").iterdir() if p.name.startswith(".")]  # no temporaries left
    r3 = run_batch(specs, out, client=client)
    assert r3.ran == () and len(r3.kept) == 4  # a second run plans nothing
    job_toml(jobs / "j0.toml", "j0", [PAIRS[3][0]])  # changed inputs are planned again
    r4 = run_batch(discover([jobs], "fast"), out, client=client)
    assert r4.ran == ("j0/fast",)
    assert {r["job"]: r["holes"] for r in read_rows(out)}["j0"] == 1
    log = (out / "batch.log").read_text().splitlines()
    assert len(log) == 1 + 3 + 1  # one line per finished job of every run


def test_killed_worker_loses_no_job(client, tmp_path):
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    for k, pair in enumerate(PAIRS[:3]):  # one hole each: the cheapest jobs that take long enough to kill
        job_toml(jobs / f"k{k}.toml", f"k{k}", list(pair[:1]))
    specs = discover([jobs], "fast")
    pids = client.run(os.getpid)
    killed: list[tuple[str, int, list[str]]] = []

    def executing() -> dict[str, list[str]]:
        """The batch's tasks each worker is running now (not those assigned to it and waiting)."""
        return client.run(lambda dask_worker: sorted(str(ts.key) for ts in dask_worker.state.executing
                                                     if str(ts.key).startswith("coordplan-batch")))

    def killer() -> None:
        deadline = time.monotonic() + 300.0
        while time.monotonic() < deadline and not killed:
            for addr, keys in executing().items():
                if keys and addr in pids:
                    time.sleep(0.5)  # mid-job: still running the same job half a second later
                    if keys == executing().get(addr):
                        os.kill(pids[addr], signal.SIGKILL)
                        killed.append((addr, pids[addr], keys))
                        return
            time.sleep(0.05)

    t = threading.Thread(target=killer)
    t.start()
    result = run_batch(specs, tmp_path / "out", client=client)
    t.join()
    assert killed, "no worker was killed"
    rows = read_rows(tmp_path / "out")
    assert sorted(r["key"] for r in rows) == sorted(s.key for s in specs)  # each job exactly once
    assert all(r["status"] == "planned" for r in rows), [r["error"] for r in rows]
    mid_job = [r for r in rows if any(k.endswith(r["key"]) for k in killed[0][2])]  # the job it died on
    assert mid_job and all(r["worker"].split(":")[1] != str(killed[0][1]) for r in mid_job)  # planned elsewhere
    assert len(result.ran) == len(specs)
    assert run_batch(specs, tmp_path / "out", client=client).ran == ()  # a second run plans nothing


@pytest.mark.slow
def test_study_shows_holes_out_of_reach(client, tmp_path):
    from coordplan.plant.reach import ReachSettings
    from coordplan.plant.study import run_study

    # Hole F lies 1450 mm in front of the robot moved back to y = 250 mm, beyond its reach there
    # (the default placement reaches it).
    job = job_toml(tmp_path / "far.toml", "far", [(1250.0, 1150.0), (1250.0, 1550.0)])
    result = run_study(WORKCELL, [job], ["robot.base_position_mm=1250,550,2900;1250,250,2900"], tmp_path / "out",
                       reach=ReachSettings(spacing_mm=100.0), client=client)
    by = {r["variant"]: r for r in result.rows}
    assert by["given"]["all_planned"] and by["given"]["holes_out_of_reach"] == 0
    v1 = by["v1"]
    assert v1["refused"] == 1 and v1["holes_out_of_reach"] == 1 and v1["out_of_reach"] == "far:H2"
    refusal = next(r for r in result.batch.rows if r["variant"] == "v1")["error"]
    assert "H2" in refusal
    assert result.maps["v1"].share < result.maps["given"].share
    m = result.maps["v1"]
    j = int(abs(m.ys - 1550.0).argmin())
    i = int(abs(m.xs - 1250.0).argmin())
    assert not m.reachable[j, i] and result.maps["given"].reachable[j, i]  # the map shows it too
    assert result.best == "given" and "given workcell is best" in result.verdict
    for name in ("study.md", "study.csv", "study.parquet", "study.png", "reach_given.png", "reach_v1.png",
                 "results.parquet", "summary.md", "summary.html"):
        assert (tmp_path / "out" / name).stat().st_size > 0


def test_cli_batch_exit_code_table_and_summary(client, tmp_path):
    """The command line, on a running scheduler's cluster (--scheduler: the path of a real cluster)."""
    import subprocess
    import sys

    for k in range(2):
        job_toml(tmp_path / f"off{k}.toml", f"off{k}", [(100.0, 100.0 + k)])
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "coordplan", "batch", str(tmp_path), "--out", str(out),
                          "--scheduler", client.scheduler.address], capture_output=True, text=True, timeout=600)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().splitlines()[-1] == f"coordplan batch: 2 of 2 jobs not planned (see {out / 'summary.md'})"
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["key"], r["status"]) for r in rows] == [("off0/fast", "refused"), ("off1/fast", "refused")]
    summary = (out / "summary.md").read_text()
    assert "Refusals (2)" in summary and summary.count("lies off the sheet outline") == 2
    assert "lies off the sheet outline" in (out / "summary.html").read_text()
    assert len((out / "batch.log").read_text().splitlines()) == 2
