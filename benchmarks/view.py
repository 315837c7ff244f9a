"""3D view benchmark (issue 29): the page's size and what fills it, the time to write it, and the
time headless Chromium (WebGL by SwiftShader, on the CPU) takes from navigation to the first drawn
frame, for plans already written (``coordplan plan ... --out DIR``).

    python benchmarks/view.py out/m3/plan.json out/s1000/plan.json [--repeats 3]
        [--out benchmarks/results/view.md]

Medians of ``--repeats`` runs. The browser figure is the page's own ``status.ready_ms``
(performance.now() when the first frame is drawn, from the navigation's start); a real GPU is
faster than SwiftShader.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import re
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from cdp import CHROMIUM, Browser  # noqa: E402

from coordplan.planfile.io import load_plan  # noqa: E402
from coordplan.report.tables import markdown_table  # noqa: E402
from coordplan.view import VIEW_FILE, view_html  # noqa: E402


def measure(plan_path: Path, repeats: int) -> dict[str, object]:
    plan = load_plan(plan_path)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        text, frames = view_html(plan)
        times.append(time.perf_counter() - t0)
    page = plan_path.parent / VIEW_FILE
    page.write_text(text)
    scene = re.search(r'<script type="application/json" id="scene-data">(.*?)</script>', text, re.S)
    assert scene is not None
    data = json.loads(scene.group(1).replace("<\\/", "</"))
    frame_bytes = len(data["frames"]["t"]) + len(data["frames"]["q"])
    three = (ROOT / "coordplan" / "view" / "vendor" / "three.min.js").stat().st_size
    row: dict[str, object] = {
        "plan": plan.problem.name, "holes": len(plan.holes), "makespan [s]": round(plan.makespan_s, 2),
        "samples": frames.samples, "frames": len(frames.t), "rate [Hz]": round(frames.rate_hz, 3),
        "page [MB]": round(len(text.encode()) / 1e6, 2), "frames, base64 [MB]": round(frame_bytes / 1e6, 2),
        "three.js [MB]": round(three / 1e6, 2),
        "scene rest [MB]": round((len(scene.group(1)) - frame_bytes) / 1e6, 2),
        "write [s]": round(statistics.median(times), 3),
    }
    assert len(base64.b64decode(data["frames"]["t"])) == 8 * len(frames.t)
    if CHROMIUM is not None:
        ready = []
        for _ in range(repeats):
            b = Browser(1400, 900)
            try:
                b.open(page.resolve().as_uri() + f"#t={plan.makespan_s / 2}")
                st = b.evaluate("coordplanView.status")
                assert st["ok"], st["errors"]
                ready.append(st["ready_ms"])
                row["JS heap [MB]"] = round(b.evaluate("performance.memory.usedJSHeapSize") / 1e6, 1)
            finally:
                b.close()
        row["first frame in Chromium/SwiftShader [s]"] = round(statistics.median(ready) / 1000, 2)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("plans", nargs="+", type=Path)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "view.md")
    args = ap.parse_args()
    rows = []
    for p in args.plans:
        rows.append(measure(p, args.repeats))
        print(json.dumps(rows[-1]), flush=True)
    head = list(rows[0])
    table = markdown_table(head, [[r.get(k, "") for k in head] for r in rows])
    text = ("# 3D view: page size and load time (benchmarks/view.py)\n\n"
            f"Medians of {args.repeats} runs; {time.strftime('%Y-%m-%d')}; load average "
            f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end.\n\n" + "\n".join(table) + "\n")
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
