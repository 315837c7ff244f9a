"""A layout study: every variant of the workcell (coordplan.plant.variants) times the jobs, planned
as one batch on one Dask cluster, with a reachability map for each robot placement
(coordplan.plant.reach), a table, figures and the best variant.

The best variant plans every job with the least total makespan; the study says by how much it
beats the workcell as given (which is always one of the variants).
"""

from __future__ import annotations

import hashlib
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coordplan.plant.jobs import JobSpec, discover
from coordplan.plant.reach import ReachMap, ReachSettings, fill_strip, grid, holes_reachable
from coordplan.plant.runner import BatchResult, BatchSettings, dask_client, run_batch, warm_up
from coordplan.plant.task import Outcome
from coordplan.plant.variants import Variant, make_variants

#: The study table's columns (docs/batch.md).
STUDY_COLUMNS = ("variant", "label", "given", "jobs", "planned", "refused", "crashed", "all_planned",
                 "total_makespan_s", "reach_share", "holes_out_of_reach", "out_of_reach", "map_time_s", "best")


@dataclass(frozen=True)
class StudyResult:
    """The outcome of a study.

    Attributes:
        out_dir: Output folder.
        variants: The variants, the given one among them.
        rows: The study table (one row per variant; STUDY_COLUMNS).
        best: Name of the best variant (every job planned, least total makespan), or None.
        gain_s: How much less total makespan the best variant takes than the given one [s] (None
            when the given workcell does not plan every job, or there is no best).
        batch: The batch of every variant's jobs.
        maps: Reachability maps by variant name.
    """

    out_dir: Path
    variants: tuple[Variant, ...]
    rows: tuple[dict[str, Any], ...]
    best: str | None
    gain_s: float | None
    batch: BatchResult
    maps: dict[str, ReachMap]

    @property
    def verdict(self) -> str:
        """One line naming the best variant and its gain over the given workcell."""
        by = {r["variant"]: r for r in self.rows}
        given = next(v for v in self.variants if v.given)
        g = by[given.name]
        if self.best is None:
            return "no variant plans every job"
        b = next(v for v in self.variants if v.name == self.best)
        total = by[self.best]["total_makespan_s"]
        if self.best == given.name:
            return f"the given workcell is best: every job planned, total makespan {total:.2f} s"
        if self.gain_s is None:
            return (f"best: {b.name} ({b.label}): every job planned, total makespan {total:.2f} s; the given "
                    f"workcell plans {g['planned']} of {g['jobs']} jobs")
        pct = 100.0 * self.gain_s / g["total_makespan_s"] if g["total_makespan_s"] else 0.0
        return (f"best: {b.name} ({b.label}): total makespan {total:.2f} s, {self.gain_s:.2f} s ({pct:.1f} %) "
                f"less than the given workcell's {g['total_makespan_s']:.2f} s")


def _map_key(workcell_path: str, settings: ReachSettings) -> str:
    h = hashlib.sha256(Path(workcell_path).read_bytes())
    h.update(repr(sorted(asdict(settings).items())).encode())
    return h.hexdigest()


def _load_map(path: Path, key: str) -> ReachMap | None:
    if not path.exists():
        return None
    with np.load(path) as z:
        if str(z["key"]) != key:
            return None
        return ReachMap(z["xs"], z["ys"], z["inside"], z["reachable"], float(z["time_s"]), int(z["random_points"]),
                        int(z["solves"]), float(z["cpu_s"]))


def _save_map(path: Path, key: str, m: ReachMap) -> None:
    from coordplan.atomic import writing

    with writing(path) as tmp:
        np.savez(tmp, key=key, xs=m.xs, ys=m.ys, inside=m.inside, reachable=m.reachable, time_s=m.time_s,
                 random_points=m.random_points, solves=m.solves, cpu_s=m.cpu_s)


def _job_holes(specs: list[JobSpec]) -> list[tuple[str, float, float, float | None, Any]]:
    """(job:hole, x, y, z, normal) of the jobs that drill the workcell's own sheet."""
    from coordplan.problem import load_problem

    out = []
    for s in specs:
        try:
            pr = load_problem(None, workcell=s.workcell, holes_csv=s.path) if s.path.lower().endswith(".csv") \
                else load_problem(s.path, workcell=s.workcell)
        except Exception:  # a job that does not load is refused by the batch, with its reason
            continue
        if pr.job.sheet is not None:
            continue
        out += [(f"{s.name}:{h.id}", h.x, h.y, h.z, h.normal) for h in pr.job.holes]
    return out


def run_study(workcell: str | Path, jobs: list[str | Path], vary: list[str], out_dir: str | Path,
              mode: str = "fast", settings: BatchSettings = BatchSettings(),
              reach: ReachSettings = ReachSettings(),
              on_row: Callable[[dict[str, Any], int, int], None] | None = None,
              say: Callable[[str], None] = lambda _m: None, client: Any = None) -> StudyResult:
    """Plan every variant of ``workcell`` (``vary``: ``KEY=V1,V2`` options) times ``jobs``; map
    each robot placement's reach; write study.parquet/.csv, study.md, the figures and the batch's
    own table and summary into ``out_dir``.

    ``client``: a dask.distributed Client to use (kept open) instead of starting a cluster.

    Raises:
        ProblemError: a bad ``--vary``, a variant whose workcell is invalid, a bad job list.
    """
    from contextlib import nullcontext

    from coordplan.plant.figures import reach_figure, study_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    variants = make_variants(Path(workcell), vary, out)
    specs_by: dict[str, list[JobSpec]] = {
        v.name: discover([Path(j) for j in jobs], mode, workcell=Path(v.workcell), variant=v.name) for v in variants}
    specs = [s for v in variants for s in specs_by[v.name]]
    mapped = [v for v in variants if v.changes_robot()]
    if mapped and not any(v.given for v in mapped):
        mapped.insert(0, next(v for v in variants if v.given))
    maps: dict[str, ReachMap] = {}
    holes_ok: dict[str, list[tuple[str, float, float, bool]]] = {}
    with (nullcontext(client) if client is not None else dask_client(settings)) as client:
        client.run(warm_up)
        pending = {}
        for v in mapped:
            path = out / "variants" / v.name / "reach.npz"
            key = _map_key(v.workcell, reach)
            m = _load_map(path, key)
            if m is not None:
                maps[v.name] = m
                continue
            from coordplan.problem import load_workcell

            nx = len(grid(load_workcell(v.workcell), reach.spacing_mm)[0])
            bounds = np.linspace(0, nx, max(1, reach.strips) + 1).round().astype(int)
            futs = [client.submit(fill_strip, v.workcell, int(a), int(b), reach, pure=False)
                    for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
            holes = _job_holes(specs_by[v.name])
            hfut = client.submit(holes_reachable, v.workcell, [h[1:] for h in holes], reach, pure=False)
            pending[v.name] = (futs, hfut, holes, path, key)
        say(f"{len(specs)} jobs in {len(variants)} variants; {len(pending)} reachability maps to draw")
        batch = run_batch(specs, out, settings, on_row=on_row, client=client)
        for name, (futs, hfut, holes, path, key) in pending.items():
            parts = [f.result() for f in futs]
            v = next(x for x in variants if x.name == name)
            from coordplan.problem import load_workcell

            xs, ys, inside = grid(load_workcell(v.workcell), reach.spacing_mm)
            reachable = np.concatenate([p[0] for p in parts], axis=1) & inside
            # On the cluster the strips run beside the planning: the map's time is its longest strip's
            # processor time (what it takes on free workers, their start aside).
            m = ReachMap(xs, ys, inside, reachable, max(p[4] for p in parts),
                         sum(p[2] for p in parts), sum(p[3] for p in parts), sum(p[4] for p in parts))
            _save_map(path, key, m)
            maps[name] = m
            ok = hfut.result()
            holes_ok[name] = [(h[0], h[1], h[2], r) for h, r in zip(holes, ok)]
            _write_holes(out / "variants" / name / "holes_reach.csv", holes_ok[name])
    for v in mapped:
        if v.name not in holes_ok:
            holes_ok[v.name] = _read_holes(out / "variants" / v.name / "holes_reach.csv")
    rows = _study_rows(variants, batch, maps, holes_ok)
    best_row = min((r for r in rows if r["all_planned"]), key=lambda r: r["total_makespan_s"], default=None)
    given_row = next(r for r in rows if r["given"])
    best = None if best_row is None else best_row["variant"]
    for r in rows:
        r["best"] = r["variant"] == best
    gain = None
    if best_row is not None and given_row["all_planned"]:
        gain = given_row["total_makespan_s"] - best_row["total_makespan_s"]
    result = StudyResult(out, tuple(variants), tuple(rows), best, gain, batch, maps)
    _write_table(out, rows)
    figs = [study_figure(out / "study.png", rows)]
    for v in mapped:
        data = tomllib.loads(Path(v.workcell).read_text())
        bp = data.get("robot", {}).get("base_position_mm")
        base_xy = (float(bp[0]), float(bp[1])) if isinstance(bp, list) and len(bp) >= 2 else None
        figs.append(reach_figure(out / f"reach_{v.name}.png", maps[v.name], f"{v.name}: {v.label}",
                                 [(x, y, r) for _, x, y, r in holes_ok[v.name]], base_xy))
    from coordplan.plant.summary import write_summary

    write_summary(out, list(batch.rows), title="coordplan study: every variant's jobs")
    _write_md(out, result, figs)
    return result


def _write_holes(path: Path, holes: list[tuple[str, float, float, bool]]) -> None:
    from coordplan.atomic import write_atomic

    lines = ["hole,x_mm,y_mm,reachable"] + [f"{h},{x!r},{y!r},{int(r)}" for h, x, y, r in holes]
    write_atomic(path, "\n".join(lines) + "\n")


def _read_holes(path: Path) -> list[tuple[str, float, float, bool]]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines()[1:]:
        h, x, y, r = line.rsplit(",", 3)
        out.append((h, float(x), float(y), r == "1"))
    return out


def _study_rows(variants: list[Variant], batch: BatchResult, maps: dict[str, ReachMap],
                holes_ok: dict[str, list[tuple[str, float, float, bool]]]) -> list[dict[str, Any]]:
    rows = []
    for v in variants:
        mine = [r for r in batch.rows if r["variant"] == v.name]
        planned = [r for r in mine if r["status"] == Outcome.PLANNED.value]
        m = maps.get(v.name)
        bad = [h for h, _, _, ok in holes_ok.get(v.name, []) if not ok]
        rows.append({
            "variant": v.name, "label": v.label, "given": v.given, "jobs": len(mine), "planned": len(planned),
            "refused": sum(1 for r in mine if r["status"] == Outcome.REFUSED.value),
            "crashed": sum(1 for r in mine if r["status"] == Outcome.CRASHED.value),
            "all_planned": len(planned) == len(mine),
            "total_makespan_s": sum(float(r["makespan_s"]) for r in planned),
            "reach_share": None if m is None else m.share,
            "holes_out_of_reach": None if v.name not in holes_ok else len(bad),
            "out_of_reach": " ".join(bad), "map_time_s": None if m is None else m.time_s, "best": False})
    return rows


def _write_table(out: Path, rows: list[dict[str, Any]]) -> None:
    import csv
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    from coordplan.atomic import write_atomic

    sink = io.BytesIO()
    pq.write_table(pa.Table.from_pylist([{c: r[c] for c in STUDY_COLUMNS} for r in rows]), sink)
    write_atomic(out / "study.parquet", sink.getvalue())
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=list(STUDY_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: "" if r[c] is None else r[c] for c in STUDY_COLUMNS})
    write_atomic(out / "study.csv", text.getvalue())


def _write_md(out: Path, result: StudyResult, figs: list[Path]) -> None:
    from tabulate import tabulate

    from coordplan.atomic import write_atomic

    def f(v: Any, d: int = 2) -> str:
        return "" if v is None else f"{v:.{d}f}"

    table = [[r["variant"] + (" (given)" if r["given"] else "") + (" **best**" if r["best"] else ""), r["label"],
              f"{r['planned']}/{r['jobs']}", f(r["total_makespan_s"]),
              "" if r["reach_share"] is None else f"{100 * r['reach_share']:.1f} %",
              "" if r["holes_out_of_reach"] is None else str(r["holes_out_of_reach"]), r["out_of_reach"]]
             for r in result.rows]
    md = ["# coordplan study", "", result.verdict, "",
          tabulate(table, headers=["variant", "values", "planned", "total makespan [s]", "reachable",
                                   "holes out of reach", "which"], tablefmt="github"), ""]
    md += [f"![{p.stem}]({p.name})" for p in figs]
    md += ["", "Every job's row: results.csv (summary.md); each variant's workcell: variants/NAME/workcell.toml."]
    write_atomic(out / "study.md", "\n".join(md) + "\n")


__all__ = ["STUDY_COLUMNS", "StudyResult", "run_study"]
