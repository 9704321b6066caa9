"""The ``turn_valve`` / ``press_button`` behaviours: their steps, where they stand, and that
they finish only when the arm reports the joint verified (no timed wait), give up when it
never does, and give up at once on a robot without an arm."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from autonomy.agent import AgentConfig
from autonomy.behaviours import DEFAULT_BEHAVIOURS, ArmTo, Execution, Face, GoTo, make_behaviour
from autonomy.behaviours.valve import (
    GIVE_UP_BASE_S,
    SETTLE_TOL_M,
    Manipulate,
    Settle,
    give_up_after,
    stand_off,
)
from autonomy.messages import Command, Observation
from autonomy.navigator import NavStatus
from autonomy.tasks import Task, kind_names
from autonomy.utility import Weights

ARENA = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)])


def _config(arm: bool = True) -> AgentConfig:
    return AgentConfig("spot", top_speed=1.0, top_yaw_rate=1.0, type_values={"valve": 50.0},
                       weights=Weights(), base=(1.0, 1.0), arena=ARENA,
                       map_bounds=(0, 0, 20, 20), explorer=False, detect_rocks=False, arm=arm)


class FakeRobot:
    """A BehaviourContext whose navigation and turning arrive at once; records the rest."""

    robot_id = "spot"

    def __init__(self, task: Task, arm: bool = True) -> None:
        self.task = task
        self.config = _config(arm)
        self.blocked = 0
        self.sent: list[tuple[str, dict]] = []
        self.events: list[str] = []
        self.outcome: tuple[str, str | bool] | None = None

    def navigate(self, obs, goal, tol):
        return Command(), NavStatus.ARRIVED

    def clear_path(self) -> None:
        pass

    def face(self, obs, point):
        return Command(), True

    def send_to_mission_control(self, channel: str, payload: bytes) -> None:
        self.sent.append((channel, json.loads(payload)))

    def event(self, now: float, kind: str, text: str) -> None:
        self.events.append(text)

    def begin_work(self) -> None:
        pass

    def finish(self, now: float, ok: bool = True) -> None:
        self.outcome = ("finished", ok)

    def give_up(self, now: float, why: str) -> None:
        self.outcome = ("gave up", why)


def _task(kind: str = "valve", **params) -> Task:
    return Task("mc:1", kind, 8.0, 10.0, "mc", params)


def test_the_kinds_and_their_behaviours_are_registered() -> None:
    assert {"valve", "button"} <= set(kind_names())
    assert DEFAULT_BEHAVIOURS["valve"] == "turn_valve"
    assert DEFAULT_BEHAVIOURS["button"] == "press_button"


@pytest.mark.parametrize("name, pose", [("turn_valve", "turn_valve"), ("press_button", "press_button")])
def test_steps_stow_stand_off_face_work_stow(name: str, pose: str) -> None:
    task = _task("valve" if name == "turn_valve" else "button", normal=math.pi, standoff=0.9)
    steps = make_behaviour(name).build(task, Observation(0.0, 2.0, 10.0, 0.0), _config())
    assert [type(s).__name__ for s in steps] == ["ArmTo", "GoTo", "Settle", "Face", "Manipulate",
                                                 "ArmTo", "_Report"]
    assert isinstance(steps[0], ArmTo) and steps[0].pose == "stowed"
    assert isinstance(steps[1], GoTo) and steps[1].goal == pytest.approx((7.1, 10.0))
    assert isinstance(steps[2], Settle) and steps[2].goal == pytest.approx((7.1, 10.0))
    assert isinstance(steps[3], Face) and steps[3].point == (8.0, 10.0)
    assert isinstance(steps[4], Manipulate) and steps[4].pose == pose


def test_stand_off_follows_the_panel_normal_else_the_approach() -> None:
    obs = Observation(0.0, 8.0, 2.0, 0.0)  # the robot comes from below (-y)
    assert stand_off(_task(normal=math.pi / 2), obs) == pytest.approx((8.0, 11.0))
    assert stand_off(_task(), obs) == pytest.approx((8.0, 9.0))  # along its approach


def test_each_arm_stands_where_its_valve_tests_work_the_panel() -> None:
    obs = Observation(0.0, 8.0, 2.0, 0.0)
    # The wheel 8 cm out of the plate: the Husky's base 1.2 m from the face, Spot's 0.95 m.
    t = _task(normal=math.pi / 2, proud=0.08)
    assert stand_off(t, obs, "husky") == pytest.approx((8.0, 10.0 + 1.2 - 0.08))
    assert stand_off(t, obs, "spot_arm") == pytest.approx((8.0, 10.0 + 0.95 - 0.08))
    # A task's own stand-off wins; an unknown kind keeps the default.
    assert stand_off(_task(normal=math.pi / 2, standoff=0.5), obs, "husky") == pytest.approx(
        (8.0, 10.5))
    assert stand_off(t, obs, "rover") == pytest.approx((8.0, 11.0))


def _run(ctx: FakeRobot, arm_reached_after: float | None, seconds: float = 200.0):
    """Run the execution at 4 Hz; the arm reports reached ``arm_reached_after`` s after the
    fixture command first came (None: never). Returns the commands' arm poses by time."""
    beh = make_behaviour("turn_valve" if ctx.task.kind == "valve" else "press_button")
    ex = Execution.start(ctx.task, beh, Observation(0.0, 2.0, 10.0, 0.0), ctx)
    asked: dict[float, str | None] = {}
    t_cmd = None
    t = 0.0
    while ctx.outcome is None and t < seconds:
        reached = True
        if t_cmd is not None and (arm_reached_after is None or t - t_cmd < arm_reached_after):
            reached = False
        cmd = ex.step(Observation(t, 7.0, 10.0, 0.0, arm_reached=reached))
        pose = cmd.arm.pose if cmd.arm is not None else None
        if pose == "turn_valve" or pose == "press_button":
            t_cmd = t if t_cmd is None else t_cmd
        asked[t] = pose
        t += 0.25
    return asked


def test_it_finishes_only_once_the_arm_reports_the_joint_verified() -> None:
    ctx = FakeRobot(_task(turns=2.0))
    asked = _run(ctx, arm_reached_after=37.0)
    work = [t for t, p in asked.items() if p == "turn_valve"]
    assert work and work[-1] - work[0] >= 36.5  # held the command until the arm said so
    assert ctx.outcome == ("finished", True)
    assert ctx.sent[-1][0] == "result"
    result = ctx.sent[-1][1]
    assert result["kind"] == "valve" and result["verified"] is True and result["task"] == "mc:1"
    assert result["work_s"] == pytest.approx(37.0, abs=0.6)
    assert any("verified by its joint" in e for e in ctx.events)


def test_it_gives_up_when_the_joint_never_verifies() -> None:
    ctx = FakeRobot(_task(turns=1.0))
    _run(ctx, arm_reached_after=None)
    assert ctx.outcome is not None and ctx.outcome[0] == "gave up"
    assert "turn_valve: not verified after" in ctx.outcome[1]
    assert not ctx.sent  # nothing reported as done
    assert give_up_after(_task(turns=1.0)) > GIVE_UP_BASE_S
    assert give_up_after(_task("button")) == GIVE_UP_BASE_S


def test_a_robot_without_an_arm_gives_it_up_at_once() -> None:
    ctx = FakeRobot(_task(), arm=False)
    asked = _run(ctx, arm_reached_after=0.0, seconds=2.0)
    assert ctx.outcome == ("gave up", "no arm")
    assert all(p is None for p in asked.values())


@pytest.mark.parametrize("legged", [True, False])
def test_settle_closes_the_gap_the_follower_leaves_at_the_stand_off(legged: bool) -> None:
    # The follower stops 0.3 m out; the robot here is 0.19 m short along its heading (+y,
    # facing the panel) and 0.13 m aside. Legged: it steps onto the stand-off; wheeled:
    # it closes the distance along its heading and leaves the sideways part.
    ctx = FakeRobot(_task())
    ctx.config = dataclasses.replace(ctx.config, legged=legged)
    goal = (11.2, 12.4)
    st = Settle(goal)
    x, y, yaw, t = 11.33, 12.21, math.pi / 2, 0.0
    st.t0 = 0.0
    while (cmd := st.step(ctx, Observation(t, x, y, yaw))) is not None and t < 30.0:
        assert math.hypot(cmd.vx, cmd.vy) <= 0.15 + 1e-9  # slow
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * 0.25
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * 0.25
        t += 0.25
    assert t < 12.0  # done, not timed out
    assert abs(y - goal[1]) <= SETTLE_TOL_M
    if legged:
        assert math.hypot(x - goal[0], y - goal[1]) <= SETTLE_TOL_M
    else:
        assert x == pytest.approx(11.33, abs=1e-6)
