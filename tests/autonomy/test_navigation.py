"""Navigation round other robots: a robot held back by another plans a detour round it.

A point robot integrates the agent's velocity goals (no physics: the point is the decision,
not the gait); the map is a flat, fully observed square, and another robot stands on the
straight line to the goal. The map leaves robots out, so the path runs through it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import autonomy.navigator as nav_mod
from autonomy.agent import AgentConfig, Observation, RobotAgent
from autonomy.navigator import NavStatus
from autonomy.network import LinkParams, SimNetwork
from autonomy.utility import Weights


def _agent() -> RobotAgent:
    arena = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)])
    cfg = AgentConfig("spot", top_speed=1.0, top_yaw_rate=1.0, type_values={"exploration": 30.0},
                      weights=Weights(), base=(1.0, 1.0), arena=arena, map_bounds=(0, 0, 20, 20),
                      explorer=False, detect_rocks=False)
    net = SimNetwork(LinkParams(), np.random.default_rng(0))
    return RobotAgent(cfg, net.add_node("spot", (2.0, 10.0)))


def _flat_scan() -> np.ndarray:
    g = np.arange(0.1, 20.0, 0.1)
    xx, yy = np.meshgrid(g, g)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


def _drive(a: RobotAgent, goal: tuple[float, float], other: np.ndarray, seconds: float,
           passing: list | None = None) -> tuple[bool, float]:
    """Drive a point robot to ``goal``; returns (arrived, closest approach to ``other``).

    ``passing`` collects the robot's y while it is beside ``other`` (|x − x_other| < 0.5).
    """
    x, y, yaw, dt = 2.0, 10.0, 0.0, 0.1
    pts = _flat_scan()
    closest = math.inf
    for k in range(int(seconds / dt)):
        now = k * dt
        obs = Observation(now, x, y, yaw, movers=other[None, :],
                          scan_points=pts if k == 0 else None,
                          sensor_origin=np.array([x, y, 0.5]) if k == 0 else None)
        a.perceive(obs)
        if k == 0:
            a.share.refresh_local()
        a.path_cost.now = now
        cmd, status = a.navigator.navigate(obs, goal, 0.3)
        if status == NavStatus.ARRIVED:
            return True, closest
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt
        closest = min(closest, math.hypot(x - other[0], y - other[1]))
        if passing is not None and abs(x - other[0]) < 0.5:
            passing.append(y)
    return False, closest


def test_robot_in_the_way_is_passed_by_a_detour() -> None:
    a = _agent()
    beside: list[float] = []
    arrived, closest = _drive(a, (16.0, 10.0), np.array([8.0, 10.0]), 60.0, beside)
    assert arrived and a.detours >= 1
    assert closest >= 0.8  # went round it, not through it
    assert beside and max(beside) < 10.0  # on its right (heading +x, right is -y): keep right


def test_without_detours_the_robot_waits_behind_the_other(monkeypatch: pytest.MonkeyPatch) -> None:
    # The reference: the same scene with the detour switched off never gets there — this is
    # the mutual wait that froze both explorers for 90 s in the ESRIC mission.
    monkeypatch.setattr(nav_mod, "MOVER_DETOUR_AFTER_S", math.inf)
    monkeypatch.setattr(nav_mod, "STUCK_AFTER_S", math.inf)  # its own fallback, also off
    a = _agent()
    arrived, _ = _drive(a, (16.0, 10.0), np.array([8.0, 10.0]), 60.0)
    assert not arrived and a.detours == 0


def _rock_scan(center: tuple[float, float], half: float, height: float) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, 0.05)
    xx, yy = np.meshgrid(g + center[0], g + center[1])
    top = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, height)])
    flat = _flat_scan()
    keep = (np.abs(flat[:, 0] - center[0]) > half + 0.05) | (np.abs(flat[:, 1] - center[1]) > half + 0.05)
    return np.vstack([flat[keep], top])


def _drift_drive(a: RobotAgent, goal: tuple[float, float], rock: tuple[float, float],
                 seconds: float) -> float:
    """Drive with a lateral drift to the right (a trot slipping in turns); returns the
    closest approach of the base centre to the rock's centre."""
    x, y, yaw, dt = 2.0, 10.0, 0.0, 0.1
    pts = _rock_scan(rock, 0.25, 0.5)
    closest = math.inf
    for k in range(int(seconds / dt)):
        now = k * dt
        scan = k % 10 == 0  # a scan a second from where the robot stands (5 m range)
        obs = Observation(now, x, y, yaw, scan_points=pts if scan else None,
                          sensor_origin=np.array([x, y, 0.5]) if scan else None)
        a.perceive(obs)
        if scan:
            a.share.refresh_local()
        a.path_cost.now = now
        cmd, status = a.navigator.navigate(obs, goal, 0.3)
        if status == NavStatus.ARRIVED:
            break
        yaw += cmd.wz * dt
        drift = 0.6 * cmd.vx  # metres sideways per metre forward, to the right
        x += (cmd.vx * math.cos(yaw) + drift * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) - drift * math.cos(yaw)) * dt
        closest = min(closest, math.hypot(x - rock[0], y - rock[1]))
    return closest


def test_robot_drifting_toward_a_rock_steers_off_it(monkeypatch: pytest.MonkeyPatch) -> None:
    # A 0.5 m block 0.8 m right of the straight line: the path clears it by the inflation
    # margin, the drift carries the body toward it; the probe fan must keep the body off.
    rock = (8.0, 9.2)
    with_fan = _drift_drive(_agent(), (16.0, 10.0), rock, 40.0)
    monkeypatch.setattr(nav_mod, "OBSTACLE_FAN_OFF_WITHIN_M", math.inf)
    without = _drift_drive(_agent(), (16.0, 10.0), rock, 40.0)
    assert with_fan >= 0.6  # the body (half-width ~0.25 m) stays off the 0.5 m block
    assert without < 0.45  # the reference, fan off, drifts onto it


def test_a_robot_that_gets_nowhere_backs_out_and_avoids_the_spot() -> None:
    # The body does not move whatever is commanded (trotting in place on a slope it cannot
    # climb): after STUCK_AFTER_S of trying, the robot reports stuck, walks backwards for
    # ESCAPE_S, and its next path keeps the trap's disc clear.
    a = _agent()
    pts = _flat_scan()
    x, y, yaw = 8.0, 10.0, 0.0
    cmds = []
    for k in range(int(40.0 / 0.1)):
        now = k * 0.1
        obs = Observation(now, x, y, yaw, scan_points=pts if k == 0 else None,
                          sensor_origin=np.array([x, y, 0.5]) if k == 0 else None)
        a.perceive(obs)
        if k == 0:
            a.share.refresh_local()
        a.path_cost.now = now
        cmds.append((now, *a.navigator.navigate(obs, (16.0, 10.0), 0.3)))
    assert a.stuck_events == 1
    t_stuck = next(t for t, _c, st in cmds if st == NavStatus.STUCK)
    assert nav_mod.STUCK_AFTER_S <= t_stuck <= nav_mod.STUCK_AFTER_S + 1.0
    backing = [c.vx for t, c, _ in cmds if t_stuck < t < t_stuck + nav_mod.ESCAPE_S - 0.2]
    assert backing and all(v < 0 for v in backing)
    # Planned from just outside the trap, the path goes round the spot where it stood.
    path = a.path_cost.plan(np.array([6.5, 10.0]), np.array([16.0, 10.0]),
                            keep_out=a.navigator.keep_outs(t_stuck + 1.0))
    dense = np.concatenate([np.linspace(p, q, 30) for p, q in zip(path[:-1], path[1:], strict=True)])
    assert np.hypot(dense[:, 0] - 8.0, dense[:, 1] - 10.0).min() >= nav_mod.TRAP_RADIUS_M - 0.2


def test_the_speed_is_capped_in_a_slow_zone_and_just_before_it() -> None:
    a = _agent()
    nav = a.navigator
    obs = Observation(0.0, 0.0, 0.0, 0.0)
    assert nav._slow_zone_cap(obs, np.zeros(2), 1.2) == 1.2  # no zones: untouched
    nav.slow_zones = np.array([[0.3, -1.0, 1.0, 1.0, 0.5]])  # a sill 0.3-1.0 m ahead
    assert nav._slow_zone_cap(obs, np.zeros(2), 1.2) == 0.5  # 0.5 m ahead is in it
    behind = Observation(0.0, 0.0, 0.0, math.pi)
    assert nav._slow_zone_cap(behind, np.zeros(2), 1.2) == 1.2  # walking away from it
