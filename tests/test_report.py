"""Reports: built for every reference problem, PNGs of the expected size, the page checked in Chromium."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import JOBS, PROBLEMS
from coordplan.plan import PlanSettings, make_plan, write_plan
from coordplan.problem import load_problem
from coordplan.report import FIGURES, write_report
from coordplan.timing import Mode, TimingSettings

REPORT_JOBS = [p for p in JOBS if p.stem != "scale_1000"]
#: Expected PNG sizes [px]: 10 x 6 in at 120 dpi; the solver panel is 12 x 6 in.
EXPECTED_PX = {name: ((1440, 720) if name == "fig_solvers.png" else (1200, 720)) for name, _ in FIGURES}
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROME_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    out = {}
    for p in REPORT_JOBS:
        d = tmp_path_factory.mktemp(p.stem)
        pr = load_problem(p)
        b = make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST)))
        write_plan(d, b.plan)
        write_report(d / "plan.json", animation=p.stem in ("paper_sparse", "mrroc_m3"))
        out[p.stem] = d
    return out


@pytest.mark.parametrize("path", REPORT_JOBS, ids=lambda p: p.stem)
def test_report_for_every_problem(path: Path, reports) -> None:
    from PIL import Image

    d = reports[path.stem]
    html = (d / "report.html").read_text()
    assert "coordplan report" in html and "Validation: passed" in html
    assert "src=\"data:image/png;base64," in html and "http" not in html.split("<body>")[1].split("<script>")[0]
    for name, _ in FIGURES:
        png = d / name
        assert png.stat().st_size > 10_000
        with Image.open(png) as im:
            assert im.size == EXPECTED_PX[name]
            arr = np.asarray(im.convert("L"))
            assert arr.std() > 5.0  # not blank
    assert (d / "report.md").read_text().startswith("# coordplan report:")


def _chrome(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([CHROMIUM, *CHROME_FLAGS, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it)")
def test_page_renders_in_headless_chromium(reports, tmp_path: Path) -> None:
    from PIL import Image

    d = reports["paper_sparse"]
    url = (d / "report.html").resolve().as_uri()
    dom = _chrome(f"--user-data-dir={tmp_path / 'u1'}", "--virtual-time-budget=10000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert 'id="img-check">images 6 broken 0<' in dom.stdout  # 5 figures + the animation, none broken
    shot = tmp_path / "shot.png"
    r = _chrome(f"--user-data-dir={tmp_path / 'u2'}", "--window-size=1300,2400", f"--screenshot={shot}", url)
    assert r.returncode == 0 and shot.exists()
    with Image.open(shot) as im:
        arr = np.asarray(im.convert("L"), dtype=float)
    assert arr.shape[:2] == (2400, 1300)
    assert arr.std() > 20.0  # figures drawn, not a blank page
    assert (arr < 128).mean() > 0.01  # dark pixels: text and plot lines


def test_report_of_a_failed_run(tmp_path: Path) -> None:
    wc = tmp_path / "wc.toml"
    wc.write_text((PROBLEMS / "workcell_default.toml").read_text().replace(
        "[[650.0, 700.0], [1850.0, 700.0], [1850.0, 1700.0], [650.0, 1700.0]]",
        "[[0.0, 0.0], [2700.0, 0.0], [2700.0, 2400.0], [0.0, 2400.0]]"))
    csv = tmp_path / "far.csv"
    csv.write_text("id,x_mm,y_mm\nA,1200,1100\nFAR,2500,2250\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "coordplan", "plan", "--workcell", str(wc), "--holes", str(csv),
                        "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 2
    page = write_report(out / "diagnostics.json")
    html = page.read_text()
    assert "could not be planned" in html and "FAR" in html and "out of reach" in html


def test_cli_report_help_and_quiet_library(capfd) -> None:
    r = subprocess.run([sys.executable, "-m", "coordplan", "report", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "diagnostics.json" in r.stdout
    # The library prints nothing of its own (IPOPT, HiGHS, TOPP-RA silenced).
    pr = load_problem(PROBLEMS / "paper_close_even.toml")
    make_plan(pr, PlanSettings(timing=TimingSettings(mode=Mode.FAST)))
    out, err = capfd.readouterr()
    assert out == ""
