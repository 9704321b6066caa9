"""Analytic leg kinematics for a three-joint quadruped leg, vectorized over legs.

Every leg has the same chain (the builder makes it so):

* HAA (hip ab/adduction) about the base x axis, at the hip point ``hip``;
* HFE (hip flexion) about the y axis of the abducted frame, at ``hip + R_x(q1) @ (hfe_dx,
  d, 0)``. ``d`` is the whole lateral offset of the leg plane from the HAA axis (for
  ANYmal the thigh, knee and foot sit at different lateral offsets; they all slide along
  the parallel HFE/KFE axes, so only their sum matters);
* KFE (knee) about the same y axis.

In the leg plane, with ``x`` forward and ``z`` up, a joint angle ``a`` about +y turns the
straight-down vector ``(0, -1)`` into ``(-sin a, -cos a)`` (positive angles swing the limb
backwards). The knee sits at ``-L1 (sin(q2 + a1), cos(q2 + a1))`` from the HFE axis and the
foot at ``-L2 (sin(q2 + q3 + a2), cos(q2 + q3 + a2))`` from the knee; ``a1``, ``a2`` are the
zero-pose angles of the thigh and shank (Spot's knee sits 25 mm in front of its thigh line,
ANYmal's foot 88 mm in front of/behind its knee).

All functions take arrays whose last axis is the leg (shape ``(..., 4)``) or per-leg
parameter arrays of shape ``(4,)``, so one call serves the four legs without Python loops.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class LegGeometry:
    """Kinematic parameters of the legs, one entry per leg (LF, RF, LH, RH).

    Attributes:
        hip: (4, 3) HAA joint positions in the base frame.
        hfe_dx: (4,) forward offset of the HFE axis from the HAA joint.
        d: (4,) signed lateral offset of the leg plane from the HAA axis (+ left).
        l1: (4,) thigh length (HFE axis to knee axis).
        l2: (4,) shank length (knee axis to foot centre).
        a1: (4,) thigh zero-pose angle.
        a2: (4,) shank zero-pose angle.
        knee_sign: (4,) -1 where the knee points backwards, +1 where it points forwards.
    """

    hip: np.ndarray
    hfe_dx: np.ndarray
    d: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    knee_sign: np.ndarray
    # Derived constants, so the per-tick IK does no work it can do once.
    hfe: np.ndarray = field(init=False, repr=False)
    d2: np.ndarray = field(init=False, repr=False)
    r2min: np.ndarray = field(init=False, repr=False)
    r2max: np.ndarray = field(init=False, repr=False)
    ck_a: np.ndarray = field(init=False, repr=False)
    ck_b: np.ndarray = field(init=False, repr=False)
    a12: np.ndarray = field(init=False, repr=False)
    legs: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        # HFE axis point at zero HAA, as a (3, 1) column to subtract from (3, 4) targets.
        set_(self, "hfe", (self.hip + np.stack([self.hfe_dx, 0 * self.d, 0 * self.d], 1)).T)
        set_(self, "d2", self.d * self.d)
        # Reachable squared hip-to-foot distances in the leg plane, with a margin so the
        # knee never sits exactly at a singularity.
        set_(self, "r2min", (np.abs(self.l1 - self.l2) + 1e-3) ** 2)
        set_(self, "r2max", (self.l1 + self.l2 - 1e-3) ** 2)
        # Law of cosines: cos(knee) = r² ck_a - ck_b.
        set_(self, "ck_a", 1.0 / (2 * self.l1 * self.l2))
        set_(self, "ck_b", (self.l1**2 + self.l2**2) / (2 * self.l1 * self.l2))
        set_(self, "a12", self.a1 - self.a2)
        # The same constants per leg as Python floats, for the scalar IK (leg_ik_torque):
        # (hfe x, y, z, d, d², r²min, r²max, ck_a, ck_b, knee_sign, l1, l2, a1, a12).
        cols = [self.hfe[0], self.hfe[1], self.hfe[2], self.d, self.d2, self.r2min,
                self.r2max, self.ck_a, self.ck_b, self.knee_sign, self.l1, self.l2, self.a1,
                self.a12]
        set_(self, "legs", tuple(zip(*(np.broadcast_to(np.asarray(c, float), (4,)).tolist()
                                        for c in cols), strict=True)))


def leg_fk(geo: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot centres in the base frame.

    Args:
        geo: Leg geometry.
        q: (3, 4) joint angles: rows HAA, HFE, KFE; columns legs.

    Returns:
        (3, 4) foot positions (rows x, y, z) in the base frame.
    """
    q1, q2, q3 = q
    t1 = q2 + geo.a1
    t2 = q2 + q3 + geo.a2
    px = -(geo.l1 * np.sin(t1) + geo.l2 * np.sin(t2)) + geo.hfe_dx
    pz = -(geo.l1 * np.cos(t1) + geo.l2 * np.cos(t2))
    c1, s1 = np.cos(q1), np.sin(q1)
    y = geo.d * c1 - pz * s1
    z = geo.d * s1 + pz * c1
    return np.stack([px + geo.hip[:, 0], y + geo.hip[:, 1], z + geo.hip[:, 2]])


def leg_ik(geo: LegGeometry, p: np.ndarray) -> np.ndarray:
    """Joint angles that put each foot centre at ``p`` (base frame).

    Unreachable targets are brought back to the nearest reachable point along the same
    direction (leg fully stretched or folded), so the result is always finite.

    Args:
        geo: Leg geometry.
        p: (3, 4) foot targets (rows x, y, z) in the base frame.

    Returns:
        (3, 4) joint angles (rows HAA, HFE, KFE).
    """
    return leg_ik_torque(geo, p, None)[0]


def leg_ik_torque(
    geo: LegGeometry,
    p: np.ndarray,
    force: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    out: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Leg IK, and the joint torques ``J(q)^T force`` at the solution, in one pass.

    The controller needs both every tick; sharing the trigonometry (and using that, for a
    reachable target, the foot *is* at the target, so the Jacobian's entries are the
    target's coordinates) keeps this to a few dozen operations per leg.

    Speed: on four legs a numpy call costs more than the arithmetic it does, so this runs
    the legs one by one on Python floats. Every operation is the one (and in the order) of
    :func:`leg_ik_torque_reference`; ``math``'s sin/cos/atan2/sqrt are the C library's, as
    numpy's float64 loops are here, so the results are bit-identical to it (tested).

    Args:
        geo: Leg geometry.
        p: (3, 4) foot targets in the base frame.
        force: ``(fx, fy, fz)``, each (4,) (arrays or sequences): force at each foot in
            the base frame, or None.
        out: Optional (3, 4) array to write the joint angles into.

    Returns:
        ``(q, tau)``: (3, 4) joint angles and (3, 4) torques (None without ``force``).
    """
    q_rows, tau_rows = leg_ik_torque_rows(geo, p, force)
    if out is None:
        q = np.array(q_rows)
    else:
        q = out
        q[:] = q_rows
    if force is None:
        return q, None
    return q, np.array(tau_rows)


def leg_ik_torque_rows(
    geo: LegGeometry,
    p: np.ndarray,
    force: tuple[Sequence[float], Sequence[float], Sequence[float]] | None,
) -> tuple[list[list[float]], list[list[float]] | None]:
    """:func:`leg_ik_torque` as Python lists: ``(q, tau)`` rows [joint][leg] (``tau``
    None without ``force``), for callers that go on in floats."""
    px, py, pz = p.tolist()
    if force is not None:
        fxs, fys, fzs = (f.tolist() if isinstance(f, np.ndarray) else f for f in force)
    sqrt, atan2, sin, cos = math.sqrt, math.atan2, math.sin, math.cos
    qa: list[float] = []
    qb: list[float] = []
    qc: list[float] = []
    ta: list[float] = []
    tb: list[float] = []
    tc: list[float] = []
    for i, (hx, hy, hz, d, d2, r2min, r2max, cka, ckb, ks, l1, l2, a1, a12) in enumerate(geo.legs):
        x = px[i] - hx
        y = py[i] - hy
        z = pz[i] - hz
        # ``not v < c`` keeps a NaN as np.maximum does (and np.minimum with ``>``).
        ll2 = y * y + z * z - d2
        ll2 = ll2 if not ll2 < 1e-6 else 1e-6
        ll = sqrt(ll2)
        q1 = atan2(z, y) - atan2(-ll, d)
        r2 = x * x + ll2
        r2 = r2 if not r2 < r2min else r2min
        r2 = r2 if not r2 > r2max else r2max
        cos_k = r2 * cka - ckb
        sin_k = ks * sqrt(1.0 - cos_k * cos_k)
        rel = atan2(sin_k, cos_k)
        t1 = atan2(-x, ll) - atan2(l2 * sin_k, l1 + l2 * cos_k)
        qa.append(q1)
        qb.append(t1 - a1)
        qc.append(rel + a12)
        if force is not None:
            fx, fy, fz = fxs[i], fys[i], fzs[i]
            f_perp = cos(q1) * fz - sin(q1) * fy
            t2 = t1 + rel
            ta.append(y * fz - z * fy)
            tb.append(-(x * f_perp + ll * fx))
            tc.append(l2 * (sin(t2) * f_perp - cos(t2) * fx))
    if force is None:
        return [qa, qb, qc], None
    return [qa, qb, qc], [ta, tb, tc]


def leg_ik_torque_reference(
    geo: LegGeometry,
    p: np.ndarray,
    force: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    out: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`leg_ik_torque` in numpy on (3, 4) arrays: the reference it is tested against
    (bit for bit, tests/robots/test_trot_reference.py).

    Leg IK, and the joint torques ``J(q)^T force`` at the solution, in one pass.

    The controller needs both every tick; sharing the trigonometry (and using that, for a
    reachable target, the foot *is* at the target, so the Jacobian's entries are the
    target's coordinates) keeps this to a few dozen array operations.

    Args:
        geo: Leg geometry.
        p: (3, 4) foot targets in the base frame.
        force: ``(fx, fy, fz)``, each (4,): force at each foot in the base frame, or None.
        out: Optional (3, 4) array to write the joint angles into.

    Returns:
        ``(q, tau)``: (3, 4) joint angles and (3, 4) torques (None without ``force``).
    """
    x, y, z = p - geo.hfe
    d = geo.d
    # Lateral plane: the leg plane lies at offset d from the HAA axis; its in-plane
    # "down" length is ll (kept positive: the foot stays below the hip).
    ll2 = np.maximum(y * y + z * z - geo.d2, 1e-6)
    ll = np.sqrt(ll2)
    q1 = np.arctan2(z, y) - np.arctan2(-ll, d)
    # Sagittal plane: two-link solution towards (u, v) = (-x, ll), clamped to the
    # reachable annulus.
    r2 = np.minimum(np.maximum(x * x + ll2, geo.r2min), geo.r2max)
    cos_k = r2 * geo.ck_a - geo.ck_b
    sin_k = geo.knee_sign * np.sqrt(1.0 - cos_k * cos_k)
    rel = np.arctan2(sin_k, cos_k)  # shank angle relative to the thigh
    l1, l2 = geo.l1, geo.l2
    t1 = np.arctan2(-x, ll) - np.arctan2(l2 * sin_k, l1 + l2 * cos_k)
    q = np.empty((3, 4)) if out is None else out
    q[0] = q1
    q[1] = t1 - geo.a1
    q[2] = rel + geo.a12
    if force is None:
        return q, None
    fx, fy, fz = force
    # J^T f with J's entries written as the foot's coordinates (see leg_jacobian):
    # HAA: the foot sits at (y, z) about the HAA axis; HFE: at (x, -ll) in the leg plane;
    # KFE: at l2 (sin t2, cos t2) below the knee.
    c1, s1 = np.cos(q1), np.sin(q1)
    f_perp = c1 * fz - s1 * fy  # force along the leg plane's "up"
    t2 = t1 + rel
    tau = np.empty((3, 4))
    tau[0] = y * fz - z * fy
    tau[1] = -(x * f_perp + ll * fx)
    tau[2] = l2 * (np.sin(t2) * f_perp - np.cos(t2) * fx)
    return q, tau


def leg_jacobian(geo: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot-position Jacobians in the base frame.

    Args:
        geo: Leg geometry.
        q: (3, 4) joint angles.

    Returns:
        (3, 3, 4) array ``J[i, j, leg] = d p_i / d q_j``.
    """
    q1, q2, q3 = q
    t1 = q2 + geo.a1
    t2 = q2 + q3 + geo.a2
    s_1, c_1 = np.sin(t1), np.cos(t1)
    s_2, c_2 = np.sin(t2), np.cos(t2)
    px = -(geo.l1 * s_1 + geo.l2 * s_2)
    pz = -(geo.l1 * c_1 + geo.l2 * c_2)
    c1, s1 = np.cos(q1), np.sin(q1)
    y = geo.d * c1 - pz * s1
    z = geo.d * s1 + pz * c1
    dpz2 = -px
    dpz3 = geo.l2 * s_2
    zero = np.zeros_like(q1)
    return np.array(
        [
            [zero, pz, -geo.l2 * c_2],
            [-z, -s1 * dpz2, -s1 * dpz3],
            [y, c1 * dpz2, c1 * dpz3],
        ]
    )
