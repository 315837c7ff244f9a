"""The summary page of a batch beside its table: summary.md and summary.html (totals, the slowest
jobs, every refusal and crash)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jinja2
from tabulate import tabulate

from coordplan.atomic import write_atomic
from coordplan.plant.task import Outcome

#: Jobs listed as the slowest (by planning wall time) [-].
SLOWEST = 10

_HTML = jinja2.Template("""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>body{font-family:sans-serif;margin:2em;max-width:70em}table{border-collapse:collapse}
td,th{border:1px solid #bbb;padding:0.2em 0.6em;text-align:left}th{background:#eee}
.refused{color:#a40}.crashed{color:#c00;font-weight:bold}</style></head><body>
<h1>{{ title }}</h1>
<table>{% for k, v in totals %}<tr><th>{{ k }}</th><td>{{ v }}</td></tr>{% endfor %}</table>
{% for section in sections %}<h2>{{ section.title }}</h2>
{% if section.rows %}<table><tr>{% for h in section.header %}<th>{{ h }}</th>{% endfor %}</tr>
{% for r in section.rows %}<tr class="{{ section.css }}">{% for c in r %}<td>{{ c }}</td>{% endfor %}</tr>
{% endfor %}</table>{% else %}<p>None.</p>{% endif %}
{% endfor %}</body></html>
""", autoescape=True)


def _f(v: Any, digits: int = 2) -> str:
    return "" if v is None else f"{v:.{digits}f}"


def sections(rows: list[dict[str, Any]]) -> tuple[list[tuple[str, str]], list[dict[str, Any]]]:
    """The page's totals (label, value) and its tables (title, header, rows)."""
    planned = [r for r in rows if r["status"] == Outcome.PLANNED.value]
    refused = [r for r in rows if r["status"] == Outcome.REFUSED.value]
    crashed = [r for r in rows if r["status"] == Outcome.CRASHED.value]
    wall = [r["wall_time_s"] for r in rows if r.get("wall_time_s") is not None]
    totals = [
        ("jobs", str(len(rows))),
        ("planned", str(len(planned))),
        ("refused", str(len(refused))),
        ("crashed", str(len(crashed))),
        ("holes planned", str(sum(int(r["holes"] or 0) for r in planned))),
        ("total makespan [s]", _f(sum(float(r["makespan_s"]) for r in planned))),
        ("total robot idle [s]", _f(sum(float(r["robot_idle_s"] or 0.0) for r in planned))),
        ("planning wall time, summed over jobs [s]", _f(sum(wall), 1)),
    ]
    slow = sorted((r for r in rows if r.get("wall_time_s") is not None), key=lambda r: -float(r["wall_time_s"]))
    tables = [
        {"title": f"Slowest {min(SLOWEST, len(slow))} jobs (planning wall time)", "css": "",
         "header": ["job", "status", "holes", "wall time [s]", "makespan [s]", "lower bound [s]", "plan"],
         "rows": [[r["key"], r["status"], r["holes"] if r["holes"] is not None else "", _f(r["wall_time_s"], 1),
                   _f(r["makespan_s"]), _f(r["lower_bound_s"]), r["plan_path"]] for r in slow[:SLOWEST]]},
        {"title": f"Refusals ({len(refused)})", "css": "refused", "header": ["job", "reason"],
         "rows": [[r["key"], r["error"]] for r in refused]},
        {"title": f"Crashes ({len(crashed)})", "css": "crashed", "header": ["job", "error"],
         "rows": [[r["key"], r["error"]] for r in crashed]},
    ]
    return totals, tables


def write_summary(out_dir: Path, rows: list[dict[str, Any]], title: str = "coordplan batch") -> list[Path]:
    """Write summary.md and summary.html into ``out_dir`` (each atomically); returns their paths."""
    totals, tables = sections(rows)
    md = [f"# {title}", "", tabulate(totals, headers=["", ""], tablefmt="github"), ""]
    for t in tables:
        md += [f"## {t['title']}", ""]
        md += [tabulate(t["rows"], headers=t["header"], tablefmt="github") if t["rows"] else "None.", ""]
    out = Path(out_dir)
    paths = [write_atomic(out / "summary.md", "\n".join(md)),
             write_atomic(out / "summary.html", _HTML.render(title=title, totals=totals, sections=tables))]
    return paths


__all__ = ["write_summary"]
