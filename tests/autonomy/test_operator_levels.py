"""Levels of autonomy on the robot's side: an operator's velocity goals over the
mission-control link drive the robot (its task released, its planner paused, stopping short
of what its own map shows), and the planner takes the robot back when the goal ends; an
operator's assignment reserves the task for the named robot."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np

from autonomy.agent import AgentConfig, Observation, RobotAgent
from autonomy.connectivity import TELEOP_CHANNEL
from autonomy.network import LinkParams, SimNetwork
from autonomy.taskdb import TaskDB
from autonomy.tasks import Stage
from autonomy.utility import Weights
from missions.operators import OperatorActions
from missions.scenario import OperatorAction

ARENA = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)])


def _agent() -> RobotAgent:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0, bandwidth_Bps=1e6),
                     LinkParams(latency_s=0.0, bandwidth_Bps=1e6))
    cfg = AgentConfig("husky", top_speed=1.0, top_yaw_rate=1.0, type_values={"ground_analysis": 20.0},
                      weights=Weights(), base=(1.0, 1.0), arena=ARENA, map_bounds=(0, 0, 20, 20),
                      explorer=False, detect_rocks=False, task_sources=())
    return RobotAgent(cfg, net.add_node("husky", (2.0, 10.0)))


def _scan(wall_x: float | None = None) -> np.ndarray:
    g = np.arange(0.1, 20.0, 0.1)
    xx, yy = np.meshgrid(g, g)
    pts = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
    if wall_x is None:
        return pts
    ys, zs = np.meshgrid(np.arange(8.0, 12.0, 0.05), np.arange(0.0, 1.5, 0.05))
    wall = np.column_stack([np.full(ys.size, wall_x), ys.ravel(), zs.ravel()])
    return np.vstack([pts[np.abs(pts[:, 0] - wall_x) > 0.3], wall])


def _see(a: RobotAgent, now: float, x: float, y: float, wall_x: float | None = None) -> None:
    a.perceive(Observation(now, x, y, 0.0, scan_points=_scan(wall_x),
                           sensor_origin=np.array([x, y, 0.5])))
    a.share.refresh_local()


def _teleop(a: RobotAgent, vx: float, wz: float, until: float) -> None:
    a.node.app_inbox.append(("mc", TELEOP_CHANNEL, json.dumps(
        {"vx": vx, "vy": 0.0, "wz": wz, "until": until}).encode()))


def test_teleop_drives_the_robot_and_the_planner_takes_it_back_after() -> None:
    a = _agent()
    _see(a, 0.0, 2.0, 10.0)
    task = a.node.create_task("ground_analysis", (15.0, 10.0), {}, 30.0)
    x, y, yaw, t, dt = 2.0, 10.0, 0.0, 0.25, 0.25
    for _ in range(8):  # the planner takes the task and the robot heads for it
        cmd = a.decide(Observation(t, x, y, yaw))
        t += dt
    assert a.execution is not None and a.execution.task.id == task.id
    assert cmd.vx > 0.0
    _teleop(a, 0.4, -0.3, until=t + 3.0)
    a.perceive(Observation(t, x, y, yaw))
    cmds = []
    while t < 4.9:
        cmds.append(a.decide(Observation(t, x, y, yaw)))
        t += dt
        assert a.execution is None and a.node.planner is None  # paused while driven
    assert all((c.vx, c.vy, c.wz) == (0.4, 0.0, -0.3) for c in cmds)
    # Its task went back to the team (re-opened, no longer its claim).
    assert a.node.db.get(task.id).owner != "husky"
    while t < 6.0:  # the goal ended: the planner takes the robot back, to the same task
        cmd = a.decide(Observation(t, x, y, yaw))
        t += dt
    assert a.node.planner is not None
    assert a.execution is not None and a.execution.task.id == task.id
    assert any("released by the operator" in e.text for e in a.report().events or ())


def test_teleop_is_assisted_it_stops_short_of_an_obstacle_on_its_own_map() -> None:
    a = _agent()
    _see(a, 0.0, 2.0, 10.0, wall_x=2.8)  # a wall 0.8 m ahead
    _teleop(a, 0.5, 0.2, until=10.0)
    a.perceive(Observation(0.25, 2.0, 10.0, 0.0))
    cmd = a.decide(Observation(0.5, 2.0, 10.0, 0.0))
    assert (cmd.vx, cmd.vy) == (0.0, 0.0) and cmd.wz == 0.2  # it turns, it does not drive in
    cmd = a.decide(Observation(0.75, 2.0, 10.0, math.pi))  # facing away from the wall
    assert cmd.vx == 0.5


def _mc() -> SimpleNamespace:
    db = TaskDB("mc")
    lines: list[str] = []
    sent: list[tuple[str, str, bytes]] = []
    return SimpleNamespace(
        db=db, create_task=lambda kind, pos, params, duration: db.create_task(kind, pos, params,
                                                                              duration),
        log=lambda t, kind, text: lines.append(text), lines=lines,
        node=SimpleNamespace(send_app=lambda dst, ch, p: sent.append((dst, ch, p))), sent=sent)


def test_an_operator_assignment_reserves_the_task_for_that_robot_only() -> None:
    mc = _mc()
    old = mc.db.create_task("button", (27.25, 0.42), {"fixture": "pump_panel/button/pump_stop"},
                            10.0)
    acts = OperatorActions([OperatorAction.model_validate(
        {"at_s": 30.0, "assign": {"task": "pump_panel/button/pump_stop", "robot": "spot"}})],
        resolve=lambda name: old.id if name == "pump_panel/button/pump_stop" else None)
    acts.tick(mc, 29.0)
    assert mc.db.get(old.id).stage == Stage.LIVE  # not yet due
    acts.tick(mc, 30.0)
    assert mc.db.get(old.id).stage == Stage.CANCELLED
    new = mc.db.get(acts.assigned[old.id])
    assert new.stage == Stage.LIVE and new.params["robot"] == "spot"
    assert new.params["fixture"] == "pump_panel/button/pump_stop" and (new.x, new.y) == (old.x, old.y)
    # Through the replicas: the other robots' planners never see it as theirs to take.
    for robot, foreign in (("husky", True), ("spot", False)):
        db = TaskDB(robot)
        db.merge_many(mc.db.tasks)
        assert bool(db.foreign[db.slot(new.id)]) is foreign
    acts.tick(mc, 31.0)  # once only
    assert sum(1 for t in mc.db.tasks if t.params.get("robot") == "spot") == 1


def test_a_drive_action_streams_velocity_goals_until_its_end() -> None:
    mc = _mc()
    acts = OperatorActions([OperatorAction.model_validate(
        {"at_s": 10.0, "drive": {"robot": "anymal", "vx": 0.3, "until_s": 13.5}})])
    for t in np.arange(0.0, 20.0, 0.5):
        acts.tick(mc, float(t))
    goals = [json.loads(p) for dst, ch, p in mc.sent if dst == "anymal" and ch == TELEOP_CHANNEL]
    assert [g["sent"] for g in goals] == [10.0, 11.0, 12.0, 13.0]  # once a second
    assert all(g["vx"] == 0.3 and g["until"] == 13.5 for g in goals)
    assert any("released anymal" in s for s in mc.lines)


def test_a_fixture_task_cut_short_stows_the_arm_so_the_body_can_move() -> None:
    # Spot braces and ignores velocity goals while its arm is out: a press cut short (here
    # the operator takes over) must not leave the arm at the panel.
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0, bandwidth_Bps=1e6),
                     LinkParams(latency_s=0.0, bandwidth_Bps=1e6))
    cfg = AgentConfig("spot", top_speed=1.0, top_yaw_rate=1.0, type_values={"button": 40.0},
                      weights=Weights(), base=(1.0, 1.0), arena=ARENA, map_bounds=(0, 0, 20, 20),
                      explorer=False, detect_rocks=False, task_sources=(), arm=True,
                      behaviours={"button": "press_button"}, kind="spot_arm")
    a = RobotAgent(cfg, net.add_node("spot", (2.0, 10.0)))
    _see(a, 0.0, 2.0, 10.0)
    a.node.create_task("button", (5.0, 10.0), {"normal": math.pi, "proud": 0.02}, 10.0)
    x, y, yaw, t, dt = 2.0, 10.0, 0.0, 0.25, 0.25
    poses = []
    for _ in range(200):
        cmd = a.decide(Observation(t, x, y, yaw, arm_reached=False))
        poses.append(cmd.arm.pose if cmd.arm is not None else None)
        if poses[-1] == "press_button":
            break
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt
        t += dt
    assert poses[-1] == "press_button"  # at the panel, pressing
    _teleop(a, 0.0, 0.3, until=t + 5.0)
    a.perceive(Observation(t, x, y, yaw))
    cmd = a.decide(Observation(t + dt, x, y, yaw))
    assert cmd.arm is not None and cmd.arm.pose == "stowed" and cmd.wz == 0.3
    assert a.decide(Observation(t + 2 * dt, x, y, yaw)).arm is None  # once is enough
