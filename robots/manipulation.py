"""Turning a handwheel valve and pressing a button with an arm's tool, verified by the joint.

One routine for every arm (the UR10 on the Husky, Spot's arm). The arm carries a *socket*
(:func:`add_socket`): a short ring of bars round the tool axis that slides over the
handwheel's crank knob and captures it — the UR10's valve key on its flange, or Spot's
gripper closed loosely round the knob. Its *tip* frame sits at the socket's mouth with z
along the tool axis. The arm offers two ways to move it (:class:`ToolArm`): a planned
joint-space move to a tip pose, and tracking, where the tip's reference is set every control
tick. :class:`FixtureWork` then:

* **valve** — moves the tip to a stand-off on the knob's axis, slides the socket over the
  knob along the axle, then tracks a circle on the handwheel: the reference angle runs
  ahead of the wheel's measured angle by at most a small lead, so the socket drags the
  knob round with the force the servo's error makes, and no faster than the knob follows;
  it stops the moment the joint reads closed and pulls straight out. (A one-sided pin
  pushing the knob was tried first: under the 60 N push the servos gave ~2 cm, the pin slid
  round the knob, and once it ended up ahead it dragged the valve back open.) The tool's orientation stays fixed
  while its position goes round, so an arm with a limited wrist roll turns any number of
  turns without regrasping.
* **button** — stand-off in front of the cap, then pushes the socket's rim onto it along its
  axis until the joint reads pressed, then pulls out.

Nothing here waits for a time: each phase ends on a geometric state (the move reached, the
tip at depth, the joint closed / pressed). A stall guard (no progress of the joint for
:data:`STALL_S` of sim time) ends the work as failed rather than pushing forever.
"""

from __future__ import annotations

import math
from typing import Protocol

import mujoco
import numpy as np

from worlds.valves import KNOB_LENGTH, KNOB_RADIUS, MANIPULATION_BIT, Fixture

#: m, bar radius of the socket's ring, and the clearance it leaves round the knob [EST].
SOCKET_BAR = 0.006
SOCKET_CLEARANCE = 0.004
#: m, radius of the circle of bar centres: the knob fits inside with the clearance.
SOCKET_RING = KNOB_RADIUS + SOCKET_BAR + SOCKET_CLEARANCE
#: m, length of the bars back from the mouth (how far the socket slides over the knob).
SOCKET_LENGTH = 0.05
#: Bars in the ring: six leave gaps (~14 mm) narrower than the knob (30 mm).
SOCKET_BARS = 6

#: m, the tip stops this far in front of the handle before it goes in.
STANDOFF = 0.08
#: m, the socket's mouth is this far in front of the wheel's plane once engaged: the
#: socket covers KNOB_LENGTH - ENGAGE_DEPTH of the knob.
ENGAGE_DEPTH = 0.02
#: m/s, the tip's speed going in and out.
LINEAR_SPEED = 0.15
#: m/s, the knob's target rim speed while turning.
RIM_SPEED = 0.15
#: m, how far the reference may run ahead of the knob along the rim: the servo turns this
#: error into the pulling force (the UR10 gives ~2 cm at the 60 N rim pull, so 4 cm leaves
#: margin; the socket holds the knob whatever the error).
LEAD = 0.04
#: m/s, the pressing speed, and how far the reference may run past the cap.
PRESS_SPEED = 0.05
PRESS_LEAD = 0.01
#: s of sim time without progress (after which the work fails).
STALL_S = 3.0
#: Progress that resets the stall clock: rad (valve), m (button).
PROGRESS_VALVE = 0.02
PROGRESS_BUTTON = 0.0005
#: s the arm may hold short of the stand-off, its planned move over, before the move is
#: planned again from where the body is now (the Spot Arm's plan is aimed from a base
#: pose filtered over 0.5 s: planned while Spot still turned in from its Face step, it
#: ended 21 cm aside, and holding re-solves cannot jump to the right branch), ...
APPROACH_REPLAN_S = 1.0
#: ... at most this many times (then the work fails).
APPROACH_REPLANS = 4


class ToolArm(Protocol):
    """What :class:`FixtureWork` needs of an arm controller."""

    #: How far the tool's front reaches past the tip frame's origin along z (m).
    tip_radius: float
    #: Fraction of LINEAR_SPEED / RIM_SPEED / PRESS_SPEED this arm works at (a light body
    #: under the arm sways less when the tool moves slowly).
    work_speed: float

    def tip_pose(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 world pose of the tool tip (the socket's mouth, z along the tool axis)."""

    def plan_tip(self, data: mujoco.MjData, target: np.ndarray) -> bool:
        """Start a planned move of the tip to ``target`` (4x4 world); False if out of reach."""

    def track_tip(self, data: mujoco.MjData, target: np.ndarray) -> bool:
        """Set the tip's reference to ``target`` now; False if out of reach."""

    def move_done(self, data: mujoco.MjData) -> bool:
        """Whether the planned move has finished within tolerance."""

    @property
    def moving(self) -> bool:
        """Whether a planned move is still running."""


def add_socket(body: mujoco.MjsBody, name: str, mouth: np.ndarray, rot: np.ndarray) -> None:
    """Add the socket tool to ``body``: its bars (collision on the manipulation bit only) and
    a site ``name`` at its mouth with z along the tool axis.

    Args:
        body: The arm's last link.
        name: Site name (geoms get ``name`` + ``_bar{i}``).
        mouth: Mouth centre in the body frame (m).
        rot: Rotation (columns x, y, z) of the tip frame in the body frame; z points out.
    """
    z = rot[:, 2]
    for i in range(SOCKET_BARS):
        a = 2 * math.pi * i / SOCKET_BARS
        c = mouth + SOCKET_RING * (math.cos(a) * rot[:, 0] + math.sin(a) * rot[:, 1])
        body.add_geom(
            name=f"{name}_bar{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[*(c - SOCKET_LENGTH * z), *c], size=[SOCKET_BAR, 0, 0],
            # Massless: the tool's weight is in the arm's datasheet mass, and an arm with it
            # moves exactly as one without it.
            mass=0.0, rgba=[0.9, 0.5, 0.1, 1.0],
            contype=MANIPULATION_BIT, conaffinity=MANIPULATION_BIT, friction=[0.3, 0.005, 0.0001])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
    body.add_site(name=name, pos=list(mouth), quat=list(quat), size=[0.006, 0, 0],
                  rgba=[1, 0.6, 0.1, 1])


def tip_rotation(inward: np.ndarray) -> np.ndarray:
    """Tip orientation (columns x, y, z) with z along ``inward`` and x as near world-down as
    it can be (for a vertical panel: the tool level, its x straight down)."""
    z = inward / np.linalg.norm(inward)
    down = np.array([0.0, 0.0, -1.0])
    x = down - z * float(down @ z)
    if np.linalg.norm(x) < 1e-6:  # a panel facing up or down
        x = np.array([1.0, 0.0, 0.0]) - z * z[0]
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _pose(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = pos
    return t


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class FixtureWork:
    """Turn one valve closed or press one button, driving ``arm``'s tool tip.

    Call :meth:`step` every control tick before the arm writes its actuators.

    Attributes:
        fixture: The valve or button.
        phase: ``approach``, ``engage``, ``work``, ``retract``, ``done`` or ``failed``.
        failure: Why it failed (one line), or None.
        t_start: Sim time the work began; ``t_done`` when the joint read done (or None).
    """

    def __init__(self, fixture: Fixture) -> None:
        self.fixture = fixture
        self.phase = "start"
        self.failure: str | None = None
        self.t_start: float | None = None
        self.t_done: float | None = None
        self._t_last = 0.0
        self._best = -math.inf
        self._t_progress = 0.0
        self._ref = 0.0  # valve: reference angle (rad); button: reference depth (m)
        self._line: tuple[np.ndarray, np.ndarray, float] | None = None
        self._r_static = np.eye(3)
        self._centre = np.zeros(3)
        self._rot = np.eye(3)
        self._interrupted = False
        self._t_short: float | None = None  # approach: since when the arm holds short
        self.replans = 0

    def interrupt(self, arm: ToolArm, data: mujoco.MjData) -> None:
        """Stop the work for another command: pull the tool straight out first if it is on
        the handle (a socket yanked sideways off a knob drags the robot after it — a Spot
        interrupted mid-turn fell), then end as failed ``interrupted``."""
        if self.finished:
            return
        if self.phase in ("engage", "work"):
            start = arm.tip_pose(data)[:3, 3]
            out = -self.fixture.inward(data) * (STANDOFF + KNOB_LENGTH)
            self._line = (start, out, float(data.time))
            self.phase = "retract"
            self._interrupted = True
        elif self.phase != "retract":
            self._fail(f"{self.fixture.kind} {self.fixture.key}: interrupted")

    @property
    def finished(self) -> bool:
        """Whether the work is over (done or failed)."""
        return self.phase in ("done", "failed")

    @property
    def ok(self) -> bool:
        """Whether the fixture read done and the tool is back out."""
        return self.phase == "done"

    # --- geometry ----------------------------------------------------------------------
    def _valve_point(self, angle: float, depth: float) -> np.ndarray:
        """World point on the knob's circle at wheel ``angle``, ``depth`` in front of the
        wheel's plane (positive toward the front)."""
        r = self.fixture.radius
        local = np.array([r * math.cos(angle), r * math.sin(angle), -depth])
        return self._centre + self._r_static @ local

    def _fail(self, why: str) -> None:
        self.phase = "failed"
        self.failure = why

    # --- the routine ---------------------------------------------------------------------
    def step(self, arm: ToolArm, data: mujoco.MjData, dt: float) -> None:
        """Advance the work one control tick of ``dt`` seconds."""
        f = self.fixture
        now = float(data.time)
        if self.phase == "start":
            self.t_start = now
            self._t_progress = now
            self._centre = f.centre(data)
            self._rot = tip_rotation(f.inward(data))
            if f.done(data):
                self.t_done = now
                self.phase = "done"  # already closed / pressed: nothing to do
                return
            if f.kind == "valve":
                # The wheel's frame without its turned angle: fixed while the wheel turns.
                self._r_static = f.frame(data) @ _rot_z(-f.position(data))
            if not arm.plan_tip(data, _pose(self._rot, self._standoff(arm, data))):
                self._fail(f"{f.kind} {f.key} is out of the arm's reach")
                return
            self.phase = "approach"
            return
        if self.phase == "approach":
            if arm.move_done(data):
                start = arm.tip_pose(data)[:3, 3]
                self._line = (start, self._engaged(arm, data) - start, now)
                self.phase = "engage"
                return
            if arm.moving:
                self._t_short = None
                return
            if self._t_short is None:
                self._t_short = now
            elif now - self._t_short >= APPROACH_REPLAN_S:
                self._t_short = None
                self.replans += 1
                if self.replans > APPROACH_REPLANS or not arm.plan_tip(
                        data, _pose(self._rot, self._standoff(arm, data))):
                    self._fail(f"{f.kind} {f.key}: the arm did not settle at the stand-off")
            return
        if self.phase == "engage":
            if self._follow_line(arm, data, now):
                self.phase = "work"
                self._ref = f.position(data)
                self._best = self._ref
                self._t_progress = now
            return
        if self.phase == "work":
            if f.done(data):
                self.t_done = now
                start = arm.tip_pose(data)[:3, 3]
                out = -f.inward(data) * (STANDOFF + KNOB_LENGTH)
                self._line = (start, out, now)
                self.phase = "retract"
                return
            q = f.position(data)
            step = (PROGRESS_VALVE if f.kind == "valve" else PROGRESS_BUTTON)
            if q > self._best + step:
                self._best = q
                self._t_progress = now
            elif now - self._t_progress > STALL_S:
                self._fail(f"{f.kind} {f.key} stalled at {q:.3f} "
                           f"({'rad' if f.kind == 'valve' else 'm'}); goal {f.goal:.3f}")
                return
            target = self._work_point(arm, data, q, dt)
            if not arm.track_tip(data, _pose(self._rot, target)):
                self._fail(f"{f.kind} {f.key}: the tool left the arm's reach while working")
            return
        if self.phase == "retract" and self._follow_line(arm, data, now):
            if self._interrupted:
                self._fail(f"{f.kind} {f.key}: interrupted")
            else:
                self.phase = "done"

    def _standoff(self, arm: ToolArm, data: mujoco.MjData) -> np.ndarray:
        f = self.fixture
        if f.kind == "valve":
            return self._valve_point(f.position(data), KNOB_LENGTH + STANDOFF)
        return data.site_xpos[f.site] - f.inward(data) * STANDOFF

    def _engaged(self, arm: ToolArm, data: mujoco.MjData) -> np.ndarray:
        f = self.fixture
        if f.kind == "valve":
            return self._valve_point(f.position(data), ENGAGE_DEPTH)
        # Button: the socket's rim (its bars' round ends) just touching the cap's face.
        return data.site_xpos[f.site] - f.inward(data) * arm.tip_radius

    def _work_point(self, arm: ToolArm, data: mujoco.MjData, q: float, dt: float) -> np.ndarray:
        f = self.fixture
        if f.kind == "valve":
            # Track the circle: the reference runs at the rim speed but never more than
            # LEAD ahead of the knob, nor past the seat.
            lead = LEAD / f.radius
            rate = RIM_SPEED * arm.work_speed / f.radius
            self._ref = min(self._ref + rate * dt, q + lead, f.goal + 2 * lead)
            self._ref = max(self._ref, q)
            return self._valve_point(self._ref, ENGAGE_DEPTH)
        self._ref = min(self._ref + PRESS_SPEED * arm.work_speed * dt, q + PRESS_LEAD)
        inward = f.inward(data)
        face = data.site_xpos[f.site] + inward * (self._ref - q)  # the cap's face at ref
        return face - inward * arm.tip_radius

    def _follow_line(self, arm: ToolArm, data: mujoco.MjData, now: float) -> bool:
        """Track the tip along the current straight line; True once at its end."""
        start, delta, t0 = self._line
        length = float(np.linalg.norm(delta))
        speed = LINEAR_SPEED * arm.work_speed
        s = 1.0 if length < 1e-9 else min(1.0, (now - t0) * speed / length)
        if not arm.track_tip(data, _pose(self._rot, start + s * delta)):
            self._fail(f"{self.fixture.kind} {self.fixture.key}: the line left the arm's reach")
            return False
        return s >= 1.0


class FixtureWorkArm:
    """What an arm that runs :class:`FixtureWork` shares (the UR10's and the Spot Arm's
    controllers): their work and move state, interrupting work under way (the tool comes
    out first) and the tool tip's world pose. Needs the attributes declared below on the
    instance (``_tip`` is the tool site's id)."""

    _work: FixtureWork | None
    _retreat: FixtureWork | None
    _retreat_started: bool
    _tip: int
    _pending: tuple | None
    _reached: bool
    _failure: str | None
    _moving: bool
    _goal_stowed: bool

    @property
    def work(self) -> FixtureWork | None:
        """The valve or button work under way or last finished, or None."""
        return self._work

    @property
    def failure(self) -> str | None:
        """Why the last fixture work (or move) failed (one line), or None."""
        if self._work is not None and self._work.failure is not None:
            return self._work.failure
        return self._failure

    @property
    def moving(self) -> bool:
        """Whether a planned move is still running."""
        return self._moving

    @property
    def stowed(self) -> bool:
        """Whether the arm holds the stowed pose (goal stowed, move finished)."""
        return self._goal_stowed and not self._moving and self._pending is None

    def _command(self, pending: tuple) -> None:
        """Take a new command (solved on the next step): not reached, no failure, and work
        under way pulls its tool out first."""
        self._pending = pending
        self._reached = False
        self._interrupt()
        self._failure = None

    def _interrupt(self) -> None:
        """A new command: work under way pulls its tool out first (see FixtureWork.interrupt)."""
        if self._work is not None and not self._work.finished:
            self._retreat = self._work
            self._retreat_started = False
        self._work = None

    def _step_retreat(self, data: mujoco.MjData, dt: float) -> None:
        """Pull an interrupted work's tool out; the next command starts once it is out."""
        if self._retreat is None:
            return
        if not self._retreat_started:
            self._retreat.interrupt(self, data)  # type: ignore[arg-type]
            self._retreat_started = True
        if not self._retreat.finished:
            self._retreat.step(self, data, dt)  # type: ignore[arg-type]
        if self._retreat.finished:
            self._retreat = None

    def tip_pose(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 world pose of the tool tip site (z along the tool axis)."""
        t = np.eye(4)
        t[:3, :3] = data.site_xmat[self._tip].reshape(3, 3)
        t[:3, 3] = data.site_xpos[self._tip]
        return t


def valve_torque_limit(kind: str) -> float:
    """The stiffest valve (running torque, N m) a robot kind's arm is trusted to close.

    Each kind declares it with its capabilities (``Capabilities.valve_torque_nm``, the
    figure its valve tests measured); 0 for a kind without an arm that turns valves.
    Mission control sizes valve tasks to the team with it.
    """
    from robots import registry

    return registry.capabilities(kind).valve_torque_nm
