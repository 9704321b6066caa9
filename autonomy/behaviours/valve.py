"""``turn_valve`` and ``press_button``: close a handwheel valve or press a button with the arm.

For the task kinds ``valve`` and ``button`` (registered in ``autonomy/tasks.py``). A task's position is the
fixture's (x, y) in plan view; its params may say where to stand:

* ``normal`` — the panel's facing, rad (the direction its face looks): the robot stands on
  that side, ``standoff`` metres out, facing the panel. Without it the robot stands off
  along its own line of approach;
* ``standoff`` — m from the fixture to the robot's base (default: the robot kind's
  distance to the plate's face, :data:`FACE_STANDOFF`, less ``proud``, how far the fixture
  stands out of the face; else :data:`STANDOFF`);
* ``turns`` — the valve's turns to close, for the give-up time only.

Steps: stow the arm, go to the stand-off, settle on it (:class:`Settle`: the path follower
counts a goal reached 0.3 m out, and a Husky 0.19 m further from the panel than its
stand-off never closed the coolant valve), face the fixture, then the manipulation itself —
one arm command (``ArmPose("turn_valve", (x, y))``) held until the robot's arm reports it
reached, which for this pose means *the valve's joint read closed* (the button's read
pressed) and the tool is back out (``robots/manipulation.py``); no time is waited. Then
stow, and send the verified result to mission control.

A robot without an arm gives the task up at once; work that does not verify within
:func:`give_up_after` (the arm failed: out of reach, stalled) is given up, so another robot
may take it.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

import numpy as np

from autonomy.behaviours.base import (
    ARM_SETTLE_S,
    RESULT_CHANNEL,
    ArmTo,
    Behaviour,
    BehaviourContext,
    Face,
    GoTo,
    Step,
    approach,
    register_behaviour,
    xy,
)
from autonomy.messages import ArmPose, Command, Observation
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig

#: m, fixture to the robot's base when the task says nothing (a panel 0.9-1.1 m ahead is in
#: reach of both the Spot Arm and the Husky's UR10).
STANDOFF = 1.0
#: m, the robot's base to the panel's face by robot kind: where its arm's valve tests stand
#: (tests/robots/test_valves.py: the Husky 1.2 m from the face, the knob circle in the
#: UR10's sweet spot; tests/robots/test_spot_arm.py: Spot 0.95 m, the knob circle 0.6-0.8 m
#: from the arm's shoulder, inside its 0.984 m reach).
FACE_STANDOFF = {"husky": 1.2, "spot_arm": 0.95}
#: s, the manipulation's give-up time: the approach and the retreat ...
GIVE_UP_BASE_S = 40.0
#: ... plus this per turn of a valve (the slowest arm turns one in ~12 s).
GIVE_UP_PER_TURN_S = 20.0

#: Arm pose (``ArmPose.pose``) and result kind per behaviour.
_WORK = {"turn_valve": ("turn_valve", "valve"), "press_button": ("press_button", "button")}


def give_up_after(task: Task) -> float:
    """Seconds of manipulation after which an unverified task is given up."""
    turns = float(task.params.get("turns", 4.0)) if task.kind == "valve" else 0.0
    return GIVE_UP_BASE_S + GIVE_UP_PER_TURN_S * max(turns, 0.0)


def stand_off(task: Task, obs: Observation, kind: str = "") -> tuple[float, float]:
    """Where the robot (of ``kind``) stands to work the fixture (see the module docstring)."""
    p, u, _ = approach(task, obs)
    if "standoff" in task.params:
        d = float(task.params["standoff"])
    elif kind in FACE_STANDOFF:
        d = FACE_STANDOFF[kind] - float(task.params.get("proud", 0.0))
    else:
        d = STANDOFF
    if "normal" in task.params:
        n = float(task.params["normal"])
        return xy(p + d * np.array([math.cos(n), math.sin(n)]))
    return xy(p - d * u)


#: m, how close :class:`Settle` brings the base to the stand-off; m/s, its top speed; s,
#: how long it may try.
SETTLE_TOL_M = 0.05
SETTLE_SPEED = 0.15
SETTLE_S = 12.0


class Settle(Step):
    """Close the last decimetres to the stand-off ``goal`` by a slow straight move (the
    navigator's follower stops within 0.3 m of a path's end). A legged robot steps there
    in its body frame; a wheeled one only along its heading (it faced the panel coming
    in). Over within ``SETTLE_TOL_M``, or after ``SETTLE_S``."""

    def __init__(self, goal: tuple[float, float]) -> None:
        super().__init__()
        self.goal = goal

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        dx, dy = self.goal[0] - obs.x, self.goal[1] - obs.y
        c, s = math.cos(obs.yaw), math.sin(obs.yaw)
        bx, by = c * dx + s * dy, -s * dx + c * dy
        if not ctx.config.legged:
            by = 0.0
        dist = math.hypot(bx, by)
        if dist <= SETTLE_TOL_M or obs.now - self.t0 > SETTLE_S:
            return None
        v = min(SETTLE_SPEED, 0.8 * dist) / dist
        return Command(vx=v * bx, vy=v * by)


class Manipulate(Step):
    """Hold one fixture arm command until the arm reports the joint verified.

    Attributes:
        pose: ``turn_valve`` or ``press_button``.
        point: The fixture's (x, y).
        limit: Seconds after which it gives the task up.
        verified: Whether the arm reported the joint done.
        work_s: Seconds from the command to the arm's report (None before it).
    """

    def __init__(self, pose: str, point: tuple[float, float], limit: float) -> None:
        super().__init__()
        self.pose = pose
        self.point = point
        self.limit = limit
        self.verified = False
        self.work_s: float | None = None

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        dt = obs.now - self.t0
        if dt >= ARM_SETTLE_S and obs.arm_reached:
            self.verified = True
            self.work_s = dt
            return None
        if dt > self.limit:
            ctx.give_up(obs.now, f"{self.pose}: not verified after {self.limit:.0f} s")
            return Command()
        return Command(arm=ArmPose(self.pose, self.point))


class _Report(Step):
    """Send the verified result to mission control once."""

    def __init__(self, kind: str, work: Manipulate) -> None:
        super().__init__()
        self.kind = kind
        self.work = work

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        t = ctx.task
        ctx.send_to_mission_control(RESULT_CHANNEL, json.dumps(
            {"task": t.id, "kind": self.kind, "x": t.x, "y": t.y,
             "verified": self.work.verified, "work_s": self.work.work_s}).encode())
        ctx.event(obs.now, self.kind, f"{ctx.robot_id} {'closed' if self.kind == 'valve' else 'pressed'} "
                  f"{self.kind} {t.id}, verified by its joint")
        return None


class _NoArm(Step):
    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        ctx.give_up(obs.now, "no arm")
        return Command()


class FixtureBehaviour(Behaviour):
    """Stow, stand off, face, turn / press until the joint says so, stow, report."""

    #: ``turn_valve`` or ``press_button`` (set by the subclasses).
    work = ""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        if not config.arm:
            return [_NoArm()]
        pose, kind = _WORK[self.work]
        point = (float(task.x), float(task.y))
        work = Manipulate(pose, point, give_up_after(task))
        stand = stand_off(task, obs, config.kind)
        return [
            ArmTo("stowed"),
            GoTo(stand, tol=0.15),
            Settle(stand),
            Face(point),
            work,
            ArmTo("stowed"),
            _Report(kind, work),
        ]


class TurnValve(FixtureBehaviour):
    """Close the valve at the task (its joint reads closed)."""

    work = "turn_valve"


class PressButton(FixtureBehaviour):
    """Press the button at the task (its joint reads pressed)."""

    work = "press_button"


register_behaviour("turn_valve", TurnValve, builtin=True)
register_behaviour("press_button", PressButton, builtin=True)
