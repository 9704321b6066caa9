"""The Spot Arm's controller: planned joint moves, tool-tip tracking, valves and buttons.

Like the UR10's (``robots/ur10/arm.py``) in what the mission sees — ``move_named``,
``reached``, ``stowed`` — with the IK from dm-control (:mod:`robots.spot_arm.ik`). A move
is a cosine-profiled joint-space path timed so no joint exceeds its speed; the servos get
the reference plus gravity and velocity feed-forward (``qfrc_bias``, already computed by
the last physics step). ``turn_valve`` and ``press_button`` run
:class:`robots.manipulation.FixtureWork` with the gripper closed round the knob.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator, Sequence

import mujoco
import numpy as np

from robots.manipulation import SOCKET_BAR, FixtureWork, FixtureWorkArm
from robots.spot_arm import constants as C
from robots.spot_arm.ik import SpotArmIK
from worlds.valves import Fixture, find_fixtures, nearest_fixture

#: Named work of this arm (the point is the valve or button; see robots/ur10/arm.py).
FIXTURE_WORK = {"turn_valve": "valve", "press_button": "button"}
NAMED_POSES = ("stowed", *FIXTURE_WORK)
_STOWED = np.array(C.STOWED_Q)
#: rad, extra IK seeds for a far move (from stowed the nearest solution can sit behind a
#: joint limit): arm forward at shoulder height, and forward and low.
_SEEDS = (np.array([0.0, -0.6, 1.2, 0.0, -0.6, 0.0]), np.array([0.0, 0.0, 1.0, 0.0, -1.0, 0.0]))
#: s, time constant of the base pose the IK aims from (see SpotArmController._filter_base).
BASE_FILTER_S = 0.5
#: rad, a tracking solve may move no joint further than this in one tick (a jump means the
#: solver flipped to another branch).
_TRACK_JUMP = 0.3


@contextlib.contextmanager
def _quiet_absl() -> Iterator[None]:
    """dm-control logs every unconverged solve as a warning; a miss is an answer here."""
    log = logging.getLogger("absl")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


class SpotArmController(FixtureWorkArm):
    """Moves the Spot Arm and holds it (bound by prefix, e.g. ``"spot/arm/"``).

    Args:
        model: The compiled scene.
        prefix: Name prefix of the arm's bodies, joints, actuators and tip site.
        speed_scale: Fraction of :data:`C.JOINT_MAX_SPEED` that moves use.
        joint_tol: Joint error (rad) under which a joint goal counts as reached.
        pos_tol: Tip position error (m) under which a pose goal counts as reached.
    """

    def __init__(self, model: mujoco.MjModel, prefix: str = "spot/arm/",
                 speed_scale: float = 0.4, joint_tol: float = 0.01, pos_tol: float = 0.003
                 ) -> None:
        self.prefix = prefix
        self.speed_scale = speed_scale
        self.joint_tol = joint_tol
        self.pos_tol = pos_tol
        self.tip_radius = SOCKET_BAR
        #: Tool speeds at a third of the UR10's: the body sways less (see FixtureWork).
        self.work_speed = 0.35

        def oid(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, prefix + name)
            if i < 0:
                raise ValueError(f"no {kind.name} named {prefix + name!r} in the model")
            return i

        jids = [oid(mujoco.mjtObj.mjOBJ_JOINT, n) for n in C.JOINT_NAMES]
        self._qadr = np.array([model.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([model.jnt_dofadr[j] for j in jids])
        self._aid = np.array([oid(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in C.JOINT_NAMES])
        self._base = oid(mujoco.mjtObj.mjOBJ_BODY, C.LINK_NAMES[0])
        self._tip = oid(mujoco.mjtObj.mjOBJ_SITE, C.TIP_SITE)
        self._inv_kp = 1.0 / np.array([model.actuator_gainprm[a, 0] for a in self._aid])
        self._kv = np.array([-model.actuator_biasprm[a, 2] for a in self._aid])
        self._vmax = np.array(C.JOINT_MAX_SPEED)
        self._model = model
        self._ik = SpotArmIK()
        self._fixtures: dict[str, Fixture] | None = None
        self._work: FixtureWork | None = None
        self._retreat: FixtureWork | None = None  # interrupted work pulling out
        self._retreat_started = False
        self._failure: str | None = None
        self._pending: tuple | None = None
        self._q_ref: np.ndarray | None = None
        self._q_goal: np.ndarray | None = None
        self._q0 = np.zeros(6)
        self._dq = np.zeros(6)
        self._t0 = 0.0
        self._dur = 0.0
        self._moving = False
        self._reached = True
        self._goal_stowed = True
        self._target: np.ndarray | None = None  # 4x4 tip goal in the world, or None
        self._t_last: float | None = None
        self._tracked = False  # the reference was set by track_tip this tick
        self._bpos: np.ndarray | None = None  # filtered arm base pose (position, quat)
        self._bquat = np.array([1.0, 0.0, 0.0, 0.0])
        #: Number of IK solves, and their total wall time (s), for the benchmark.
        self.ik_solves = 0
        self.ik_time_s = 0.0

    # --- commands ------------------------------------------------------------------------
    def move_joints(self, q: Sequence[float]) -> None:
        """Move to joint angles (rad; clipped to the ranges) from the next :meth:`step`."""
        self._command(("joints", np.asarray(q, dtype=float)))

    def move_named(self, name: str, point: Sequence[float] | None = None) -> None:
        """``stowed``, or ``turn_valve`` / ``press_button`` on the fixture nearest ``point``.

        Raises:
            ValueError: An unknown name (the message lists the known ones), or fixture
                work without a point.
        """
        if name not in NAMED_POSES:
            raise ValueError(f"unknown pose {name!r} for the Spot Arm; expected one of "
                             f"{', '.join(NAMED_POSES)}")
        if name == "stowed":
            self.move_joints(C.STOWED_Q)
            return
        if point is None:
            raise ValueError(f"pose {name!r} needs the point of the {FIXTURE_WORK[name]}")
        self._command(("fixture", FIXTURE_WORK[name], np.asarray(point, dtype=float)))

    # --- state ---------------------------------------------------------------------------
    @property
    def reached(self) -> bool:
        """Whether the last goal is reached; for fixture work, whether the joint read done
        and the gripper is back out."""
        if self._work is not None:
            return self._work.ok
        return self._reached and self._failure is None and self._pending is None

    def joints(self, data: mujoco.MjData) -> np.ndarray:
        """Current joint angles."""
        return data.qpos[self._qadr].copy()

    def base_pose(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 world pose of the arm's base frame (the shoulder mount)."""
        t = np.eye(4)
        t[:3, :3] = data.xmat[self._base].reshape(3, 3)
        t[:3, 3] = data.xpos[self._base]
        return t

    def _filter_base(self, data: mujoco.MjData, dt: float) -> None:
        """Low-pass the arm base's world pose that the IK aims from.

        Aiming from the instantaneous pose closed a loop through Spot's compliant legs:
        the body swayed, the arm re-aimed, its reaction swayed the body further, and the
        tip never settled (or the robot fell). Aiming from a pose filtered over
        BASE_FILTER_S takes up the slow yield under a steady push and ignores the sway.
        """
        pos = data.xpos[self._base]
        quat = data.xquat[self._base]
        if self._bpos is None or dt <= 0.0:
            self._bpos, self._bquat = pos.copy(), quat.copy()
            return
        a = min(1.0, dt / BASE_FILTER_S)
        self._bpos += a * (pos - self._bpos)
        q = quat if float(quat @ self._bquat) >= 0 else -quat
        self._bquat += a * (q - self._bquat)
        self._bquat /= np.linalg.norm(self._bquat)

    def _base_estimate(self, data: mujoco.MjData) -> np.ndarray:
        if self._bpos is None:
            return self.base_pose(data)
        t = np.eye(4)
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, self._bquat)
        t[:3, :3] = m.reshape(3, 3)
        t[:3, 3] = self._bpos
        return t

    def _solve(self, data: mujoco.MjData, target: np.ndarray, seeds: Sequence[np.ndarray]):
        local = _inv(self._base_estimate(data)) @ target
        best = None
        with _quiet_absl():
            for seed in seeds:
                sol = self._ik.solve(local, seed)
                self.ik_solves += 1
                self.ik_time_s += self._ik.last_solve_s
                if sol.ok:
                    return sol
                if best is None or sol.pos_err < best.pos_err:
                    best = sol
        return best

    def plan_tip(self, data: mujoco.MjData, target: np.ndarray) -> bool:
        """Start a planned move of the jaws' centre to ``target`` (4x4 world)."""
        q_now = self._q_ref if self._q_ref is not None else self.joints(data)
        sol = self._solve(data, target, (q_now, *_SEEDS))
        if not sol.ok:
            return False
        self._target = target.copy()
        self._plan(data, sol.q)
        return True

    def track_tip(self, data: mujoco.MjData, target: np.ndarray) -> bool:
        """Set the reference to put the jaws' centre at ``target`` now (no profile)."""
        q_now = self._q_ref if self._q_ref is not None else self.joints(data)
        sol = self._solve(data, target, (q_now,))
        if not sol.ok or float(np.max(np.abs(sol.q - q_now))) > _TRACK_JUMP:
            return False
        self._target = target.copy()
        self._tracked = True
        self._q_ref = sol.q
        self._q_goal = sol.q
        self._moving = False
        self._goal_stowed = False
        self._reached = True
        return True

    def move_done(self, data: mujoco.MjData) -> bool:
        """Whether the planned move has finished with the tip within ``pos_tol``."""
        if self._moving or self._pending is not None:
            return False
        if self._target is None:
            return self._reached
        # Settled within the socket's clearance before it goes over the knob.
        return float(np.linalg.norm(self.tip_pose(data)[:3, 3] - self._target[:3, 3])) <= (
            self.pos_tol)

    # --- control ---------------------------------------------------------------------------
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Hold the current joint angles (stowed after a fresh compile)."""
        del model
        q = self.joints(data)
        if float(np.max(np.abs(q - _STOWED))) < 0.05:
            q = _STOWED.copy()
        self._q_ref = q
        self._q_goal = q.copy()
        self._goal_stowed = bool(np.all(q == _STOWED))
        self._moving = False
        self._reached = True
        self._target = None

    def step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write the arm's actuator set points for sim time ``data.time``."""
        if self._q_ref is None:
            self.reset(model, data)
        dt = 0.0 if self._t_last is None else max(0.0, data.time - self._t_last)
        self._filter_base(data, dt)
        self._step_retreat(data, dt)
        if self._pending is not None and self._retreat is None:
            self._start(data)
        if self._work is not None and not self._work.finished:
            self._work.step(self, data, dt)
        self._t_last = float(data.time)
        qd_ff = np.zeros(6)
        if not self._moving and self._target is not None and not self._tracked:
            # Holding a world target: re-solve from where the body is now. Spot's body
            # sways a few cm as the arm's 8 kg swings out, and the socket's clearance
            # round the knob is 4 mm, so a pose solved in the body frame before the move
            # is not good enough once the move ends.
            self.track_tip(data, self._target)
        self._tracked = False
        if self._moving:
            s = (data.time - self._t0) / self._dur
            if s >= 1.0:
                self._moving = False
                self._q_ref = self._q_goal.copy()
            else:
                self._q_ref = self._q0 + self._dq * 0.5 * (1.0 - math.cos(math.pi * s))
                qd_ff = self._dq * (0.5 * math.pi / self._dur * math.sin(math.pi * s))
        data.ctrl[self._aid] = self._q_ref + (self._kv * qd_ff + data.qfrc_bias[self._dadr]) * (
            self._inv_kp)
        if not self._moving and not self._reached and self._target is None:
            self._reached = float(np.max(np.abs(self.joints(data) - self._q_goal))) <= (
                self.joint_tol)

    def _start(self, data: mujoco.MjData) -> None:
        req = self._pending
        self._pending = None
        if req[0] == "joints":
            lo = np.array([r[0] for r in C.JOINT_RANGES])
            hi = np.array([r[1] for r in C.JOINT_RANGES])
            self._target = None
            self._plan(data, np.clip(req[1], lo, hi))
            return
        if self._fixtures is None:
            self._fixtures = find_fixtures(self._model)
        try:
            fixture = nearest_fixture(self._fixtures, data, req[1], req[2])
        except ValueError as e:
            self._failure = str(e)
            return
        self._work = FixtureWork(fixture)

    def _plan(self, data: mujoco.MjData, q_goal: np.ndarray) -> None:
        q0 = self._q_ref.copy() if self._q_ref is not None else self.joints(data)
        dq = q_goal - q0
        dur = float(np.max(0.5 * math.pi * np.abs(dq) / (self.speed_scale * self._vmax)))
        self._q0, self._dq, self._q_goal = q0, dq, q_goal.copy()
        self._goal_stowed = bool(np.all(q_goal == _STOWED))
        self._t0 = float(data.time)
        self._dur = max(dur, 0.2) if dur > 0 else 0.0
        self._moving = self._dur > 0
        self._reached = not self._moving and self._target is None


def _inv(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out
