"""Issue 28's regression set for the ladder branch (docs/ladder.md): seeded random jobs over the whole
default sheet, in the default cell and in a copy with the robot's base moved (+150 mm x, +50 mm y,
100 mm lower), written as job TOMLs to plan with ``coordplan plan JOB --out DIR``.

    python benchmarks/ladder_regression.py OUT_DIR [SEED ...]   (default seeds: 0 1 2 7 14 20 21 23)
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np

from coordplan.bench.cases import random_holes
from coordplan.problem import load_workcell

ROOT = Path(__file__).resolve().parent.parent
#: The moved cell's base offset from the default's [mm] (issue 28's "a cell other than the default").
BASE_SHIFT_MM = (150.0, 50.0, -100.0)
#: Holes per job: drawn from this seed offset, 4-30 as in issue 28 [-].
COUNT_SEED_OFFSET = 10_000
DEFAULT_SEEDS = (0, 1, 2, 7, 14, 20, 21, 23)


def write_jobs(out: Path, seeds: tuple[int, ...] = DEFAULT_SEEDS) -> list[Path]:
    """Write ``workcell_{default,moved}.toml`` and ``rand_{seed}_{cell}.toml`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    text = (ROOT / "problems" / "workcell_default.toml").read_text()

    def moved(m: re.Match[str]) -> str:
        xyz = [float(m[k]) + d for k, d in zip((1, 2, 3), BASE_SHIFT_MM)]
        return f"base_position_mm = [{xyz[0]}, {xyz[1]}, {xyz[2]}]"

    (out / "workcell_default.toml").write_text(text)
    (out / "workcell_moved.toml").write_text(
        re.sub(r"base_position_mm = \[([-\d.]+), ([-\d.]+), ([-\d.]+)\]", moved, text, count=1))
    outline = load_workcell(ROOT / "problems" / "workcell_default.toml").sheet.outline
    jobs = []
    for seed in seeds:
        n = int(np.random.default_rng(COUNT_SEED_OFFSET + seed).integers(4, 31))
        holes = random_holes(seed, n, outline)
        for cell in ("default", "moved"):
            lines = [f'name = "rand_{seed}_{cell}"', f'workcell = "workcell_{cell}.toml"', ""]
            for h in holes:
                lines += ["[[holes]]", f'id = "{h.id}"', f"x_mm = {h.x}", f"y_mm = {h.y}", ""]
            path = out / f"rand_{seed}_{cell}.toml"
            path.write_text("\n".join(lines))
            jobs.append(path)
    return jobs


if __name__ == "__main__":
    seeds = tuple(int(s) for s in sys.argv[2:]) or DEFAULT_SEEDS
    for p in write_jobs(Path(sys.argv[1]), seeds):
        print(p)
