"""COMAU PDL2 export: the drilling job as a program for the NS16's controller.

Target: a COMAU **C5G** controller (PDL2). Why, and what each statement is based on, is in
docs/export.md; the program's header comment repeats the assumptions. Layout:

``PROGRAM name HOLD, PROG_ARM = 1`` / header comments / ``VAR`` (one ``JOINTPOS FOR ARM[1]`` per
target) / ``ROUTINE cp_set_targets`` (the joint values in degrees, ``JNT(...)`` or per-axis
assignments) / ``BEGIN`` (motion settings, then the moves, one comment per segment and one
``-- hole H`` comment per stroke) / ``END name``.

Motion: the program first moves (joint, fine) to the trajectory's start state. Transfers and
home moves follow their planned joint path, subsampled so no joint turns more than
``max_joint_step_deg`` between two targets (the segment ends always kept); their intermediate
targets are fly-by joint moves (``MOVEFLY JOINT ... ADVANCE``, Cartesian fly with ``$FLY_DIST``),
and the target before each stroke, before a wait and at the end is a fine stop. A stroke is two
linear moves (down to the bottom, back up to the approach point) at ``$LIN_SPD`` = the tool feed
in m/s, with a ``DELAY`` for a dwell. Waits of the time plan are ``DELAY``s (or, with
``sync_din``, the strokes wait for a digital input).

``read_pdl2`` parses such a program back (targets in order, with their segment, motion type,
fly-by, linear speed and planned time) for round-trip tests and inspection.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np

from coordplan.export.model import N_JOINTS, NO_VALUE, TIME_EPS_S, ExportError, ExportTrajectory

#: Controller generation the program targets (docs/export.md says why).
CONTROLLER = "C5G"
#: Millimetres per metre: $LIN_SPD is in m/s (CNR-ITIA ROS_COMAU_trajectory.pdl: "$LIN_SPD (in
#: m/s)"; RoboDK's Comau post writes mm/s * 0.001).
MM_PER_M = 1000.0
#: Milliseconds per second: DELAY takes milliseconds (CNR-ITIA ROS_COMAU_trajectory.pdl: DELAY 1000).
MS_PER_S = 1000.0
#: Default largest joint turn between two emitted transfer targets [deg] (assumption: dense enough
#: that the controller's joint interpolation between targets stays near the planned path).
DEFAULT_MAX_JOINT_STEP_DEG = 5.0
#: Default Cartesian fly tolerance of intermediate transfer targets [mm] (assumption: below the
#: 5 mm clearance of the approach point above the sheet, so a rounded corner cannot reach it).
DEFAULT_FLY_DIST_MM = 2.0
#: Default program speed override [%] (PDL2 $PROG_SPD_OVR, 0..100).
DEFAULT_SPEED_OVERRIDE_PCT = 100
#: Decimals of the joint targets [deg]: 5e-7 deg rounding, below the ~1.5e-5 deg resolution of the
#: controller's 32-bit REAL at 360 deg (PDL2 REAL is 4 bytes: CNR-ITIA reads ``linear_vel::4``).
ANGLE_DECIMALS = 6
#: Decimals of the planned times written in comments [s] (the plan's resolution is 1e-9 s).
TIME_DECIMALS = 9
#: Largest joint motion allowed during a wait [rad] (assumption: far below the 1e-3 deg = 1.7e-5
#: rad the export resolves; a wait is written as a DELAY, so the robot must stand still).
STILL_TOL_RAD = 1e-6
#: Name of the routine that sets the joint targets.
TARGET_ROUTINE = "cp_set_targets"
#: Prefix of the JOINTPOS variables (jp0001, jp0002, ...).
TARGET_PREFIX = "jp"
#: Smallest width of the target number in variable names.
TARGET_DIGITS = 4

Assignment = Literal["jnt", "index"]


@dataclass(frozen=True)
class AxisMap:
    """Controller axis angle = sign * coordplan DH angle + offset (per joint).

    Attributes:
        sign: +1 or -1 per joint.
        offset_deg: Offset per joint [deg].
    """

    sign: tuple[int, ...] = (1,) * N_JOINTS
    offset_deg: tuple[float, ...] = (0.0,) * N_JOINTS

    def __post_init__(self) -> None:
        if len(self.sign) != N_JOINTS or any(s not in (1, -1) for s in self.sign):
            raise ExportError("axis_map.sign", tuple(self.sign), f"expected {N_JOINTS} values of +1 or -1")
        off = tuple(float(x) for x in self.offset_deg)
        if len(off) != N_JOINTS or not all(math.isfinite(x) for x in off):
            raise ExportError("axis_map.offset_deg", tuple(self.offset_deg),
                              f"expected {N_JOINTS} finite angles [deg]")
        object.__setattr__(self, "sign", tuple(int(s) for s in self.sign))
        object.__setattr__(self, "offset_deg", off)

    def to_controller_deg(self, q_rad: np.ndarray) -> np.ndarray:
        """coordplan angles [rad] -> controller angles [deg]."""
        return np.array(self.sign) * np.degrees(q_rad) + np.array(self.offset_deg)

    def to_coordplan_rad(self, q_deg: np.ndarray) -> np.ndarray:
        """Controller angles [deg] -> coordplan angles [rad]."""
        return np.radians((np.asarray(q_deg, dtype=float) - np.array(self.offset_deg)) * np.array(self.sign))

    @property
    def is_identity(self) -> bool:
        return self.sign == (1,) * N_JOINTS and self.offset_deg == (0.0,) * N_JOINTS


@dataclass(frozen=True)
class _Target:
    name: str
    q: np.ndarray
    t: float | None
    segment: int
    motion: str  # JOINT or LINEAR
    fly: bool


def subsample(q: np.ndarray, max_step_rad: float) -> list[int]:
    """Indices of the rows of ``q`` (M, 6) to keep: the first, the last, and in between as few as
    possible so that no joint turns more than ``max_step_rad`` between two kept rows (greedy: each
    kept row is the farthest still within the step). Where two consecutive rows are already
    farther apart than the step, both are kept (nothing finer exists)."""
    m = len(q)
    keep = [0]
    i = 1
    while i < m:
        far = float(np.max(np.abs(q[i] - q[keep[-1]]))) > max_step_rad
        if far and i - 1 > keep[-1]:
            keep.append(i - 1)
            continue
        if far:
            keep.append(i)
        i += 1
    if keep[-1] != m - 1:
        keep.append(m - 1)
    return keep


def _ident(name: str) -> str:
    """A PDL2 identifier from free text: letters, digits and underscores, starting with a letter."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", name.strip())
    if not s or not s[0].isalpha():
        s = "p_" + s
    return s


def _num(x: float) -> str:
    """Shortest round-trip decimal with a point and no exponent (a PDL2 REAL literal: 2.0, 0.005)."""
    return np.format_float_positional(float(x), unique=True, trim="0")


def _deg(x: float) -> str:
    return f"{x:.{ANGLE_DECIMALS}f}"


def _time(x: float) -> str:
    return f"{x:.{TIME_DECIMALS}f}"


def to_pdl2(
    traj: ExportTrajectory,
    *,
    max_joint_step_deg: float = DEFAULT_MAX_JOINT_STEP_DEG,
    fly_dist_mm: float | None = DEFAULT_FLY_DIST_MM,
    speed_override_pct: int = DEFAULT_SPEED_OVERRIDE_PCT,
    axis_map: AxisMap | None = None,
    assignment: Assignment = "jnt",
    sync_din: int | None = None,
) -> str:
    """The trajectory as a COMAU PDL2 program (C5G).

    Args:
        traj: The trajectory.
        max_joint_step_deg: Largest joint turn between two emitted transfer/home-move targets [deg].
        fly_dist_mm: Cartesian fly tolerance of intermediate transfer targets [mm]; None: no fly-by,
            every target is a stop (``MOVE JOINT ... WITH $TERM_TYPE = COARSE`` in between).
        speed_override_pct: ``$PROG_SPD_OVR`` [%], 1..100 (joint moves are timed by the controller).
        axis_map: coordplan DH angle -> controller axis angle (default: identity, an assumption).
        assignment: How the targets get their values: ``jnt`` (``JNT(jp, a1, ..., a6)``) or
            ``index`` (``jp[1] := a1`` ...).
        sync_din: When given, every stroke first waits for ``$DIN[sync_din]`` ON (a handshake with
            the fixture) instead of the planned waits being DELAYs.

    Returns:
        The program text (save it as ``NAME.pdl``, NAME the program name in its first line).

    Raises:
        ExportError: a bad option, or a wait during which the robot moves.
    """
    amap = axis_map or AxisMap()
    step = _finite_pos("max_joint_step_deg", max_joint_step_deg)
    if fly_dist_mm is not None:
        fly_dist_mm = _finite_pos("fly_dist_mm", fly_dist_mm)
    ovr = speed_override_pct
    if isinstance(ovr, bool) or not isinstance(ovr, int) or not 1 <= ovr <= 100:
        raise ExportError("speed_override_pct", speed_override_pct, "must be an integer percentage 1..100")
    if assignment not in ("jnt", "index"):
        raise ExportError("assignment", assignment, "must be 'jnt' or 'index'")
    if sync_din is not None and (isinstance(sync_din, bool) or not isinstance(sync_din, int) or sync_din < 1):
        raise ExportError("sync_din", sync_din, "must be a digital input number >= 1")
    max_step = math.radians(step)
    name = _ident(traj.program_name)

    targets: list[_Target] = []
    body: list[str] = []
    # Width of the target numbers: an upper bound on the count (every sample could be a target).
    width = max(TARGET_DIGITS, len(str(len(traj.t) + 2 * len(traj.segments) + 1)))

    def add(q: np.ndarray, t: float | None, seg: int, motion: str, fly: bool, with_coarse: bool = False,
            note: str = "") -> None:
        tname = f"{TARGET_PREFIX}{len(targets) + 1:0{width}d}"
        targets.append(_Target(tname, np.array(q, dtype=float), t, seg, motion, fly))
        if fly:
            stmt = f"MOVEFLY {motion} TO {tname} ADVANCE"
        else:
            stmt = f"MOVE {motion} TO {tname}" + (" WITH $TERM_TYPE = COARSE" if with_coarse else "")
        parts = [f"t = {_time(t)} s" if t is not None else "", note]
        comment = ", ".join(p for p in parts if p)
        body.append(f"  {stmt}" + (f"  -- {comment}" if comment else ""))

    segs = traj.segments
    n_holes = sum(1 for s in segs if s.kind == "stroke")
    body.append("  -- start state")
    add(traj.q[0], float(traj.t[0]), -1, "JOINT", False)
    current = traj.q[0]
    for k, s in enumerate(segs):
        i0 = traj.index_at(s.start_s)
        i1 = traj.index_at(s.end_s)
        prev_end = traj.index_at(segs[k - 1].end_s) if k else 0
        if i0 > prev_end:  # a wait: the robot must hold still
            moved = np.abs(traj.q[prev_end:i0 + 1] - traj.q[prev_end]).max(axis=0)
            j = int(np.argmax(moved))
            if moved[j] > STILL_TOL_RAD:
                raise ExportError(f"wait {float(traj.t[prev_end]):.6f}-{float(traj.t[i0]):.6f} s", NO_VALUE,
                                  f"the robot moves during a wait (J{j + 1} by {moved[j]:.3g} rad)")
            wait = float(traj.t[i0] - traj.t[prev_end])
            if sync_din is None or s.kind != "stroke":
                ms = round(wait * MS_PER_S)
                body.append(f"  -- wait {_time(wait)} s (time plan)")
                if ms > 0:
                    body.append(f"  DELAY {ms}")
        gap = float(np.max(np.abs(traj.q[i0] - current)))
        if gap > STILL_TOL_RAD:
            raise ExportError(f"segments[{k}].start_s", s.start_s,
                              f"the trajectory jumps by {gap:.3g} rad from the previous target")
        span = f"{_time(s.start_s)}-{_time(s.end_s)} s"
        if s.kind == "stroke":
            ib = traj.bottom_index(k)
            dwell = traj.dwell_s(k)
            body.append(f"  -- hole {s.hole_id}: [{k}] stroke {span}, {s.method or 'constant feed'}, "
                        f"{_num(traj.tool_feed_mm_s)} mm/s")
            if s.tcp_start_mm is not None:
                body.append("  --   TCP approach (world) [mm]: "
                            + " ".join(f"{v:.3f}" for v in s.tcp_start_mm))
            if s.tcp_bottom_mm is not None:
                body.append("  --   TCP bottom (world) [mm]: "
                            + " ".join(f"{v:.3f}" for v in s.tcp_bottom_mm))
            if sync_din is not None:
                body.append(f"  WAIT FOR $DIN[{sync_din}] = ON  -- fixture ready for hole {s.hole_id}")
            body.append(f"  $LIN_SPD := {_num(traj.tool_feed_mm_s / MM_PER_M)}  -- tool feed "
                        f"{_num(traj.tool_feed_mm_s)} mm/s in m/s")
            add(traj.q[ib], float(traj.t[ib]), k, "LINEAR", False, note="bottom")
            if dwell > 0:
                ms = round(dwell * MS_PER_S)
                body.append(f"  DELAY {ms}  -- dwell {_time(dwell)} s")
            add(traj.q[i1], float(traj.t[i1]), k, "LINEAR", False, note="back at the approach point")
            current = traj.q[i1]
            continue
        where = f" from hole {s.hole_id}" if (s.kind == "transfer" and s.hole_id) else (
            f" ({s.hole_id})" if s.hole_id else "")
        # The segment end is a fine stop before a stroke, before a wait and at the very end.
        nxt = segs[k + 1] if k + 1 < len(segs) else None
        stop_at_end = nxt is None or nxt.kind == "stroke" or nxt.start_s > s.end_s + TIME_EPS_S
        if s.waypoints_q is not None:
            w = np.vstack([traj.q[i0], s.waypoints_q[1:-1], traj.q[i1]])
            keep = subsample(w, max_step)
            pts: list[tuple[np.ndarray, float | None]] = [(w[j], None) for j in keep[1:-1]]
        else:
            keep = subsample(traj.q[i0:i1 + 1], max_step)
            pts = [(traj.q[i0 + j], float(traj.t[i0 + j])) for j in keep[1:-1]]
        body.append(f"  -- [{k}] {s.kind}{where} {span}, {s.method or 'unknown'}, {len(pts) + 1} targets")
        for q, t in pts:
            add(q, t, k, "JOINT", fly_dist_mm is not None, with_coarse=fly_dist_mm is None)
        add(traj.q[i1], float(traj.t[i1]), k, "JOINT", fly=not stop_at_end and fly_dist_mm is not None,
            with_coarse=not stop_at_end and fly_dist_mm is None,
            note="fine stop" if stop_at_end else "")
        current = traj.q[i1]

    head = _header(traj, name, n_holes, len(targets), step, fly_dist_mm, speed_override_pct, amap, sync_din)
    out = [f"PROGRAM {name} HOLD, PROG_ARM = 1", *head, "", "VAR"]
    out += [f"  {tg.name} : JOINTPOS FOR ARM[1]" for tg in targets]
    out += ["", f"ROUTINE {TARGET_ROUTINE}",
            "  -- joint targets [deg], controller axes (see the axis map above)", "BEGIN"]
    for tg in targets:
        d = amap.to_controller_deg(tg.q)
        if assignment == "jnt":
            out.append(f"  JNT({tg.name}, " + ", ".join(_deg(x) for x in d) + ")")
        else:
            out += [f"  {tg.name}[{j + 1}] := {_deg(x)}" for j, x in enumerate(d)]
    out += [f"END {TARGET_ROUTINE}", "", "BEGIN", "  -- motion settings",
            f"  $PROG_SPD_OVR := {speed_override_pct}", "  $SPD_OPT := SPD_LIN", "  $TERM_TYPE := FINE"]
    if fly_dist_mm is not None:
        out += ["  $FLY_TYPE := FLY_CART", "  $FLY_TRAJ := FLY_PASS", f"  $FLY_DIST := {_num(fly_dist_mm)}"]
    out += [f"  {TARGET_ROUTINE}", *body, f"END {name}"]
    return "\n".join(out) + "\n"


def _finite_pos(field: str, x: float) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ExportError(field, x, "expected a number") from None
    if not math.isfinite(v) or v <= 0:
        raise ExportError(field, v, "must be finite and > 0")
    return v


def _header(traj: ExportTrajectory, name: str, n_holes: int, n_targets: int, step: float,
            fly: float | None, ovr: int, amap: AxisMap, sync_din: int | None) -> list[str]:
    signs = " ".join(f"{s:+d}" for s in amap.sign)
    offs = " ".join(_num(o) for o in amap.offset_deg)
    fly_lines = (["  --   4. FLY-BY: intermediate transfer targets are MOVEFLY JOINT ... ADVANCE with",
                  "  --      $FLY_TYPE = FLY_CART, $FLY_TRAJ = FLY_PASS, "
                  f"$FLY_DIST = {_num(fly)} mm (assumption);",
                  "  --      the target before each stroke, before each wait and at the end is a FINE stop."]
                 if fly is not None else
                 ["  --   4. NO FLY-BY: every transfer target is a stop (COARSE in between, FINE before",
                  "  --      each stroke, before each wait and at the end)."])
    sync_line = (f"  --      Before each stroke the program waits for $DIN[{sync_din}] = ON from the fixture."
                 if sync_din is not None else
                 "  --      Planned waits are DELAYs of the planned length, "
                 "NOT a handshake with the fixture.")
    lines = [
        f"  -- {name}: drilling program written by coordplan {traj.coordplan_version or '(version unknown)'}",
        f"  -- source problem: {traj.source_problem or '(unknown)'}",
        f"  -- {n_holes} holes, {len(traj.segments)} segments, {n_targets} joint targets, planned "
        f"makespan {traj.duration_s:.3f} s",
        f"  -- TARGET CONTROLLER: COMAU {CONTROLLER} (PDL2); save as {name}.pdl, translate and load it",
        "  -- (docs/export.md). Units: joint targets in degrees, $LIN_SPD in m/s, $FLY_DIST in mm, "
        "DELAY in ms.",
        "  -- ASSUMPTIONS - CHECK EACH ONE BEFORE RUNNING THIS ON THE ROBOT:",
        "  --   1. JOINT ANGLES: controller axis = sign * coordplan DH angle + offset, with",
        f"  --      sign = {signs}, offset = {offs} deg. coordplan's DH zeros and",
        "  --      directions (paper Table 1, home 180 0 -90 0 0 0 deg) have NOT been checked against",
        "  --      this controller's calibration: jog to a known pose and compare before running.",
        "  --   2. TOOL: the strokes are LINEAR moves, so $TOOL must be the drill TCP of the plan",
        "  --      (coordplan tool row: a = -120 mm after the flange) or the drill will not move",
        "  --      straight; $UFRAME/$BASE do not change joint targets or straight lines.",
        f"  --   3. TIMING: joint moves are timed by the controller ($PROG_SPD_OVR = {ovr} %), not by",
        "  --      the plan; strokes run at $LIN_SPD = the tool feed.",
        sync_line,
        *fly_lines,
        f"  --   5. Transfers follow the planned joint path subsampled to <= {_num(step)} deg per joint",
        "  --      between targets; the controller interpolates in joint space between them.",
    ]
    return lines


# ----------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class Pdl2Target:
    """One motion target of a PDL2 program read back.

    Attributes:
        name: The JOINTPOS variable.
        q_deg: Its value as written (controller axes) [deg].
        q_rad: The coordplan DH angles (axis map inverted) [rad].
        motion: ``JOINT`` or ``LINEAR``.
        fly: True for MOVEFLY.
        term: ``FINE`` or ``COARSE`` (the termination in force; fly-by moves keep the last one).
        lin_spd_m_s: $LIN_SPD in force [m/s] (None before the first assignment).
        fly_dist_mm: $FLY_DIST in force [mm] (None when never set).
        segment: Segment index (-1: the move to the start state).
        kind: ``start``, ``home-move``, ``transfer`` or ``stroke``.
        hole_id: The segment's hole ("" when none).
        t_s: Planned time from the move's comment [s], None when not written.
    """

    name: str
    q_deg: np.ndarray
    q_rad: np.ndarray
    motion: str
    fly: bool
    term: str
    lin_spd_m_s: float | None
    fly_dist_mm: float | None
    segment: int
    kind: str
    hole_id: str
    t_s: float | None


@dataclass(frozen=True)
class Pdl2Program:
    """A PDL2 program read back.

    Attributes:
        name: Program name (PROGRAM and END).
        targets: Motion targets in execution order.
        holes: Hole ids of the ``-- hole`` comments, in order.
        delays_ms: Every DELAY, in order [ms].
        settings: Predefined variables assigned before the first move (name -> text).
    """

    name: str
    targets: tuple[Pdl2Target, ...]
    holes: tuple[str, ...]
    delays_ms: tuple[int, ...]
    settings: dict[str, str]


_RE_PROGRAM = re.compile(r"^PROGRAM\s+([A-Za-z]\w*)\b(.*)$", re.I)
_RE_VAR = re.compile(r"^([A-Za-z]\w*)\s*:\s*JOINTPOS\s+FOR\s+ARM\s*\[\s*1\s*\]$", re.I)
_RE_JNT = re.compile(r"^JNT\s*\(\s*([A-Za-z]\w*)\s*,(.*)\)$", re.I)
_RE_INDEX = re.compile(r"^([A-Za-z]\w*)\s*\[\s*(\d+)\s*\]\s*:=\s*(\S+)$")
_RE_SYS = re.compile(r"^(\$[A-Za-z_]+)\s*:=\s*(\S+)$")
_RE_MOVE = re.compile(r"^(MOVE|MOVEFLY)\s+(JOINT|LINEAR)\s+TO\s+([A-Za-z]\w*)(\s+ADVANCE)?"
                      r"(?:\s+WITH\s+\$TERM_TYPE\s*=\s*(FINE|COARSE))?$", re.I)
_RE_DELAY = re.compile(r"^DELAY\s+(\d+)$", re.I)
_RE_WAIT = re.compile(r"^WAIT\s+FOR\s+\$DIN\s*\[\s*\d+\s*\]\s*=\s*ON$", re.I)
_RE_HOLE = re.compile(r"^hole\s+(.+?):\s*\[(\d+)\]\s*stroke\b")
_RE_SEG = re.compile(r"^\[(\d+)\]\s*(home-move|transfer)\b")
_RE_T = re.compile(r"\bt = (-?\d+(?:\.\d*)?) s\b")


def _split(line: str) -> tuple[str, str]:
    """(statement, comment) of one line; PDL2 comments run from ``--`` to the end of the line."""
    i = line.find("--")
    if i < 0:
        return line.strip(), ""
    return line[:i].strip(), line[i + 2:].strip()


def read_pdl2(text: str, axis_map: AxisMap | None = None, source: str | None = None) -> Pdl2Program:
    """Parse a program written by ``to_pdl2`` back.

    Checks the structure (PROGRAM, VAR, the target routine, BEGIN, END with the program's name),
    that every moved-to target is declared and has all six axes, and reads the moves in order with
    the settings in force.

    Args:
        text: The program text.
        axis_map: The axis map the program was written with (default identity).
        source: File name for error messages.

    Raises:
        ExportError: naming the line, for anything outside that structure.
    """
    amap = axis_map or AxisMap()
    lines = text.splitlines()

    def err(no: int, what: str, reason: str) -> ExportError:
        return ExportError(f"line {no}", what, reason, source)

    stmts = [(no, *_split(raw)) for no, raw in enumerate(lines, start=1)]
    code = [(no, s, c) for no, s, c in stmts if s]
    if not code:
        raise ExportError("program", NO_VALUE, "empty", source)
    no, first, _ = code[0]
    m = _RE_PROGRAM.match(first)
    if not m:
        raise err(no, first, "expected PROGRAM name")
    name = m.group(1)
    last_no, last, _ = code[-1]
    if last.upper() != f"END {name}".upper():
        raise err(last_no, last, f"expected END {name}")
    declared: dict[str, int] = {}
    values: dict[str, list[float | None]] = {}
    section = "head"
    targets: list[Pdl2Target] = []
    holes: list[str] = []
    delays: list[int] = []
    settings: dict[str, str] = {}
    state: dict[str, str | None] = {"$TERM_TYPE": "FINE", "$LIN_SPD": None, "$FLY_DIST": None}
    seg, kind, hole = -1, "start", ""
    body = [(n, s, c) for n, s, c in stmts[code[0][0]:code[-1][0] - 1]]
    for no, stmt, comment in body:
        up = stmt.upper()
        if not stmt:
            if section == "main" and comment:
                mh = _RE_HOLE.match(comment)
                ms = _RE_SEG.match(comment)
                if mh:
                    hole, seg, kind = mh.group(1), int(mh.group(2)), "stroke"
                    holes.append(hole)
                elif ms:
                    seg, kind = int(ms.group(1)), ms.group(2)
                    rest = comment[ms.end():]
                    mf = re.match(r"\s+from hole (\S+)", rest)
                    hole = mf.group(1) if mf else ""
            continue
        if up == "VAR":
            if section != "head":
                raise err(no, stmt, "VAR must come before the routines and BEGIN")
            section = "var"
            continue
        if up == f"ROUTINE {TARGET_ROUTINE}".upper():
            if section not in ("var", "head"):
                raise err(no, stmt, "routine after BEGIN")
            section = "routine-head"
            continue
        if up == "BEGIN":
            if section == "routine-head":
                section = "routine"
            elif section in ("var", "head", "after-routine"):
                section = "main"
            else:
                raise err(no, stmt, "unexpected BEGIN")
            continue
        if up == f"END {TARGET_ROUTINE}".upper():
            if section != "routine":
                raise err(no, stmt, "END of a routine that did not begin")
            section = "after-routine"
            continue
        if section == "var":
            mv = _RE_VAR.match(stmt)
            if not mv:
                raise err(no, stmt, "expected NAME : JOINTPOS FOR ARM[1]")
            declared[mv.group(1).lower()] = no
            continue
        if section == "routine":
            mj, mi = _RE_JNT.match(stmt), _RE_INDEX.match(stmt)
            if mj:
                var = mj.group(1).lower()
                try:
                    vals = [float(x) for x in mj.group(2).split(",")]
                except ValueError:
                    raise err(no, stmt, "expected six numbers") from None
                if len(vals) != N_JOINTS:
                    raise err(no, stmt, f"expected {N_JOINTS} axis values")
                values[var] = list(vals)
            elif mi:
                var, ax = mi.group(1).lower(), int(mi.group(2))
                if not 1 <= ax <= N_JOINTS:
                    raise err(no, stmt, f"axis must be 1..{N_JOINTS}")
                try:
                    x = float(mi.group(3))
                except ValueError:
                    raise err(no, stmt, "expected a number") from None
                values.setdefault(var, [None] * N_JOINTS)[ax - 1] = x
            else:
                raise err(no, stmt, "expected JNT(...) or NAME[i] := value")
            if var not in declared:
                raise err(no, stmt, f"{var} is not declared in VAR")
            continue
        if section != "main":
            raise err(no, stmt, f"unexpected statement ({section})")
        ssys = _RE_SYS.match(stmt)
        if ssys:
            key, val = ssys.group(1).upper(), ssys.group(2)
            if not targets:
                settings[key] = val
            if key in ("$LIN_SPD", "$FLY_DIST"):
                try:
                    float(val)
                except ValueError:
                    raise err(no, stmt, "expected a number") from None
            state[key] = val
            continue
        mm = _RE_MOVE.match(stmt)
        if mm:
            var = mm.group(3).lower()
            if var not in declared:
                raise err(no, stmt, f"{var} is not declared in VAR")
            given = values.get(var)
            if given is None or any(v is None for v in given):
                raise err(no, stmt, f"{var} has no value for every axis")
            fly = mm.group(1).upper() == "MOVEFLY"
            if fly != bool(mm.group(4)):
                raise err(no, stmt, "MOVEFLY needs ADVANCE (and MOVE takes none)")
            term = (mm.group(5) or state["$TERM_TYPE"] or "FINE").upper()
            q_deg = np.array(given, dtype=float)
            mt = _RE_T.search(comment)
            lin = state["$LIN_SPD"]
            fd = state["$FLY_DIST"]
            targets.append(Pdl2Target(var, q_deg, amap.to_coordplan_rad(q_deg), mm.group(2).upper(), fly,
                                      term,
                                      float(lin) if lin is not None else None,
                                      float(fd) if fd is not None else None,
                                      seg, kind, hole, float(mt.group(1)) if mt else None))
            continue
        if up == TARGET_ROUTINE.upper():
            continue
        md = _RE_DELAY.match(stmt)
        if md:
            delays.append(int(md.group(1)))
            continue
        if _RE_WAIT.match(stmt):
            continue
        raise err(no, stmt, "not a statement coordplan writes")
    if section != "main":
        raise ExportError("program", name, "has no main BEGIN", source)
    if not targets:
        raise ExportError("program", name, "moves to no target", source)
    return Pdl2Program(name, tuple(targets), tuple(holes), tuple(delays), settings)


__all__ = ["AxisMap", "CONTROLLER", "DEFAULT_FLY_DIST_MM", "DEFAULT_MAX_JOINT_STEP_DEG", "Pdl2Program",
           "Pdl2Target", "read_pdl2", "subsample", "to_pdl2"]
