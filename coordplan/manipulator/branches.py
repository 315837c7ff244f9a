"""Every IK branch of the NS16 at one tool pose, in closed form (for the ladder graph, issue 28).

The NS16's DH table (paper, Table 1) is a shoulder offset (row 1: ``a1``, twist +-90 deg), a planar
upper arm and forearm (rows 2-3: no ``d`` offsets, row 2 untwisted) and a spherical wrist (rows
4-6: ``a4 = a5 = d5 = 0``, twists +90/-90/0 deg), so a tool pose has up to 8 configurations: J1
towards the wrist centre or away from it, the elbow up or down, the wrist flipped or not. They
follow from the geometry:

* the wrist centre is the flange origin less ``d6`` along the flange's z;
* J1 turns the arm's plane through the wrist centre: ``atan2(y, x)`` or that plus pi;
* in that plane, the upper arm (``a2``) and the forearm to the wrist centre (``a3``, ``d4``: length
  L at angle psi) form a triangle: the law of cosines gives the elbow's two angles;
* the wrist's rotation ``R36 = R03^T R06`` is ``Rz(q4) Ry(-sin(alpha4) q5) Rz(q6)``: Z-Y-Z angles,
  two solutions (q5 and -q5).

Every solution is checked by the plain numpy forward kinematics (a chain that breaks these
assumptions yields no solutions, and the caller falls back to its numerical start). Joints whose
range exceeds a turn (J4, J6) also give their +-2 pi twins within the limits.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from coordplan.kinematics.chain import Chain, DHRow
from coordplan.kinematics.dh import dh_matrix, fk_numpy

#: A closed-form solution counts when the forward kinematics puts the TCP within this of the
#: target [mm] and the tool's axes within this [-] (round-off of the closed form is ~1e-10).
BRANCH_CHECK_MM = 1e-6
BRANCH_CHECK_AXIS = 1e-8
#: Below this |sin| the wrist is singular (J4 and J6 on one axis): J4 is set to 0 [-].
WRIST_SINGULAR = 1e-9


def _geometry_fits(chain: Chain) -> bool:
    """Whether the chain has the structure the closed form assumes (module docstring)."""
    r = chain.dh
    return (len(r) == 6 and abs(abs(math.sin(r[0].alpha)) - 1.0) < 1e-12 and abs(r[1].d) < 1e-12
            and abs(math.sin(r[1].alpha)) < 1e-12 and math.cos(r[1].alpha) > 0 and abs(r[2].d) < 1e-12
            and abs(math.cos(r[2].alpha)) < 1e-12 and abs(r[3].a) < 1e-12
            and abs(abs(math.sin(r[3].alpha)) - 1.0) < 1e-12 and abs(r[4].a) < 1e-12 and abs(r[4].d) < 1e-12
            and abs(r[4].alpha + r[3].alpha) < 1e-12 and abs(r[5].a) < 1e-12 and abs(r[5].alpha) < 1e-12)


def _wrap(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def branch_solutions(chain: Chain, tool_pose: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:
    """Every configuration within [lower, upper] [rad] that puts the tool frame at ``tool_pose``
    (4x4 in the world, mm), each checked by the forward kinematics; [] when none (or the chain
    does not have the NS16's structure)."""
    if not _geometry_fits(chain):
        return []
    r = chain.dh
    T_flange = np.linalg.inv(chain.base_in_world) @ tool_pose @ np.linalg.inv(chain.tool_in_flange)
    wc = T_flange[:3, 3] - r[5].d * T_flange[:3, 2]
    s1 = math.sin(r[0].alpha)
    L = math.hypot(r[2].a, -r[3].d * math.sin(r[2].alpha))
    psi = math.atan2(-r[3].d * math.sin(r[2].alpha), r[2].a)
    a2 = r[1].a
    out: list[np.ndarray] = []
    for th1 in (math.atan2(wc[1], wc[0]), math.atan2(wc[1], wc[0]) + math.pi):
        c, s = math.cos(th1), math.sin(th1)
        wx, wz = c * wc[0] + s * wc[1], wc[2]
        px, py = wx - r[0].a, s1 * (wz - r[0].d)  # in frame 1's plane: x1, then y1 = Rx(alpha1) e_y
        rr = px * px + py * py
        cg = (rr - a2 * a2 - L * L) / (2.0 * a2 * L)
        if abs(cg) > 1.0 + 1e-12:
            continue
        cg = max(-1.0, min(1.0, cg))
        for gamma in {math.acos(cg), -math.acos(cg)}:
            th2 = math.atan2(py, px) - math.atan2(L * math.sin(gamma), a2 + L * math.cos(gamma))
            th3 = gamma - psi
            q123 = [th1 - r[0].theta_offset, th2 - r[1].theta_offset, th3 - r[2].theta_offset]
            T03 = np.eye(4)
            for qk, row in zip(q123, r[:3]):
                T03 = T03 @ dh_matrix(qk + row.theta_offset, row.d, row.a, row.alpha)
            out.extend(_wrist(T03[:3, :3].T @ T_flange[:3, :3], r, q123))
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    kept: list[np.ndarray] = []
    for q in out:
        for qq in _twins(q, lo, hi):
            T = fk_numpy(chain, qq)
            if (np.linalg.norm(T[:3, 3] - tool_pose[:3, 3]) <= BRANCH_CHECK_MM
                    and np.abs(T[:3, :3] - tool_pose[:3, :3]).max() <= BRANCH_CHECK_AXIS
                    and not any(np.abs(qq - k).max() < 1e-9 for k in kept)):
                kept.append(qq)
    return kept


def _wrist(R36: np.ndarray, rows: tuple[DHRow, ...], q123: list[float]) -> list[np.ndarray]:
    """J4-J6 from the wrist's rotation R36 = Rz(t4) Rx(a4) Rz(t5) Rx(-a4) Rz(t6), which is
    Rz(t4) Ry(-sin(a4) t5) Rz(t6) for a4 = +-90 deg: Z-Y-Z angles, two solutions."""
    sa4 = math.sin(rows[3].alpha)
    out = []
    cb = max(-1.0, min(1.0, float(R36[2, 2])))
    for b in {math.acos(cb), -math.acos(cb)}:
        sb = math.sin(b)
        if abs(sb) < WRIST_SINGULAR:
            a, cc = 0.0, math.atan2(float(R36[1, 0]), float(R36[0, 0])) * (1.0 if cb > 0 else -1.0)
        else:
            a = math.atan2(float(R36[1, 2]) / sb, float(R36[0, 2]) / sb)
            cc = math.atan2(float(R36[2, 1]) / sb, -float(R36[2, 0]) / sb)
        t4, t5, t6 = a, -b / sa4, cc
        q = np.array(q123 + [t4 - rows[3].theta_offset, t5 - rows[4].theta_offset, t6 - rows[5].theta_offset])
        out.append(np.array([_wrap(x) for x in q]))
    return out


def _twins(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """``q`` with each joint shifted by -2 pi, 0 or +2 pi, every combination within the limits."""
    options = []
    for k in range(6):
        vals = [q[k] + m * 2.0 * math.pi for m in (-1, 0, 1)]
        vals = [v for v in vals if lo[k] - 1e-12 <= v <= hi[k] + 1e-12]
        if not vals:
            return []
        options.append(vals)
    return [np.array(c) for c in itertools.product(*options)]


__all__ = ["branch_solutions"]
