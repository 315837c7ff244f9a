"""The sampled trajectory beside plan.json: ``trajectory.npz`` (format version 2).

Columns t [s], q [rad], qd [rad/s], qdd [rad/s^2] (q, qd, qdd: one row of six per sample), stored
losslessly at the plan's resolution (every number of a plan is rounded to 1e-9 of its unit): each
column as integers in 1e-9 units, second differences along the samples (int32 where they fit,
else int64), in a zip of ``.npy``
members (numpy's ``npz``; members deflated). Smooth motion has small second differences, which
deflate well: the 1000-hole paper plan's 1.9 million samples take about 1/10 of their float64 size.
The zip's member dates are fixed, so the same plan gives the same bytes (byte-identical plans).

Reading it needs numpy only: ``decode_column`` is ``cumsum(cumsum(x)) * 1e-9``, per column.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coordplan.errors import PlanFileError

#: File name of the sampled trajectory, beside plan.json.
TRAJECTORY_FILE = "trajectory.npz"
#: How the columns are stored (plan.json robot.trajectory.encoding).
ENCODING = "integers in 1e-9 units (int32 or int64), second differences, npz (deflate)"
#: Quantum of every stored number [s, rad, rad/s, rad/s^2]: the plan's resolution (pipeline/digits.DIGITS).
QUANTUM = 1e-9
#: Stored units per unit [1/s, 1/rad, ...]: 1e9 exactly (1.0 / QUANTUM is 999999999.9999999).
SCALE = 1e9
#: The columns, their shapes per sample and units (plan.json robot.trajectory.columns).
COLUMNS: dict[str, tuple[int, str]] = {"t": (1, "s"), "q": (6, "rad"), "qd": (6, "rad/s"), "qdd": (6, "rad/s^2")}
#: Columns a trajectory must have; qd and qdd are optional (hand-made plans may lack them).
REQUIRED_COLUMNS = ("t", "q")
#: Deflate level of the members (zlib 1..9; assumption: 3 measured on the 1000-hole paper plan: 6 is 1.1x smaller and 2.5x slower).
DEFLATE_LEVEL = 3
#: Rows encoded at once (assumption: 100 000 rows of 6 keep each temporary under 5 MB).
ENCODE_CHUNK_ROWS = 100_000
#: Member date in the zip (fixed so that the bytes do not depend on the clock).
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _second_differences(x: np.ndarray) -> Iterator[np.ndarray]:
    """Integers in 1e-9 units, second differences along axis 0 (row 0: n0, row 1: n1 - 2 n0), as
    int64 chunks of ENCODE_CHUNK_ROWS rows (the temporaries stay small on long trajectories)."""
    prev = np.zeros((2, *x.shape[1:]), dtype=np.int64)  # n[i-2], n[i-1] (zero before the start)
    for a in range(0, len(x), ENCODE_CHUNK_ROWS):
        n = np.rint(x[a:a + ENCODE_CHUNK_ROWS] * SCALE).astype(np.int64)
        ext = np.concatenate([prev, n])
        yield ext[2:] - 2 * ext[1:-1] + ext[:-2]
        prev = ext[-2:]


def _stored_dtype(x: np.ndarray) -> np.dtype[Any]:
    """The narrowest of int32 and int64 that holds the column's second differences (half the bytes
    to deflate where int32 fits)."""
    i32 = np.iinfo(np.int32)
    fits = len(x) > 0 and all(i32.min <= int(c.min()) and int(c.max()) <= i32.max for c in _second_differences(x))
    return np.dtype(np.int32 if fits else np.int64)


def encode_column(x: np.ndarray) -> np.ndarray:
    """Integers in 1e-9 units, second differences along axis 0 (row 0: n0, row 1: n1 - 2 n0), in
    the narrowest of int32 and int64 that holds them."""
    x = np.asarray(x, dtype=float)
    out = np.empty(x.shape, dtype=_stored_dtype(x))
    for a, chunk in zip(range(0, len(x), ENCODE_CHUNK_ROWS), _second_differences(x), strict=True):
        out[a:a + len(chunk)] = chunk
    return out


def decode_column(e: np.ndarray) -> np.ndarray:
    """The inverse of ``encode_column`` (exact in int64, then scaled to float: divided by 1e9, as
    ``np.round(x, 9)`` divides, so a value the planner rounded reads back as the same double;
    multiplied by 1e-9 it can be one unit in the last place off, 25.029427139000003 for
    25.029427139)."""
    e = np.asarray(e).astype(np.int64)
    np.cumsum(e, axis=0, out=e)
    np.cumsum(e, axis=0, out=e)
    return e / SCALE


def _write_member(zf: zipfile.ZipFile, name: str, x: np.ndarray) -> None:
    """``x`` encoded (``encode_column``) as the ``.npy`` member ``name``, streamed into the zip a
    chunk at a time: the same bytes as writing the whole encoded array, without holding it (on
    the 1000-hole paper plan, whole arrays and their npy copies added ~400 MB to the peak)."""
    dtype = _stored_dtype(x)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": np.lib.format.dtype_to_descr(dtype),
                                                  "fortran_order": False, "shape": x.shape})
    info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info._compresslevel = DEFLATE_LEVEL  # type: ignore[attr-defined]  # what ZipFile.writestr sets
    info.file_size = header.tell() + x.size * dtype.itemsize
    with zf.open(info, mode="w") as dest:
        dest.write(header.getvalue())
        for chunk in _second_differences(x):
            dest.write(np.ascontiguousarray(chunk.astype(dtype)).data)


def trajectory_bytes(columns: dict[str, np.ndarray]) -> bytes:
    """The npz file's bytes for ``columns`` (t, q and, when present, qd, qdd)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=DEFLATE_LEVEL) as zf:
        for name in (k for k in COLUMNS if k in columns):
            _write_member(zf, name, np.asarray(columns[name], dtype=float))
    return buf.getvalue()


@dataclass(frozen=True)
class TrajectoryFile:
    """What plan.json says of its trajectory file, and the file's bytes."""

    reference: dict[str, Any]
    data: bytes


def pack_trajectory(columns: dict[str, Any]) -> TrajectoryFile:
    """The trajectory file for ``columns`` and plan.json's reference to it (file, samples, sha256)."""
    arrays = {k: np.asarray(v, dtype=float) for k, v in columns.items() if k in COLUMNS}
    data = trajectory_bytes(arrays)
    t = arrays["t"]
    ref = {"file": TRAJECTORY_FILE, "samples": int(len(t)), "encoding": ENCODING,
           "columns": {k: COLUMNS[k][1] for k in COLUMNS if k in arrays},
           "start_s": float(t[0]) + 0.0, "end_s": float(t[-1]) + 0.0, "sha256": hashlib.sha256(data).hexdigest()}
    return TrajectoryFile(ref, data)


def read_trajectory(plan_path: Path, ref: dict[str, Any]) -> dict[str, np.ndarray]:
    """The columns of the trajectory file that plan.json's ``robot.trajectory`` names.

    Raises:
        PlanFileError: the file is missing, does not match its sha256, or a column has the wrong shape.
    """
    where = "robot.trajectory.file"
    name = ref.get("file")
    if not isinstance(name, str) or Path(name).name != name:
        raise PlanFileError(f"{plan_path}: {where}: must name a file beside plan.json, got {name!r}")
    path = Path(plan_path).with_name(name)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise PlanFileError(f"{plan_path}: {where}: cannot read {path}: {exc.strerror or exc}") from None
    digest = hashlib.sha256(data).hexdigest()
    if ref.get("sha256") != digest:
        raise PlanFileError(f"{plan_path}: {where}: {path.name} does not match robot.trajectory.sha256 "
                            f"(edited, truncated or from another plan?)")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if not hasattr(z, "files"):  # a bare .npy, not the npz of columns
                raise ValueError("not a zip of columns")
            members = {k: z[k] for k in COLUMNS if k in z.files}
    except (OSError, ValueError, TypeError, EOFError, zipfile.BadZipFile, zlib.error, KeyError) as exc:
        raise PlanFileError(f"{plan_path}: {where}: {path.name} is not a trajectory file: {exc}") from None
    odd = [k for k, m in members.items() if m.dtype not in (np.int32, np.int64)]
    if odd:
        raise PlanFileError(f"{plan_path}: {where}: {path.name} column {odd[0]} holds {members[odd[0]].dtype}, not the "
                            f"integer second differences of {ENCODING!r}")
    cols = {k: decode_column(m) for k, m in members.items()}
    missing = [k for k in REQUIRED_COLUMNS if k not in cols]
    if missing:
        raise PlanFileError(f"{plan_path}: {where}: {path.name} has no column {missing[0]}")
    n = int(ref.get("samples", -1))
    for k, a in cols.items():
        width = COLUMNS[k][0]
        if (a.ndim != 1 if width == 1 else a.shape[1:] != (width,)) or len(a) != n:
            raise PlanFileError(f"{plan_path}: {where}: column {k} has shape {a.shape}, expected {n} samples"
                                + ("" if width == 1 else f" of {width}"))
    return cols


__all__ = ["COLUMNS", "ENCODING", "QUANTUM", "SCALE", "TRAJECTORY_FILE", "TrajectoryFile", "decode_column",
           "encode_column", "pack_trajectory", "read_trajectory", "trajectory_bytes"]
