"""Writing and reading plan files: plan.json, trajectory.npz, timings.json (trajectory.csv on
request), diagnostics.json.

Everything is written to a temporary name in the output folder and renamed at the end, so a
failed run never leaves a half-written file. plan.json holds no wall-clock times (they go to
timings.json), so the same problem, mode and seed give a byte-identical plan.json and
trajectory.npz. In memory a plan is the typed model (coordplan.planfile.model.PlanFile): make_plan
builds it, ``load_plan`` reads it, ``write_plan`` writes it; its ``robot.trajectory`` holds the
samples as numpy arrays ``t``, ``q``, ``qd``, ``qdd``; on disk plan.json names the file that
holds them (planfile/trajectory_file.py). A plan.json with the samples inline (lists ``t``, ``q``)
is read as well (hand-made or hand-edited plans).
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from coordplan.atomic import temporary_beside, write_atomic
from coordplan.errors import PlanFileError
from coordplan.planfile.model import PlanFile, TrajectoryRef, first_error, plain_numbers
from coordplan.planfile.trajectory_file import (
    COLUMNS,
    TRAJECTORY_FILE,
    TrajectoryFile,
    pack_trajectory,
    read_trajectory,
)

SCHEMA_PATH = Path(__file__).with_name("plan.schema.json")
#: Keys holding wall-clock measurements: kept out of plan.json (they differ run to run).
TIMING_KEYS = frozenset({"build_time_s", "seed_time_s", "solve_time_s", "learning_time_s", "timings_s",
                         "stage_times_s", "toppra_time_s", "ruckig_time_s", "feed_check_time_s",
                         "sequencing_time_s", "schedule_time_s", "search_time_s"})


def _is_timing(key: str) -> bool:
    return key in TIMING_KEYS


def split_timings(obj: Any, path: str = "") -> tuple[Any, dict[str, Any]]:
    """(obj without wall-clock keys, {dotted path: value} of those keys); a PlanFile is taken as its dict."""
    if isinstance(obj, PlanFile):
        obj = obj.to_dict()
    timings: dict[str, Any] = {}
    # (a leaf is copied without a call of its own, nor its path: issue 27, scale_1000's plan took
    # 0.7 s here, one call per number)
    if isinstance(obj, dict):
        clean = {}
        for k, v in obj.items():
            if _is_timing(k):
                timings[f"{path}.{k}" if path else k] = v
            elif isinstance(v, _NESTED):
                clean[k], sub = split_timings(v, f"{path}.{k}" if path else k)
                timings.update(sub)
            else:
                clean[k] = v
        return clean, timings
    if isinstance(obj, list):
        out = []
        for i, v in enumerate(obj):
            if isinstance(v, _NESTED):
                c, sub = split_timings(v, f"{path}[{i}]")
                out.append(c)
                timings.update(sub)
            else:
                out.append(v)
        return out, timings
    return obj, timings


#: What :func:`split_timings` looks into.
_NESTED = (dict, list, PlanFile)


def finite_or_null(obj: Any) -> Any:
    """The same structure with every NaN or infinite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        return finite_or_null(obj.tolist())
    if isinstance(obj, dict):
        return {k: finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_null(v) for v in obj]
    return obj


def dumps(obj: Any) -> str:
    """Canonical JSON (sorted keys, fixed separators, NaN as null) for byte-identical files."""
    try:  # (most plans have neither NaN nor arrays: the walk of finite_or_null is then not needed, issue 27)
        return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"
    except (ValueError, TypeError):
        return json.dumps(finite_or_null(obj), sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def trajectory_csv(plan: PlanFile) -> str:
    """t, q1..q6 [s, rad], one row per sample (qd, qdd too with ``coordplan export --format csv``)."""
    tr = plan.samples()
    t, q = tr["t"], tr["q"].reshape(len(tr["t"]), 6)
    buf = io.StringIO()
    buf.write("t_s,q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad\n")
    np.savetxt(buf, np.column_stack([t, q]), fmt="%.9f", delimiter=",")
    return buf.getvalue()


def plan_json(plan: PlanFile, packed: TrajectoryFile | None = None) -> tuple[dict[str, Any], bytes | None]:
    """(plan.json's content, trajectory.npz's bytes): the samples go to the file beside plan.json
    and plan.json names it; a plan whose trajectory is already a reference keeps it. ``packed``:
    the plan's samples already packed (``PlanBundle.packed``)."""
    content = plan.file_dict()
    tr = plan.robot.trajectory
    if isinstance(tr, TrajectoryRef):
        content["robot"]["trajectory"] = tr.model_dump(mode="json", exclude_unset=True)
        return content, None
    if packed is None:
        packed = pack_trajectory(plan.samples())
    content["robot"]["trajectory"] = packed.reference
    return content, packed.data


def write_plan(out_dir: Path, plan: PlanFile, extra_timings: dict[str, Any] | None = None,
               csv: bool = False, packed: TrajectoryFile | None = None) -> list[Path]:
    """Write plan.json, trajectory.npz and timings.json (and trajectory.csv with ``csv``) into
    ``out_dir``, atomically: all files appear together or none does. Without ``csv`` an earlier
    run's trajectory.csv there is removed (it would not match the new plan). ``packed``: the
    plan's samples already packed (``PlanBundle.packed``; None: packed here)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    content, data = plan_json(plan, packed)
    clean, timings = split_timings(content)
    timings.update(extra_timings or {})
    files: dict[str, str | bytes] = {"plan.json": dumps(clean),
                                     "timings.json": json.dumps(timings, indent=1, sort_keys=True) + "\n"}
    if data is not None:
        files[TRAJECTORY_FILE] = data
    if csv:
        files["trajectory.csv"] = trajectory_csv(plan)
    # Every file to a temporary first, then all renamed: none appears before all are written.
    tmps = [(temporary_beside(out_dir / name, content), out_dir / name) for name, content in files.items()]
    for tmp, final in tmps:
        os.replace(tmp, final)
    stale = out_dir / "trajectory.csv"
    if not csv and stale.exists():  # an earlier run's samples would contradict this plan
        stale.unlink()
    return [final for _, final in tmps]


def write_diagnostics(out_dir: Path, diag: dict[str, Any]) -> Path:
    """Write diagnostics.json (a failed run's evidence) atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / "diagnostics.json"
    return write_atomic(final, json.dumps(diag, indent=1, sort_keys=True, default=_jsonable) + "\n")


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


def load_plan(path: Path) -> PlanFile:
    """Read a plan file into the typed model (the samples as numpy arrays), schema-checked.

    Raises:
        PlanFileError: missing, truncated, not JSON, or not in the documented format (naming the field).
    """
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise PlanFileError(f"{path}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"{path}: cannot be read: {exc}") from None
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{path}: not valid JSON (truncated or edited?): {exc.msg} at line {exc.lineno}, "
                            f"column {exc.colno}") from None
    except (RecursionError, ValueError) as exc:  # nesting or an integer beyond the parser's limits
        raise PlanFileError(f"{path}: not a plan file: {type(exc).__name__}: {str(exc)[:80]}") from None
    plan = upgrade(plan)
    tr = plan.get("robot", {}).get("trajectory") if isinstance(plan, dict) and isinstance(plan.get("robot"), dict) else None
    if isinstance(tr, dict) and "file" in tr:
        # The reference first (the samples' file is read by it), then the plan once, with the samples.
        try:
            TrajectoryRef.model_validate(tr)
        except ValidationError as exc:
            raise PlanFileError(f"{path}: robot.trajectory.{first_error(exc)}") from None
        arrays = read_trajectory(Path(path), tr)
        _check_samples(arrays, str(path))
    else:
        inline = inline_samples(plan, str(path))  # checked whole, then the plan once with the arrays
        if inline is None:
            return as_model(plan, str(path))  # no robot block or trajectory: the model names it
        arrays = inline
    plan["robot"]["trajectory"] = arrays
    return as_model(plan, str(path))


def as_model(plan: Any, source: str = "plan") -> PlanFile:
    """A plan dict (plan.json's shape, the samples as arrays or lists) as the typed model.

    Raises:
        PlanFileError: naming the first field that does not fit.
    """
    if isinstance(plan, PlanFile):
        return plan
    try:
        return PlanFile.model_validate(plan)
    except ValidationError as exc:
        raise PlanFileError(f"{source}: {first_error(exc)}") from None


#: Keys renamed between plan format versions: {old version: [(block, old key, new key)]}.
RENAMED_KEYS: dict[int, list[tuple[str, str, str]]] = {
    2: [("process", "tool_v_mm_s", "tool_feed_mm_s")],  # format 3: one name for the tool feed (issue 18)
    3: [],  # format 4: each segment may hold its motion law (segments[k].motion); nothing renamed
}


def upgrade(plan: Any) -> Any:
    """A plan file of an older format version read as the current one (keys renamed, nothing else).

    Format 2 differs from 3 only in the name of the tool feed (``process.tool_v_mm_s``), 3 from 4
    only in the segments' optional motion laws (a format-3 file has none: its exports resample the
    stored samples); anything that is not such a file is returned unchanged for the schema check to
    name.
    """
    from coordplan.planfile.model import FORMAT_VERSION

    if not isinstance(plan, dict) or plan.get("format_version") not in RENAMED_KEYS:
        return plan
    for block, old, new in RENAMED_KEYS[plan["format_version"]]:
        b = plan.get(block)
        if isinstance(b, dict) and old in b and new not in b:
            b[new] = b.pop(old)
    plan["format_version"] = FORMAT_VERSION
    return plan


def _check_samples(tr: dict[str, np.ndarray], source: str) -> None:
    if not all(np.all(np.isfinite(a)) for a in tr.values()):
        raise PlanFileError(f"{source}: robot.trajectory: not finite")


#: Trajectory rows the model checks as numbers (the rest are shape-checked with numpy: fast).
SCHEMA_SAMPLE_ROWS = 3


def check_schema(plan: Any, source: str = "plan") -> None:
    """Raise PlanFileError naming the first field that does not fit the typed model (PlanFile,
    coordplan/planfile/model.py, from which plan.schema.json is generated).

    Inline trajectory arrays (hand-made plans, or a plan in memory) are model-checked on their first
    rows and shape-checked whole.
    """
    probe = plan
    arrays = inline_samples(plan, source)
    if arrays is not None:
        tr = plan["robot"]["trajectory"]
        head = {k: v[:SCHEMA_SAMPLE_ROWS].tolist() for k, v in arrays.items()}
        probe = {**plan, "robot": {**plan["robot"], "trajectory": {**tr, **head}}}
    try:
        PlanFile.model_validate(probe)
    except ValidationError as exc:
        raise PlanFileError(f"{source}: {first_error(exc)}") from None


def inline_samples(plan: Any, source: str = "plan") -> dict[str, np.ndarray] | None:
    """A plan's inline samples (lists t, q and optionally qd, qdd) as float arrays, checked whole:
    numbers (a string such as "0.5" is refused, though numpy would convert it), one time and one
    row of 6 per sample, at least 2, finite, no other keys. None when the plan has no inline
    trajectory (a file reference, or no robot block: the model then names what is missing).

    Raises:
        PlanFileError: naming the column and what is wrong with it.
    """
    try:
        tr = plan["robot"]["trajectory"]
        if "file" in tr:
            return None
        t, q = tr["t"], tr["q"]
    except (KeyError, TypeError, AttributeError):
        return None
    where = f"{source}: robot.trajectory"
    odd = [k for k in tr if k not in COLUMNS]
    if odd:
        raise PlanFileError(f"{where}.{odd[0]}: not a column (t, q, qd, qdd)")
    try:
        if not (plain_numbers(t) and plain_numbers(q)):
            raise TypeError("not numbers")
        tq = np.asarray(t, dtype=float)
        qq = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise PlanFileError(f"{where}: t and q must be numbers, q rows of 6") from None
    if tq.ndim != 1 or qq.ndim != 2 or qq.shape[1:] != (6,) or len(tq) != len(qq) or len(tq) < 2:
        raise PlanFileError(f"{where}: t must be a list of numbers and q one row of 6 angles per sample, at least "
                            f"2 (got {len(t)} times and {len(q)} rows)")
    arrays = {"t": tq, "q": qq}
    for k in ("qd", "qdd"):
        if k in tr:
            try:
                if not plain_numbers(tr[k]):
                    raise TypeError("not numbers")
                arrays[k] = np.asarray(tr[k], dtype=float)
            except (TypeError, ValueError):
                raise PlanFileError(f"{where}.{k}: must be rows of 6 numbers") from None
            if arrays[k].shape != qq.shape:
                raise PlanFileError(f"{where}.{k}: one row of 6 per sample expected (got shape {arrays[k].shape} "
                                    f"for {len(tq)} samples)")
    if not all(np.all(np.isfinite(a)) for a in arrays.values()):
        raise PlanFileError(f"{where}: not finite")
    return arrays
