"""UR10 kinematics (analytic IK) and a joint-space arm controller.

The UR10's wrist axes do not intersect, but its three parallel middle axes make the inverse
kinematics closed-form (Hawkins, "Analytic Inverse Kinematics for the Universal Robots UR-5/
UR-10 Arms", 2013): up to 8 solutions, of which the one nearest the current joints is used.
Unreachable targets fall back to damped least squares, which ends at the closest pose.

:class:`ArmController` plans a smooth joint-space move (cosine velocity profile, timed so
no joint exceeds its datasheet speed), drives the position servos with a velocity and
gravity feed-forward (``qfrc_bias``, which MuJoCo already computed in the last step), and
then holds. Holding costs a few microseconds per step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from robots.manipulation import SOCKET_BAR, FixtureWork, FixtureWorkArm
from robots.ur10 import constants as C
from worlds.valves import Fixture, find_fixtures, nearest_fixture

_D = np.array(C.DH_D)
_A = np.array(C.DH_A)
_ALPHA = np.array(C.DH_ALPHA)
_TWO_PI = 2.0 * math.pi
_STOWED = np.array(C.STOWED_Q)


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a 4x4 matrix."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward_kinematics(q: Sequence[float], frames: bool = False) -> np.ndarray:
    """Flange pose (DH frame 6) in the arm base frame (DH frame 0).

    Args:
        q: Six joint angles, radians.
        frames: Return all seven frames (0..6) stacked, shape (7, 4, 4), instead.

    Returns:
        4x4 homogeneous transform (or the stack of frames).
    """
    t = np.eye(4)
    out = [t]
    for i in range(6):
        t = t @ dh_transform(q[i], _D[i], _A[i], _ALPHA[i])
        out.append(t)
    return np.stack(out) if frames else t


def _inv(t: np.ndarray) -> np.ndarray:
    r = t[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


def ik_all(target: np.ndarray, q6_default: float = 0.0) -> list[np.ndarray]:
    """Every analytic IK solution for a flange pose in the arm base frame.

    Args:
        target: 4x4 flange pose in the base frame.
        q6_default: Wrist-3 angle to use at the wrist singularity (sin q5 = 0).

    Returns:
        Solutions (each six angles in (-pi, pi]); empty when the pose is out of reach.
    """
    d1, d4, d5, d6 = _D[0], _D[3], _D[4], _D[5]
    a2, a3 = _A[1], _A[2]
    p06 = target[:3, 3]
    p05 = target[:3, 3] - d6 * target[:3, 2]
    r05 = math.hypot(p05[0], p05[1])
    if r05 < abs(d4):
        return []
    psi = math.atan2(p05[1], p05[0])
    phi = math.acos(d4 / r05)
    t60 = _inv(target)
    sols: list[np.ndarray] = []
    for s1 in (1.0, -1.0):
        q1 = psi + s1 * phi + math.pi / 2
        c1, sn1 = math.cos(q1), math.sin(q1)
        c5 = (p06[0] * sn1 - p06[1] * c1 - d4) / d6
        if abs(c5) > 1.0 + 1e-9:
            continue
        c5 = max(-1.0, min(1.0, c5))
        for s5 in (1.0, -1.0):
            q5 = s5 * math.acos(c5)
            sin5 = math.sin(q5)
            if abs(sin5) < 1e-9:
                q6 = q6_default
            else:
                q6 = math.atan2(
                    (-t60[1, 0] * sn1 + t60[1, 1] * c1) / sin5,
                    (t60[0, 0] * sn1 - t60[0, 1] * c1) / sin5,
                )
            t01 = dh_transform(q1, d1, 0.0, _ALPHA[0])
            t45 = dh_transform(q5, d5, 0.0, _ALPHA[4])
            t56 = dh_transform(q6, d6, 0.0, _ALPHA[5])
            t14 = _inv(t01) @ target @ _inv(t56) @ _inv(t45)
            p13 = (t14 @ np.array([0.0, -d4, 0.0, 1.0]))[:3]
            n13 = float(np.linalg.norm(p13))
            c3 = (n13 * n13 - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1.0 + 1e-9:
                continue
            c3 = max(-1.0, min(1.0, c3))
            for s3 in (1.0, -1.0):
                q3 = s3 * math.acos(c3)
                q2 = -math.atan2(p13[1], -p13[0]) + math.asin(
                    max(-1.0, min(1.0, a3 * math.sin(q3) / n13))
                )
                t12 = dh_transform(q2, 0.0, a2, 0.0)
                t23 = dh_transform(q3, 0.0, a3, 0.0)
                t34 = _inv(t23) @ _inv(t12) @ t14
                q4 = math.atan2(t34[1, 0], t34[0, 0])
                q = np.array([q1, q2, q3, q4, q5, q6])
                sols.append(np.arctan2(np.sin(q), np.cos(q)))
    return sols


def pose_error(t_actual: np.ndarray, t_target: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle error rad) between two 4x4 poses."""
    dp = float(np.linalg.norm(t_actual[:3, 3] - t_target[:3, 3]))
    r = t_target[:3, :3].T @ t_actual[:3, :3]
    c = max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))
    return dp, math.acos(c)


def _nearest_equivalent(q: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Shift each angle by multiples of 2 pi toward ``near``, staying in the joint range."""
    lo, hi = C.JOINT_RANGE
    out = q + _TWO_PI * np.round((near - q) / _TWO_PI)
    out = np.where(out > hi, out - _TWO_PI, out)
    return np.where(out < lo, out + _TWO_PI, out)


def _jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    frames = forward_kinematics(q, frames=True)
    pe = frames[6][:3, 3]
    jac = np.zeros((6, 6))
    for i in range(6):
        z = frames[i][:3, 2]
        jac[:3, i] = np.cross(z, pe - frames[i][:3, 3])
        jac[3:, i] = z
    return jac, frames[6]


def _rot_log(r: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r.ravel())
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def ik_dls(
    target: np.ndarray, q0: Sequence[float], iters: int = 200, damping: float = 0.05
) -> np.ndarray:
    """Damped-least-squares IK from ``q0``; converges to the closest pose when out of reach."""
    q = np.array(q0, dtype=float)
    lo, hi = C.JOINT_RANGE
    for _ in range(iters):
        jac, t = _jacobian(q)
        err = np.concatenate([target[:3, 3] - t[:3, 3], _rot_log(target[:3, :3] @ t[:3, :3].T)])
        if np.linalg.norm(err) < 1e-10:
            break
        jjt = jac @ jac.T + damping**2 * np.eye(6)
        q = np.clip(q + jac.T @ np.linalg.solve(jjt, err), lo, hi)
    return q


def elbow_up(q: Sequence[float]) -> bool:
    """Whether the elbow is above the shoulder-to-wrist line (base frame z up)."""
    frames = forward_kinematics(q, frames=True)
    return bool(frames[2][2, 3] > 0.5 * (frames[1][2, 3] + frames[3][2, 3]))


# Per-joint weights of the IK selection cost: moving the big joints swings the most mass.
_IK_WEIGHTS = np.array([2.0, 2.0, 1.5, 1.0, 1.0, 0.5])
# Extra cost (weighted radians) of an elbow-down solution: with the arm on a carrier's deck
# the elbow-down branch puts the elbow into the deck or the ground below the work point.
_ELBOW_DOWN_COST = 20.0


def solve_ik(
    target: np.ndarray, q_current: Sequence[float], tol: float = 1e-6
) -> tuple[np.ndarray, bool]:
    """The IK solution nearest ``q_current`` for a flange pose in the arm base frame.

    Among the (up to 8) exact solutions, each shifted by multiples of 2 pi to lie nearest the
    current joints within the joint range, the one with the least weighted joint travel
    wins, elbow-up solutions first.

    Args:
        target: 4x4 flange pose in the base frame.
        q_current: Current joint angles, used to pick among solutions.
        tol: Position (m) and rotation (rad) error under which a solution counts as exact.

    Returns:
        (joint angles within the joint range, whether the pose is reached exactly).
    """
    qc = np.asarray(q_current, dtype=float)
    best: np.ndarray | None = None
    best_cost = math.inf
    for sol in ik_all(target, q6_default=float(qc[5])):
        dp, da = pose_error(forward_kinematics(sol), target)
        if dp > tol or da > tol:
            continue
        cand = _nearest_equivalent(sol, qc)
        cost = float(np.sum(_IK_WEIGHTS * np.abs(cand - qc)))
        if not elbow_up(cand):
            cost += _ELBOW_DOWN_COST
        if cost < best_cost:
            best, best_cost = cand, cost
    if best is not None:
        return best, True
    return ik_dls(target, qc), False


def pose_matrix(pos: Sequence[float], quat: Sequence[float] | None) -> np.ndarray:
    """4x4 transform from a position and a (w, x, y, z) quaternion (identity if None)."""
    t = np.eye(4)
    t[:3, 3] = pos
    if quat is not None:
        m = np.zeros(9)
        q = np.asarray(quat, dtype=float)
        mujoco.mju_quat2Mat(m, q / np.linalg.norm(q))
        t[:3, :3] = m.reshape(3, 3)
    return t


def tool_down_rotation(heading: np.ndarray) -> np.ndarray:
    """Rotation (columns = tool x, y, z) with the tool z pointing down, x along ``heading``."""
    z = np.array([0.0, 0.0, -1.0])
    h = np.array([heading[0], heading[1], 0.0])
    n = np.linalg.norm(h)
    x = h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


# Named poses ---------------------------------------------------------------------------
GRIND_HEIGHT = 0.15  # m, flange above the ground point: a ~15 cm grinder head on the flange
CLOSEUP_HEIGHT = 0.30  # m, flange camera above the point for the close-up image
# Default ground point when none is given: this far ahead of the carrier's base origin, on
# the ground below it (base frame). Past the Husky's front bumper (0.495 m) with margin.
DEFAULT_GROUND_AHEAD = 0.85  # m
#: Named work that drives the valve key (robots/manipulation.py) rather than a pose: the
#: "point" is the valve or button (nearest in plan view); ``reached`` means the joint read
#: closed / pressed and the key is back out.
FIXTURE_WORK = {"turn_valve": "valve", "press_button": "button"}
NAMED_POSES = ("stowed", "grind", "closeup", *FIXTURE_WORK)


class ArmController(FixtureWorkArm):
    """Moves a UR10 to tool poses or named poses and holds it there.

    Bound to one arm by its name prefix in a compiled scene (``"husky/arm/"``). It reads the
    arm's joints, base frame and tool site from ``data`` and writes only the arm's six
    actuators.

    Args:
        model: The compiled scene.
        prefix: Name prefix of the arm's bodies, joints and actuators.
        carrier_stand_height: Height of the carrier's base origin above flat ground, used
            for the default ground point (m); 0 for a fixed arm.
        speed_scale: Fraction of the datasheet joint speeds used for moves.
        joint_tol: Joint error (rad) under which a joint goal counts as reached.
        pos_tol: Tool position error (m) under which a pose goal counts as reached.
        rot_tol: Tool orientation error (rad) under which a pose goal counts as reached.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        prefix: str = "husky/arm/",
        carrier_stand_height: float = 0.0,
        speed_scale: float = 0.5,
        joint_tol: float = 0.01,
        pos_tol: float = 0.01,
        rot_tol: float = 0.02,
    ) -> None:
        self.prefix = prefix
        self.speed_scale = speed_scale
        self.joint_tol = joint_tol
        self.pos_tol = pos_tol
        self.rot_tol = rot_tol
        self._stand = carrier_stand_height

        def oid(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, prefix + name)
            if i < 0:
                raise ValueError(f"no {kind.name} named {prefix + name!r} in the model")
            return i

        jids = [oid(mujoco.mjtObj.mjOBJ_JOINT, n) for n in C.JOINT_NAMES]
        aids = [oid(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in C.ACTUATOR_NAMES]
        self._qadr = np.array([model.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([model.jnt_dofadr[j] for j in jids])
        self._aid = np.array(aids)
        # The six joints/actuators are built consecutively; slices are cheaper than fancy
        # indexing on the hot path.
        self._qs = _as_slice(self._qadr)
        self._ds = _as_slice(self._dadr)
        self._as = _as_slice(self._aid)
        self._base_body = oid(mujoco.mjtObj.mjOBJ_BODY, C.LINK_NAMES[0])
        self._carrier_body = int(model.body_rootid[self._base_body])
        self._site = oid(mujoco.mjtObj.mjOBJ_SITE, C.TOOL_SITE)
        self._kp = np.array([model.actuator_gainprm[a, 0] for a in aids])
        self._kv = np.array([-model.actuator_biasprm[a, 2] for a in aids])
        self._inv_kp = 1.0 / self._kp
        self._vmax = np.array(C.JOINT_MAX_SPEED)
        self._data: mujoco.MjData | None = None
        self._pending: tuple | None = None
        self._q_goal: np.ndarray | None = None
        self._q_ref: np.ndarray | None = None
        self._q0 = np.zeros(6)
        self._dq = np.zeros(6)
        self._t0 = 0.0
        self._dur = 0.0
        self._moving = False
        self._target_world: np.ndarray | None = None  # 4x4 tool goal in the world
        self._target_base: np.ndarray | None = None  # 4x4 tool goal in the arm base frame
        self._exact = True
        self._resolves = 0
        self._reached = False
        self._goal_stowed = False
        # The valve key (absent from a model built without it).
        self._tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, prefix + C.TIP_SITE)
        self.tip_radius = SOCKET_BAR
        self.work_speed = 1.0
        self._fixtures: dict[str, Fixture] | None = None  # found on first use
        self._model = model
        self._work: FixtureWork | None = None
        self._retreat: FixtureWork | None = None  # interrupted work pulling out
        self._retreat_started = False
        self._t_last: float | None = None
        self._failure: str | None = None

    # --- commands ----------------------------------------------------------------------
    def move_to(
        self,
        target_pos: Sequence[float],
        target_quat: Sequence[float] | None = None,
        frame: str = "world",
    ) -> None:
        """Move the tool (flange) to a pose; solved on the next :meth:`step`.

        Args:
            target_pos: Tool position, metres.
            target_quat: Tool orientation (w, x, y, z). ``None``: tool pointing straight
                down, its x axis along the horizontal direction from the arm base to the
                target (the natural wrist pose for ground work).
            frame: ``"world"``, or ``"base"`` for the carrier's base body frame (the root
                body the arm is mounted on; the arm base itself for a fixed arm).
        """
        if frame not in ("world", "base"):
            raise ValueError(f"frame: expected 'world' or 'base', got {frame!r}")
        self._command(("pose", np.asarray(target_pos, dtype=float), target_quat, frame))

    def move_joints(self, q: Sequence[float]) -> None:
        """Move to joint angles (radians), solved on the next :meth:`step`."""
        self._command(("joints", np.asarray(q, dtype=float)))

    def move_named(self, name: str, ground_point: Sequence[float] | None = None) -> None:
        """Move to a named pose.

        Args:
            name: ``stowed`` (folded on the deck, for driving), ``grind`` (tool pointing
                down, :data:`GRIND_HEIGHT` above the ground point) or ``closeup`` (flange
                camera :data:`CLOSEUP_HEIGHT` above the point, looking down).
            ground_point: World point on the ground to work at; default
                :data:`DEFAULT_GROUND_AHEAD` ahead of the carrier on the ground below it.
        """
        if name == "stowed":
            self.move_joints(C.STOWED_Q)
            return
        if name not in NAMED_POSES:
            raise ValueError(f"unknown pose {name!r}; expected one of {', '.join(NAMED_POSES)}")
        if name in FIXTURE_WORK:
            if ground_point is None:
                raise ValueError(f"pose {name!r} needs the point of the {FIXTURE_WORK[name]}")
            self._command(("fixture", FIXTURE_WORK[name], np.asarray(ground_point, float)))
            return
        height = GRIND_HEIGHT if name == "grind" else CLOSEUP_HEIGHT
        self._command(("named", name, height, ground_point))

    # --- state -------------------------------------------------------------------------
    @property
    def reached(self) -> bool:
        """Whether the last goal is reached (move finished and within tolerance); for
        ``turn_valve`` / ``press_button``, whether the joint read done and the key is out."""
        if self._work is not None:
            return self._work.ok
        return self._reached and self._failure is None

    @property
    def stow_commanded(self) -> bool:
        """Whether the latest goal (pending or under way) is the stowed pose."""
        if self._pending is not None:
            return self._pending[0] == "joints" and bool(np.all(self._pending[1] == _STOWED))
        return self._goal_stowed

    @property
    def exact(self) -> bool:
        """Whether the last pose goal had an exact IK solution (False: out of reach)."""
        return self._exact

    @property
    def goal_joints(self) -> np.ndarray | None:
        """Joint angles of the current goal, or None before the first goal."""
        return None if self._q_goal is None else self._q_goal.copy()

    def joints(self, data: mujoco.MjData) -> np.ndarray:
        """Current joint angles."""
        return data.qpos[self._qs].copy()

    def tool_pose(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 world pose of the tool site (from the last forward pass)."""
        t = np.eye(4)
        t[:3, :3] = data.site_xmat[self._site].reshape(3, 3)
        t[:3, 3] = data.site_xpos[self._site]
        return t

    def base_pose(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 world pose of the arm base (DH frame 0)."""
        t = np.eye(4)
        t[:3, :3] = data.xmat[self._base_body].reshape(3, 3)
        t[:3, 3] = data.xpos[self._base_body]
        return t

    def error(self, data: mujoco.MjData | None = None) -> tuple[float, float]:
        """(position m, orientation rad) error of the tool against the goal pose.

        For joint goals the goal pose is the forward kinematics of the goal joints on the
        arm base as it is now. Uses the ``data`` of the last :meth:`step` unless given.
        """
        data = data if data is not None else self._data
        if data is None or self._q_goal is None:
            return (math.inf, math.inf)
        if self._target_world is not None:
            goal = self._target_world
        else:
            goal = self.base_pose(data) @ forward_kinematics(self._q_goal)
        return pose_error(self.tool_pose(data), goal)

    # --- control -------------------------------------------------------------------------
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Hold the current joint angles (call after ``mj_forward``)."""
        del model
        self._data = data
        q = data.qpos[self._qs].copy()
        if float(np.max(np.abs(q - _STOWED))) < 0.05:
            q = _STOWED.copy()  # settled under gravity near stowed: hold stowed itself
        self._q_goal = q
        self._q_ref = q.copy()
        self._goal_stowed = bool(np.all(q == _STOWED))
        self._moving = False
        self._target_world = None
        self._target_base = None
        self._reached = True

    def step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write the arm's actuator set points for sim time ``data.time``."""
        self._data = data
        if self._q_ref is None:
            self.reset(model, data)
        dt = 0.0 if self._t_last is None else max(0.0, data.time - self._t_last)
        self._step_retreat(data, dt)
        if self._pending is not None and self._retreat is None:
            self._start(data)
        if self._work is not None and not self._work.finished:
            self._work.step(self, data, dt)
        self._t_last = float(data.time)
        q_ref = self._q_ref
        if self._moving:
            s = (data.time - self._t0) / self._dur if self._dur > 0 else 1.0
            if s >= 1.0:
                self._moving = False
                q_ref = self._q_goal
                qd_ff = 0.0
            else:
                half = 0.5 * (1.0 - math.cos(math.pi * s))
                q_ref = self._q0 + self._dq * half
                qd_ff = self._kv * self._dq * (0.5 * math.pi / self._dur * math.sin(math.pi * s))
            self._q_ref = q_ref
            # Set point = reference + velocity feed-forward (the servo's damping acts on
            # the joint speed, not its error) + gravity/Coriolis feed-forward.
            data.ctrl[self._as] = q_ref + (qd_ff + data.qfrc_bias[self._ds]) * self._inv_kp
            return
        data.ctrl[self._as] = q_ref + data.qfrc_bias[self._ds] * self._inv_kp
        if not self._reached:
            self._check_reached(data)

    def _check_reached(self, data: mujoco.MjData) -> None:
        q = data.qpos[self._qs]
        joints_ok = float(np.max(np.abs(q - self._q_goal))) <= self.joint_tol
        if self._target_world is None:
            self._reached = joints_ok
            return
        dp, da = self.error(data)
        if dp <= self.pos_tol and da <= self.rot_tol:
            self._reached = True
        elif joints_ok and self._resolves < 3:
            # The carrier settles under the arm's moving weight; re-aim at the world target
            # from where the arm base is now (a few times at most).
            self._resolves += 1
            self._plan_pose(data, self._target_world, resolve=True)

    # --- planning ------------------------------------------------------------------------
    def _start(self, data: mujoco.MjData) -> None:
        req = self._pending
        self._pending = None
        self._resolves = 0
        if req[0] == "fixture":
            self._start_fixture(data, req[1], req[2])
            return
        if req[0] == "joints":
            self._target_world = None
            self._target_base = None
            self._exact = True
            lo, hi = C.JOINT_RANGE
            self._plan_joints(data, np.clip(req[1], lo, hi))
            return
        if req[0] == "pose":
            _, pos, quat, frame = req
            t = pose_matrix(pos, quat)
            t_world = self._carrier_pose(data) @ t if frame == "base" else t
            if quat is None:
                heading = t_world[:3, 3] - data.xpos[self._base_body]
                t_world[:3, :3] = tool_down_rotation(heading)
            self._plan_pose(data, t_world)
            return
        _, _name, height, ground_point = req
        carrier = self._carrier_pose(data)
        if ground_point is None:
            gp = carrier @ np.array([DEFAULT_GROUND_AHEAD, 0.0, -self._stand, 1.0])
            gp = gp[:3]
        else:
            gp = np.asarray(ground_point, dtype=float)
        t_world = np.eye(4)
        t_world[:3, 3] = gp + np.array([0.0, 0.0, height])
        # Heading: the carrier's forward axis, so the wrist keeps the same pose wherever
        # the point is; pointing down regardless of the carrier's tilt.
        t_world[:3, :3] = tool_down_rotation(carrier[:3, 0])
        self._plan_pose(data, t_world)

    def _start_fixture(self, data: mujoco.MjData, kind: str, point: np.ndarray) -> None:
        if self._tip < 0:
            self._failure = "this arm has no valve tool (tip site)"
            return
        if self._fixtures is None:
            self._fixtures = find_fixtures(self._model)
        try:
            fixture = nearest_fixture(self._fixtures, data, kind, point)
        except ValueError as e:
            self._failure = str(e)
            return
        self._work = FixtureWork(fixture)


    def _flange_for_tip(self, target: np.ndarray) -> np.ndarray:
        # The key runs along the flange's z: the flange sits TIP_LENGTH back along it.
        t = target.copy()
        t[:3, 3] = target[:3, 3] - C.TIP_LENGTH * target[:3, 2]
        return t

    def plan_tip(self, data: mujoco.MjData, target: np.ndarray) -> bool:
        """Start a planned move of the key's mouth to ``target`` (4x4 world)."""
        self._plan_pose(data, self._flange_for_tip(target))
        return self._exact

    def track_tip(self, data: mujoco.MjData, target: np.ndarray) -> bool:
        """Set the joint reference to put the key's mouth at ``target`` now (no profile)."""
        t_world = self._flange_for_tip(target)
        q_now = self._q_ref if self._q_ref is not None else data.qpos[self._qs]
        q, exact = solve_ik(_inv(self.base_pose(data)) @ t_world, q_now)
        if not exact:
            return False
        self._target_world = t_world
        self._q_goal = q
        self._q_ref = q
        self._moving = False
        self._goal_stowed = False
        self._reached = True  # tracking: no re-aim of a planned move
        return True

    def move_done(self, data: mujoco.MjData) -> bool:
        """Whether the planned move has finished within tolerance."""
        del data
        return self._reached and not self._moving and self._pending is None

    def _carrier_pose(self, data: mujoco.MjData) -> np.ndarray:
        t = np.eye(4)
        t[:3, :3] = data.xmat[self._carrier_body].reshape(3, 3)
        t[:3, 3] = data.xpos[self._carrier_body]
        return t

    def _plan_pose(self, data: mujoco.MjData, t_world: np.ndarray, resolve: bool = False) -> None:
        self._target_world = t_world
        self._target_base = _inv(self.base_pose(data)) @ t_world
        q_now = self._q_goal if resolve and self._q_goal is not None else data.qpos[self._qs]
        q, exact = solve_ik(self._target_base, q_now)
        self._exact = exact
        self._plan_joints(data, q)

    def _plan_joints(self, data: mujoco.MjData, q_goal: np.ndarray) -> None:
        q0 = self._q_ref if self._q_ref is not None else data.qpos[self._qs].copy()
        dq = q_goal - q0
        # Cosine profile: peak speed = pi/2 * |dq| / T; choose T so every joint stays under
        # its scaled datasheet speed.
        dur = float(np.max(0.5 * math.pi * np.abs(dq) / (self.speed_scale * self._vmax)))
        self._q0 = q0.copy()
        self._dq = dq
        self._q_goal = q_goal.copy()
        self._goal_stowed = bool(np.all(q_goal == _STOWED))
        self._t0 = data.time
        self._dur = max(dur, 0.2) if dur > 0 else 0.0
        self._moving = self._dur > 0
        self._reached = False


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are consecutive, else the index array."""
    if len(idx) and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx
