"""docs/benchmarks.md as one generated page: what was run, on what, and every table of one run.

``coordplan bench --page docs/benchmarks.md`` writes it whole (nothing on it is edited by hand),
from the rows of the run it has just finished, so every figure on the page is of the code that
produced it. The history of earlier runs lives apart (docs/benchmarks_history.md).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from coordplan.bench.summary import summarise

#: What each table compares, in words that hold whatever the figures (the figures are the tables').
ABOUT = """\
## What each table compares

- **Per problem and mode**: each reference job and generated grid planned end to end (`make_plan`,
  which validates the plan before returning it: every arm body clear of the sheet, the bench and
  the agents at every sample, every stroke along its normal), with its makespan, drilling span,
  robot idle time, supports and base steps, and the wall time of each stage measured alone.
- **Whole-path NLP against the paper's per-waypoint IK**: the same waypoints solved as one CasADi /
  IPOPT NLP (cold: the build included) and by the paper's per-waypoint method; residuals, the drill
  axis's error from the normal, joint steps and travel.
- **Robot timing against the NLP**: TOPP-RA and Ruckig's share of the manipulator's time.
- **SARSA against the exact shortest path**: every base move learned by SARSA, its duration against
  Dijkstra's on the same step graph (the gap), and the time per move against the paper's learning.
- **Base goals**: the paper's Eq. 6-8 as written against the default goal rule.
- **The Eq. 5 support rule against the constrained program**: supports, locomotion and robot idle.
- **Paper mode against fast mode**, and **the real SwarmItFIX jobs against the real planner** (the
  MRROC++ plans' drilling spans).
- **Scaling**: each stage's median time against the number of holes, with the fitted exponent.
"""


def _load() -> str:
    """The machine's load averages over 1, 5 and 15 minutes, or '?' where the OS gives none."""
    try:
        return ", ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "?"


def page_text(rows: list[dict[str, Any]], machine: dict[str, Any], command: str, plot: Path | None) -> str:
    """The whole page: the command, the machine, what each table compares, then the run's tables.

    Args:
        rows: Every row of the run (``read_rows`` of its results.csv).
        machine: ``runner.machine()`` of the machine that ran it.
        command: The command line that produced the run, as a user would type it.
        plot: Where the scaling figure is written (beside the page), or None.
    """
    head = [
        "# Benchmarks",
        "",
        "Generated whole by one command from one run of today's code; do not edit by hand:",
        "",
        "```",
        command,
        "```",
        "",
        f"Run finished {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
        f"{machine.get('cores')} cores, {machine.get('memory_gib', '?')} GiB; load average at the end "
        f"{_load()} (1, 5, 15 min: above the core count, other work shared the machine and the timings "
        "are inflated). Timings are medians of the repeats, every method of a comparison measured in the "
        "same run on the same machine; makespans and the other plan figures do not depend on the machine.",
        "",
        "Earlier runs, issue by issue, and what changed between them: docs/benchmarks_history.md. The "
        "focused benchmarks (`benchmarks/*.py`: hole order, the global fixture schedule, plan output, "
        "resampling, curved sheets) write their own pages to `benchmarks/results/`.",
        "",
        ABOUT,
    ]
    return "\n".join(head) + "\n" + summarise(rows, machine, plot=plot)
