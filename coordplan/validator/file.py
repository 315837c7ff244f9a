"""Rules of the file itself: rigid tool and base transforms, the hole lists (every hole of the table
drilled once), the segment table (in order, no overlap, still in the waits, strokes at their
holes' drill times)."""

from __future__ import annotations

import numpy as np

from coordplan.planfile.model import PlanFile, RobotInfo, SegmentKind
from coordplan.validator.common import ANGLE_SLACK_RAD, TIME_SLACK_S
from coordplan.violation import Violation


def check_segments(plan: PlanFile, makespan: float, t: np.ndarray, Q: np.ndarray) -> list[Violation]:
    """The segment table: in order from the first sample to the makespan, every segment of some
    duration, never overlapping, the robot standing still in the waits between them (the exports
    turn a gap into a wait), and each stroke segment at its hole's drill times."""
    out: list[Violation] = []
    segs = plan.segments
    if not segs:
        return [Violation(None, "segments", "missing or empty: the table of home moves, transfers and strokes that "
                          "the exports build their controller programs from")]
    if abs(segs[0].start_s - float(t[0])) > TIME_SLACK_S:
        out.append(Violation(segs[0].start_s, f"segments[0] ({segs[0].kind.value})", f"starts at {segs[0].start_s:.6f} "
                             f"s, not at the first sample {float(t[0]):.6f} s"))
    prev = float(t[0])
    for k, sg in enumerate(segs):
        a, b = sg.start_s, sg.end_s
        if a < prev - TIME_SLACK_S or b < a + TIME_SLACK_S:
            out.append(Violation(a, f"segments[{k}] ({sg.kind.value})", f"runs {a:.6f}-{b:.6f} s, overlapping the one "
                                 f"before (ends {prev:.6f} s), backwards or of no duration"))
        elif a > prev + TIME_SLACK_S:  # a wait: the robot stands still from the end before to this start
            i0 = int(np.searchsorted(t, prev - TIME_SLACK_S, side="left"))
            i1 = int(np.searchsorted(t, a + TIME_SLACK_S, side="right"))
            moved = float(np.abs(Q[i0:i1] - Q[i0]).max()) if i1 > i0 else 0.0
            if moved > ANGLE_SLACK_RAD:
                out.append(Violation(prev, f"segments[{k}] ({sg.kind.value})", f"the robot moves {moved:.6f} rad in the "
                                     f"wait from {prev:.6f} to {a:.6f} s, which no segment covers"))
        prev = max(prev, b)
    if abs(prev - makespan) > TIME_SLACK_S:
        out.append(Violation(prev, "segments", f"end at {prev:.6f} s, not at the makespan {makespan:.6f} s"))
    drill = {h.id: (h.drill_start_s, h.drill_end_s) for h in plan.holes}
    strokes = [sg for sg in segs if sg.kind is SegmentKind.STROKE]
    for sg in strokes:
        d = drill.get(sg.hole)
        if d is None or abs(d[0] - sg.start_s) > TIME_SLACK_S or abs(d[1] - sg.end_s) > TIME_SLACK_S:
            out.append(Violation(sg.start_s, f"stroke segment of hole {sg.hole}",
                                 f"runs {sg.start_s:.6f}-{sg.end_s:.6f} s, not at the hole's drill times {d}"))
    stroked = [sg.hole for sg in strokes]
    if len(strokes) != len(drill) or set(stroked) != set(drill):
        twice = sorted({h for h in stroked if stroked.count(h) > 1})
        none = sorted(set(drill) - set(stroked))
        out.append(Violation(None, "segments", f"{len(strokes)} stroke segments for {len(drill)} holes"
                             + (f"; twice: {', '.join(twice)}" if twice else "")
                             + (f"; none for: {', '.join(none)}" if none else "")))
    return out


#: Slack on a rotation's orthonormality, |R^T R - I| and |det R - 1| [-] (the file's 1e-9 digits
#: give ~1e-9; assumption: 1e-6 refuses a tool turned or stretched by a hand edit, never round-off).
ROTATION_SLACK = 1e-6


def rigid_error(m: object) -> float:
    """How far a 4 x 4 matrix is from a rigid transform: the largest of |R^T R - I|, |det R - 1| and
    its last row's distance from (0, 0, 0, 1) [-]."""
    T = np.asarray(m, dtype=float)
    R = T[:3, :3]
    return max(float(np.abs(R.T @ R - np.eye(3)).max()), abs(float(np.linalg.det(R)) - 1.0),
               float(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max()))


def check_rigid(robot: RobotInfo) -> list[Violation]:
    """The tool and the base placement are rigid transforms: orthonormal rotation, det +1, the last
    row (0, 0, 0, 1). A stretched or sheared matrix would move the drill axis without the axis
    check seeing it."""
    out = []
    for name, m in (("robot.tool", robot.tool), ("robot.base_in_world", robot.base_in_world)):
        err = rigid_error(m)
        if err > ROTATION_SLACK:
            out.append(Violation(None, name, f"is not a rigid transform (its rotation is off orthonormal by {err:.2e}; "
                                 f"tolerance {ROTATION_SLACK:g})"))
    return out


def check_hole_lists(plan: PlanFile) -> list[Violation]:
    """Every hole of the problem's table is drilled once, the count agrees, and each support holds
    drilled holes only."""
    out = []
    drilled = [h.id for h in plan.holes]
    seen: set[str] = set()
    for hid in drilled:
        if hid in seen:
            out.append(Violation(None, f"hole {hid}", "is drilled twice (listed twice in holes)"))
        seen.add(hid)
    table = [r.id for r in plan.problem.hole_table or []]
    for hid in table:
        if hid not in seen:
            out.append(Violation(None, f"hole {hid}", "is in the problem's hole table but never drilled"))
    if plan.problem.holes is not None and plan.problem.holes != len(drilled):
        out.append(Violation(None, "problem.holes", f"says {plan.problem.holes} holes; the plan drills {len(drilled)}"))
    for s in plan.supports:
        for hid in s.holes:
            if hid not in seen:
                out.append(Violation(s.engaged_s, f"support {s.index + 1}", f"holds hole {hid}, which the plan does "
                                     "not drill"))
    return out
