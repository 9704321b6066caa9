"""Path follower on a kinematic unicycle."""

from __future__ import annotations

import numpy as np
import pytest

from autonomy.follower import BLOCKED, FOLLOWING, REACHED, FollowerConfig, PathFollower


def drive(
    follower: PathFollower,
    pose: tuple[float, float, float],
    t_end: float,
    dt: float = 0.1,
    cost: float = 1.0,
    stuck: bool = False,
) -> tuple[np.ndarray, list, float]:
    """Integrate a unicycle under the follower's commands; returns (pose, commands, time)."""
    x, y, yaw = pose
    cmds = []
    t = 0.0
    while t < t_end:
        cmd = follower.step(t, np.array([x, y]), yaw, cost)
        cmds.append(cmd)
        if cmd.status in (REACHED, BLOCKED):
            break
        if not stuck:
            x += cmd.vx * np.cos(yaw) * dt
            y += cmd.vx * np.sin(yaw) * dt
            yaw += cmd.wz * dt
        t += dt
    return np.array([x, y, yaw]), cmds, t


def test_converges_along_an_l_shaped_path() -> None:
    cfg = FollowerConfig(top_speed=1.2, top_yaw_rate=1.0)
    f = PathFollower(cfg)
    path = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 5.0]])
    f.set_path(path, 0.0)
    pose, cmds, t = drive(f, (0.0, 0.3, 0.0), 60.0)
    assert cmds[-1].status == REACHED
    assert np.linalg.norm(pose[:2] - path[-1]) <= cfg.goal_tolerance + 1e-9
    assert t < 11.0 / cfg.top_speed * 1.8  # close to the 11 m path at top speed
    assert max(c.vx for c in cmds) <= cfg.top_speed + 1e-9
    assert max(abs(c.wz) for c in cmds) <= cfg.top_yaw_rate + 1e-9
    assert all(c.vy == 0.0 for c in cmds)


def test_turns_in_place_when_the_path_is_behind() -> None:
    f = PathFollower(FollowerConfig())
    f.set_path(np.array([[0.0, 0.0], [-5.0, 0.0]]), 0.0)
    cmd = f.step(0.0, np.array([0.0, 0.0]), 0.0)
    assert cmd.vx == 0.0 and abs(cmd.wz) == pytest.approx(1.0)
    pose, cmds, _ = drive(f, (0.0, 0.0, 0.0), 30.0)
    assert cmds[-1].status == REACHED and pose[0] < -4.5


def test_slows_on_rough_ground_and_near_the_goal() -> None:
    f = PathFollower(FollowerConfig(top_speed=1.0))
    f.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]), 0.0)
    flat = f.step(0.0, np.array([0.0, 0.0]), 0.0, ground_cost=1.0)
    rough = f.step(0.1, np.array([0.0, 0.0]), 0.0, ground_cost=2.5)
    assert flat.vx == pytest.approx(1.0)
    assert rough.vx == pytest.approx(0.4)
    near = f.step(0.2, np.array([9.4, 0.0]), 0.0)
    assert 0.0 < near.vx < 0.5 and near.status == FOLLOWING


def test_reports_blocked_after_no_progress() -> None:
    f = PathFollower(FollowerConfig(blocked_time=30.0))
    f.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]), 0.0)
    _, cmds, t = drive(f, (0.0, 0.0, 0.0), 60.0, stuck=True)
    assert cmds[-1].status == BLOCKED
    assert 30.0 <= t <= 31.0
    assert all(c.status == FOLLOWING for c in cmds[:-1])


def test_progress_resets_the_blocked_timer() -> None:
    f = PathFollower(FollowerConfig(blocked_time=5.0, top_speed=0.5))
    f.set_path(np.array([[0.0, 0.0], [20.0, 0.0]]), 0.0)
    _, cmds, t = drive(f, (0.0, 0.0, 0.0), 45.0)
    assert cmds[-1].status == REACHED  # slow but steady is never "blocked"
    assert t > 30.0
