"""The results table of a batch: one row per job (key: variant, job, mode), as Parquet (pyarrow)
and CSV, rewritten atomically after every finished job, so that an interrupted run leaves a whole
table of what finished; and the log, one line per finished job.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from coordplan.atomic import write_atomic

#: The columns, in order, with their Arrow types (docs/batch.md describes each).
SCHEMA = pa.schema([
    ("key", pa.string()),
    ("variant", pa.string()),
    ("job", pa.string()),
    ("mode", pa.string()),
    ("status", pa.string()),
    ("error", pa.string()),
    ("holes", pa.int64()),
    ("makespan_s", pa.float64()),
    ("robot_idle_s", pa.float64()),
    ("lower_bound_s", pa.float64()),
    ("supports", pa.int64()),
    ("wall_time_s", pa.float64()),
    ("plan_path", pa.string()),
    ("source", pa.string()),
    ("workcell", pa.string()),
    ("inputs_hash", pa.string()),
    ("worker", pa.string()),
    ("finished_at", pa.string()),
])
COLUMNS = tuple(SCHEMA.names)
TABLE_NAME = "results.parquet"
CSV_NAME = "results.csv"
LOG_NAME = "batch.log"


def _clean(row: dict[str, Any]) -> dict[str, Any]:
    return {c: row.get(c) for c in COLUMNS}


class ResultsTable:
    """The rows of one output folder, keyed by ``key``; :meth:`put` replaces a job's row and writes
    both files atomically (a temporary beside each, renamed into place)."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.rows: dict[str, dict[str, Any]] = {r["key"]: r for r in read_rows(self.out_dir)}

    def put(self, row: dict[str, Any]) -> None:
        """Set the row of ``row['key']`` and write the table (Parquet, then CSV)."""
        self.rows[row["key"]] = _clean(row)
        self.write()

    def write(self) -> None:
        """Write results.parquet and results.csv (each atomically), rows sorted by key."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        rows = [self.rows[k] for k in sorted(self.rows)]
        table = pa.Table.from_pylist(rows, schema=SCHEMA)
        sink = io.BytesIO()
        pq.write_table(table, sink)
        write_atomic(self.out_dir / TABLE_NAME, sink.getvalue())
        text = io.StringIO()
        w = csv.DictWriter(text, fieldnames=list(COLUMNS), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
        write_atomic(self.out_dir / CSV_NAME, text.getvalue())


def read_rows(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of an output folder's results.parquet (none when there is none yet)."""
    path = Path(out_dir) / TABLE_NAME
    if not path.exists():
        return []
    return [_clean(r) for r in pq.read_table(path).to_pylist()]


def log_line(out_dir: Path, row: dict[str, Any]) -> str:
    """Append one JSON line for a finished job to the log (batch.log); returns a readable line."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    entry = {k: row.get(k) for k in ("finished_at", "key", "status", "makespan_s", "wall_time_s", "worker", "error")}
    with (Path(out_dir) / LOG_NAME).open("a") as f:
        f.write(json.dumps(entry) + "\n")
        f.flush()
    return format_row(row)


def format_row(row: dict[str, Any]) -> str:
    """One line for the terminal: key, outcome, makespan or the refusal."""
    if row["status"] == "planned":
        what = f"makespan {row['makespan_s']:.2f} s"
    else:
        what = row.get("error") or ""
    return f"{row['key']}: {row['status']} in {row.get('wall_time_s') or 0.0:.1f} s, {what}"


def select(rows: Iterable[dict[str, Any]], **equal: Any) -> list[dict[str, Any]]:
    """Rows whose columns equal the given values."""
    return [r for r in rows if all(r.get(k) == v for k, v in equal.items())]


__all__ = ["COLUMNS", "CSV_NAME", "LOG_NAME", "SCHEMA", "TABLE_NAME", "ResultsTable", "format_row", "log_line",
           "read_rows", "select"]
