"""TurnClearance: no turning in place with a rock inside the body's sweep."""

from __future__ import annotations

import math

import numpy as np

from autonomy.mapping import GridMap
from autonomy.messages import Observation
from autonomy.navigator import TurnClearance


def _map_with_rock(x: float, y: float) -> GridMap:
    g = GridMap.from_bounds((-5.0, -5.0, 5.0, 5.0))
    g.cost[:] = 1.0
    xs = g.spec.origin[0] + (np.arange(g.spec.shape[1]) + 0.5) * g.spec.resolution
    ys = g.spec.origin[1] + (np.arange(g.spec.shape[0]) + 0.5) * g.spec.resolution
    X, Y = np.meshgrid(xs, ys)
    g.cost[np.hypot(X - x, Y - y) < 0.3] = np.inf
    return g


def _obs(yaw: float) -> Observation:
    return Observation(now=0.0, x=0.0, y=0.0, yaw=yaw, speed=0.0, battery=1.0, health=1.0)


def test_a_rock_behind_turns_a_spin_into_a_step_away() -> None:
    tc = TurnClearance(_map_with_rock(-0.5, 0.0))  # behind a robot facing +x
    vx, vy, wz = tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8)
    assert vx > 0.2 and abs(vy) < 0.1  # forward, away from the rock
    assert abs(wz) <= TurnClearance.KEEP_WZ


def test_a_rock_to_the_left_steps_right_in_the_body_frame() -> None:
    tc = TurnClearance(_map_with_rock(0.0, 0.5))  # world +y
    # Facing +y: the rock is ahead-on; facing +x it is on the left: step right (vy < 0).
    vx, vy, wz = tc(_obs(0.0), np.zeros(2), 0.1, 0.0, -0.6)
    assert vy < -0.2 and abs(vx) < 0.1
    vx, vy, _ = tc(_obs(math.pi / 2), np.zeros(2), 0.1, 0.0, -0.6)
    assert vx < -0.2  # rock dead ahead of a robot facing +y: back off


def test_clear_ground_or_walking_turns_are_left_alone() -> None:
    tc = TurnClearance(_map_with_rock(3.0, 3.0))
    assert tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8) == (0.0, 0.0, 0.8)
    tc = TurnClearance(_map_with_rock(-0.5, 0.0))
    assert tc(_obs(0.0), np.zeros(2), 1.0, 0.0, 0.8) == (1.0, 0.0, 0.8)  # walking on
    assert tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.1) == (0.0, 0.0, 0.1)  # barely turning


def test_another_robot_beside_turns_a_spin_into_a_step_away() -> None:
    """The map leaves robots out: lidar returns from one parked 0.5 m to the left count."""
    tc = TurnClearance(_map_with_rock(3.0, 3.0))
    husky = np.array([[0.0, 0.45], [0.05, 0.5], [-0.05, 0.5]])  # world +y, robot facing +x
    vx, vy, wz = tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.6, husky)
    assert vy < -0.2 and abs(vx) < 0.1 and abs(wz) <= TurnClearance.KEEP_WZ
    far = husky + np.array([0.0, 1.0])
    assert tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.6, far) == (0.0, 0.0, 0.6)


def test_indoors_another_robot_in_the_sweep_stops_the_turn() -> None:
    tc = TurnClearance(_map_with_rock(3.0, 3.0))  # nothing on the map nearby
    other = np.array([[0.0, 0.9], [0.1, 0.95]])  # a robot's returns 0.9 m on the left
    # Outdoors (the 0.75 m guard) the turn goes on as before.
    assert tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8, other) == (0.0, 0.0, 0.8)
    tc.movers_m, tc.hold_turn_near_movers = 1.0, True  # what indoor.turn_guard_m sets
    vx, vy, wz = tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8, other)
    assert wz == 0.0 and vy < -0.2  # no turn; a step to the right, away from it
    far = np.array([[0.0, 1.5]])
    assert tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8, far) == (0.0, 0.0, 0.8)


def _map_with_wall_at_y(y: float) -> GridMap:
    g = GridMap.from_bounds((-5.0, -5.0, 5.0, 5.0))
    g.cost[:] = 1.0
    ys = g.spec.origin[1] + (np.arange(g.spec.shape[0]) + 0.5) * g.spec.resolution
    g.cost[ys < y, :] = np.inf  # everything south of y is wall
    return g


def test_a_step_away_from_a_robot_is_not_a_step_into_a_wall() -> None:
    # ENRICH seed 4 at 411-416 s: ANYmal stepped away from a passing Husky for 1.5 m,
    # into the corridor wall on its other side, and fell.
    tc = TurnClearance(_map_with_wall_at_y(-0.6))  # wall 0.6 m on the right of +x
    robot_left = np.array([[0.0, 0.5], [0.05, 0.55]])
    vx, vy, wz = tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8, robot_left)
    assert (vx, vy) == (0.0, 0.0) and abs(wz) <= TurnClearance.KEEP_WZ
    # With the wall farther off than a step's probes the step away is taken.
    tc = TurnClearance(_map_with_wall_at_y(-1.0))
    vx, vy, _ = tc(_obs(0.0), np.zeros(2), 0.0, 0.0, 0.8, robot_left)
    assert vy < -0.2


def test_way_clear_probes_the_body_edge_and_a_stride_beyond() -> None:
    from autonomy.navigator import way_clear

    g = _map_with_wall_at_y(-0.6)
    assert not way_clear(g, np.zeros(2), -math.pi / 2)  # toward the wall
    assert way_clear(g, np.zeros(2), math.pi / 2)  # away from it
    assert way_clear(g, np.zeros(2), 0.0)  # along it, 0.6 m off (the probes reach 0.33 m aside)
