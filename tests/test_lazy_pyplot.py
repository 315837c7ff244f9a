"""TOPP-RA's eager ``import matplotlib.pyplot`` is deferred (coordplan/timing/lazy_pyplot.py): a
process that plans does not load pyplot, and one that draws gets the real module."""

from __future__ import annotations

import subprocess
import sys


def _run(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_planning_imports_leave_pyplot_unloaded_and_drawing_works() -> None:
    out = _run("import sys, coordplan.pipeline.assemble\n"
               "print(type(sys.modules['matplotlib.pyplot']).__name__, 'matplotlib.figure' in sys.modules)\n"
               "import matplotlib\nmatplotlib.use('Agg')\n"
               "import matplotlib.pyplot as plt\n"
               "fig, ax = plt.subplots(); ax.plot([0, 1], [0, 1])\n"
               "print(type(sys.modules['matplotlib.pyplot']).__name__, type(fig).__name__, plt.get_backend())")
    first, second = out.splitlines()
    assert first == "_Deferred False"  # the stand-in; the figure machinery not imported
    assert second.lower() == "module figure agg"  # the real module, once used
