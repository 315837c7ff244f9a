"""Drilling rules: each hole's stroke on the hole's axis, along the normal (the hole table's or the
sheet's surface), to the drill depth, from and back to the approach point, at the tool feed."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from coordplan.planfile.model import PlanFile
from coordplan.validator.chain import tool_frames, tool_positions
from coordplan.validator.common import LENGTH_SLACK_MM, TIME_SLACK_S, require
from coordplan.validator.file import rigid_error
from coordplan.validator.surface import surface_height, surface_normal
from coordplan.violation import Violation

#: Shortest sample interval used for chord speeds [s]: joints are written to 1e-9 rad, so over
#: shorter intervals the chord speed is round-off (1e-9 rad x 1 m / 1e-6 s = 1 mm/s).
MIN_CHORD_DT_S = 1e-3


#: A TCP position's error from the joints' rounding to 1e-9 rad, at two ends of a chord [mm]
#: (assumption: 6 joints x 5e-10 rad x 2 m levers, twice): the stroke-feed rule uses the chords
#: over which this is at most half the feed tolerance.
FEED_CHORD_ROUNDING_MM = 1.2e-5


#: Chords this close to a declared ramp are not held to the feed [s] (assumption; measured: a 0.8 ms
#: plan of mrroc_m3 had chords beside its bottom ramps' windows at 4.72-4.78 mm/s for a 5 mm/s
#: feed; with this pad it is valid). The bottom's window is also widened to the samples either
#: side of the deepest one, which can be most of a period from the true turn (check_strokes).
RAMP_PAD_S = 1e-3


#: How far the validator's two kinematics (Pinocchio, numpy DH frames) may disagree on the tool's
#: position [mm] and axis [rad] beyond what the base's and tool's own departure from a rigid
#: transform explains (assumption: round-off of 2 m levers in double precision is ~1e-12; a wrong
#: frame is millimetres off). Pinocchio's joints turn the base's rotation as if it were orthonormal,
#: the numpy frames as written, so a base off orthonormal by e (check_rigid allows 1e-6) moves the
#: two apart by about e times the arm's reach: that much more is allowed (:func:`_kinematics_allowance`).
KINEMATICS_AGREE_MM = 1e-6
KINEMATICS_AGREE_RAD = 1e-9


#: Samples this close to the stroke's deepest are at its bottom (a dwell's) [mm] (assumption: far
#: above the TCP's round-off from 1e-9 rad joints, ~1e-6 mm; the feed covers it in 20 us at 5 mm/s,
#: a small share of a sample period).
BOTTOM_DEPTH_SLACK_MM = 1e-4


#: How far the plan's holes[].normal may be from unit length [-] (assumption: the planner writes
#: them to 1e-9; far above that round-off, far below any tilt the axis tolerance allows).
UNIT_NORMAL_TOL = 1e-6


#: The feed tolerance of a plan whose process block gives none [-].
DEFAULT_FEED_TOLERANCE = 0.01


def _kinematics_allowance(plan: PlanFile) -> tuple[float, float]:
    """How far the two kinematics may put the tool apart in this plan [mm] and [rad]: the round-off
    allowance plus twice the base's and tool's departure from a rigid transform times the chain's
    reach (the DH rows' |a| + |d| and the tool's offset) [mm]."""
    robot = plan.robot
    reach = sum(abs(r.a_mm) + abs(r.d_mm) for r in robot.dh) + float(np.linalg.norm(np.asarray(robot.tool)[:3, 3]))
    e = 2.0 * (rigid_error(robot.base_in_world) + rigid_error(robot.tool))
    return KINEMATICS_AGREE_MM + e * reach, KINEMATICS_AGREE_RAD + e


def stroke_samples(t: np.ndarray, t0: float, t1: float, in_order: bool) -> np.ndarray:
    """Indices of the samples at times [t0, t1] widened by TIME_SLACK_S each side: by bisection
    where ``in_order`` (the finite times ``t`` never decrease), else by testing every sample."""
    if in_order:
        return np.arange(np.searchsorted(t, t0 - TIME_SLACK_S, side="left"),
                         np.searchsorted(t, t1 + TIME_SLACK_S, side="right"))
    return np.where((t >= t0 - TIME_SLACK_S) & (t <= t1 + TIME_SLACK_S))[0]


def check_strokes(plan: PlanFile, t: np.ndarray, Q: np.ndarray, model: pin.Model, fid: int) -> list[Violation]:
    out = []
    allow_p, allow_a = _kinematics_allowance(plan)
    apart: tuple[float, float, float, str] | None = None  # the worst (excess, mm, rad, hole) of the two kinematics
    proc = plan.process
    sheet = require(plan.sheet, "sheet")
    tol_p, tol_a, v = proc.position_tolerance_mm, proc.axis_tolerance_rad, proc.tool_feed_mm_s
    ftol = DEFAULT_FEED_TOLERANCE if proc.feed_tolerance is None else proc.feed_tolerance
    depth, clearance = proc.drill_depth_mm, proc.clearance_mm
    prev_end = -math.inf
    table = {r.id: r for r in plan.problem.hole_table or []}
    # A stroke's samples by bisection where the times are in order (the sample check says when
    # they are not, and then every sample is tested): a scan of the whole trajectory per hole was
    # 1.3 s of a 1000-hole plan's validation.
    in_order = bool(np.all(t[1:] >= t[:-1]))
    for h in plan.holes:
        hid = h.id
        t0, t1 = h.drill_start_s, h.drill_end_s
        if not t0 < t1:
            out.append(Violation(t0, f"hole {hid}", "drill_end_s is not after drill_start_s"))
            continue
        if t0 < prev_end - TIME_SLACK_S:
            out.append(Violation(t0, f"hole {hid}", "drilled while the previous hole is still being drilled"))
        prev_end = t1
        m = stroke_samples(t, t0, t1, in_order)
        if len(m) < 3:
            out.append(Violation(t0, f"hole {hid}", "no trajectory samples during its stroke"))
            continue
        # Every sample's tool frame by the numpy DH frames (issue 27: Pinocchio one sample at a
        # time was 2.3 s of scale_1000's validation), Pinocchio's at the stroke's first, middle
        # and last samples, which must agree.
        P, Z = tool_frames(plan.robot, Q[m])
        probe = [0, len(m) // 2, len(m) - 1]
        Pp, Zp = tool_positions(model, fid, Q[m[probe]])
        off_p = float(np.linalg.norm(Pp - P[probe], axis=1).max())
        off_a = float(np.linalg.norm(Zp - Z[probe], axis=1).max())
        excess = max(off_p / allow_p, off_a / allow_a)
        if excess > 1.0 and (apart is None or excess > apart[0]):
            apart = (excess, off_p, off_a, hid)
        pos = np.asarray(h.position)
        # The hole and its normal from the problem (the hole table as given, else the sheet's own
        # surface in the file), never the planner's copy in holes[].
        row = table.get(hid)
        if table and row is None:
            out.append(Violation(None, f"hole {hid}", "is not in the problem's hole table"))
        if row is not None and math.hypot(pos[0] - row.x_mm, pos[1] - row.y_mm) > LENGTH_SLACK_MM:
            out.append(Violation(None, f"hole {hid}", f"drilled at ({pos[0]:.3f}, {pos[1]:.3f}) mm, not at the hole "
                                 f"table's ({row.x_mm:.3f}, {row.y_mm:.3f}) mm"))
        if row is not None and row.z_mm is not None and abs(pos[2] - row.z_mm) > LENGTH_SLACK_MM:
            out.append(Violation(None, f"hole {hid}", f"drilled at z {pos[2]:.3f} mm, not at the hole table's "
                                 f"{row.z_mm:.3f} mm"))
        if row is not None and row.normal is not None:
            n = np.asarray(row.normal)
            n = n / np.linalg.norm(n)
            normal_from = "hole table's normal"
        else:
            n = surface_normal(sheet, float(pos[0]), float(pos[1]))
            normal_from = "sheet normal"
        z_s = float(surface_height(sheet, pos[0], pos[1]))
        if not math.isfinite(z_s) or not np.all(np.isfinite(n)):
            out.append(Violation(None, f"hole {hid}", "lies off the sheet's surface mesh"))
            continue
        # The planner's copy of the normal is what readers of the file (the 3D view, an export)
        # draw and drill along: it must be the normal checked here.
        copy_n = np.asarray(h.normal, dtype=float)
        copy_len = float(np.linalg.norm(copy_n))
        if abs(copy_len - 1.0) > UNIT_NORMAL_TOL:
            out.append(Violation(None, f"hole {hid}", f"holes[].normal has length {copy_len:.6f}, not a unit vector"))
        elif (copy_ang := math.acos(float(np.clip(copy_n @ n / copy_len, -1.0, 1.0)))) > tol_a:
            out.append(Violation(None, f"hole {hid}", f"holes[].normal is {math.degrees(copy_ang):.3f} deg off the "
                                 f"{normal_from} (tolerance {math.degrees(tol_a):.3f} deg)"))
        if abs(z_s - pos[2]) > tol_p:
            out.append(Violation(None, f"hole {hid}", f"lies {pos[2] - z_s:+.3f} mm off the sheet's surface "
                                 f"(tolerance {tol_p:g} mm)"))
        rel = P - pos
        along = rel @ n
        lateral = np.linalg.norm(rel - along[:, None] * n[None, :], axis=1)
        if lateral.max() > tol_p:
            i = int(np.argmax(lateral))
            out.append(Violation(float(t[m[i]]), f"hole {hid}", f"TCP {lateral.max():.4f} mm off the hole's axis "
                                 f"(tolerance {tol_p:g} mm)"))
        ang = np.arccos(np.clip(-(Z @ n), -1.0, 1.0))
        if ang.max() > tol_a:
            i = int(np.argmax(ang))
            out.append(Violation(float(t[m[i]]), f"hole {hid}", f"drill axis {math.degrees(ang.max()):.3f} deg off the "
                                 f"{normal_from} (tolerance {math.degrees(tol_a):.3f} deg)"))
        if along.min() > -depth + tol_p:
            out.append(Violation(t0, f"hole {hid}", f"drill reaches only {-along.min():.3f} mm deep, not {depth:g} mm"))
        if along.min() > -sheet.thickness_mm:
            out.append(Violation(t0, f"hole {hid}", f"drill reaches {-along.min():.3f} mm deep, not through the "
                                 f"{sheet.thickness_mm:g} mm sheet"))
        if abs(along[0] - clearance) > tol_p or abs(along[-1] - clearance) > tol_p:
            out.append(Violation(t0, f"hole {hid}", "stroke does not start and end at the approach point"))
        # Feed: chord speeds between samples, except the pairs around the turn at the bottom, and
        # the ramps the plan declares at the start, the bottom and the end (where the joints could
        # not take an instant start or reversal); nowhere faster than the feed.
        dts = np.diff(t[m])
        dz = np.diff(along)
        spd = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.maximum(dts, 1e-12)
        moving = np.abs(dz) > 1e-9
        same_dir = np.r_[True, np.sign(dz[1:]) == np.sign(dz[:-1])] & np.r_[np.sign(dz[:-1]) == np.sign(dz[1:]), True]
        ramps = h.ramps_s
        r0, rb, r1 = (0.0, 0.0, 0.0) if ramps is None else (ramps.start, ramps.bottom, ramps.end)
        # The bottom lies between the samples either side of the deepest ones (the deepest sample
        # can be most of a period from it: 1.6 ms on a 60-hole job's m45, more than RAMP_PAD_S;
        # with a dwell the stroke rests there, and its way up ramps from the dwell's end), so
        # the bottom ramp's window is widened to them.
        deep = np.flatnonzero(along <= along.min() + BOTTOM_DEPTH_SLACK_MM)
        b_lo, b_hi = float(t[m][max(int(deep[0]) - 1, 0)]), float(t[m][min(int(deep[-1]) + 1, len(m) - 1)])
        lo_t, hi_t = t[m][:-1], t[m][1:]
        in_ramp = np.zeros(len(lo_t), dtype=bool)
        for w0, w1, on in ((t0, t0 + r0, r0 > 0), (b_lo - rb, b_hi + rb, rb > 0), (t1 - r1, t1, r1 > 0)):
            if on:  # a chord that overlaps the ramp, or ends within RAMP_PAD_S of it, is not at the constant feed
                in_ramp |= (hi_t > w0 - RAMP_PAD_S) & (lo_t < w1 + RAMP_PAD_S)
        dt_min = min(MIN_CHORD_DT_S, FEED_CHORD_ROUNDING_MM / (0.5 * ftol * v))  # chords longer than round-off
        fast = moving & (dts >= dt_min) & (spd > v * (1 + ftol))
        if fast.any():
            i = int(np.where(fast)[0][0])
            out.append(Violation(float(t[m[i]]), f"hole {hid}", f"TCP speed {spd[i]:.3f} mm/s during the stroke, faster "
                                 f"than the tool feed {v:g} mm/s by more than {100 * ftol:g} %"))
        use = moving & same_dir & (dts >= dt_min) & ~in_ramp
        if use.any():
            err = np.abs(spd[use] - v) / v
            if err.max() > ftol:
                i = int(np.where(use)[0][int(np.argmax(err))])
                out.append(Violation(float(t[m[i]]), f"hole {hid}", f"TCP speed {spd[i]:.3f} mm/s during the stroke, "
                                     f"off the tool feed {v:g} mm/s by more than {100 * ftol:g} %"))
    if apart is not None:  # once for the plan, at its worst stroke
        out.append(Violation(None, "robot", f"the validator's Pinocchio model and DH frames put the tool "
                             f"{apart[1]:.3g} mm and {apart[2]:.3g} rad apart at hole {apart[3]}'s stroke (allowed "
                             f"{allow_p:.3g} mm, {allow_a:.3g} rad): the robot block is not one rigid DH chain"))
    return out
