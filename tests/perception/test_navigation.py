"""Navigation round other robots: a robot held back by another plans a detour round it.

A point robot integrates the agent's velocity goals (no physics: the point is the decision,
not the gait); the map is a flat, fully observed square, and another robot stands on the
straight line to the goal. The map leaves robots out, so the path runs through it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import autonomy.agent as agent_mod
from autonomy.agent import AgentConfig, Observation, RobotAgent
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


def _drive(a: RobotAgent, goal: tuple[float, float], other: np.ndarray, seconds: float
           ) -> tuple[bool, float]:
    """Drive a point robot to ``goal``; returns (arrived, closest approach to ``other``)."""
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
        cmd, status = a.navigate(obs, goal, 0.3)
        if status == "arrived":
            return True, closest
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt
        closest = min(closest, math.hypot(x - other[0], y - other[1]))
    return False, closest


def test_robot_in_the_way_is_passed_by_a_detour() -> None:
    a = _agent()
    arrived, closest = _drive(a, (16.0, 10.0), np.array([8.0, 10.0]), 60.0)
    assert arrived and a.detours >= 1
    assert closest >= 0.8  # went round it, not through it


def test_without_detours_the_robot_waits_behind_the_other(monkeypatch: pytest.MonkeyPatch) -> None:
    # The reference: the same scene with the detour switched off never gets there — this is
    # the mutual wait that froze both explorers for 90 s in the ESRIC mission.
    monkeypatch.setattr(agent_mod, "MOVER_DETOUR_AFTER_S", math.inf)
    a = _agent()
    arrived, _ = _drive(a, (16.0, 10.0), np.array([8.0, 10.0]), 60.0)
    assert not arrived and a.detours == 0
