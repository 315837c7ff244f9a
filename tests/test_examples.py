"""The numbered examples run as a user runs them: from another folder. The first in its own
process (the script as a user starts it: its imports, its exit code); the others in the test's
process with the same argument and working folder (``runpy``, as ``python SCRIPT OUT`` runs it),
which saves each a fresh interpreter's ~4-5 s of imports (docs/testing.md)."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("[0-9][0-9]_*.py"))


def test_there_are_examples() -> None:
    assert [p.name[:2] for p in EXAMPLES] == [f"{k:02d}" for k in range(1, len(EXAMPLES) + 1)]
    assert len(EXAMPLES) >= 3


def test_the_first_example_runs_in_its_own_process_from_another_folder(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(EXAMPLES[0]), str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("script", EXAMPLES[1:], ids=lambda p: p.stem)
def test_example_runs_from_another_folder(script: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(script), str(tmp_path / "out")])
    runpy.run_path(str(script), run_name="__main__")  # an exception (an example's own assert too) fails it
    out = capsys.readouterr()
    assert out.out.strip()  # each example reports what it did
    assert "Traceback" not in out.err
