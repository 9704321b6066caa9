"""A still sensor with nobody in range skips its scan; anything that changes the view scans."""

from __future__ import annotations

import mujoco
import pytest

from missions.runner import STILL_MAX_AGE_S, STILL_MOVE_M, Mission, RunOptions
from missions.scenario import load_scenario


@pytest.fixture()
def mission(tmp_path):
    return Mission(load_scenario("esric"), RunOptions(duration_s=1.0, record=False, out_dir=tmp_path))


def _move(m: Mission, name: str, dx: float) -> None:
    h = m.scene.robot(name)
    m.scene.data.qpos[h.qpos_adr] += dx
    mujoco.mj_forward(m.scene.model, m.scene.data)


def test_still_sensor_skips_only_while_nothing_could_differ(mission) -> None:
    m = mission
    robot = next(r for r in m.robots if r.name == "husky")
    husky = robot.sim

    def scan(sensor, t, which):
        return husky._scan(sensor, t, which, m._others(robot))
    assert scan(husky.lidar, 0.0, "lidar") is not None
    # Spot and ANYmal start within the lidar's range: they may move, so it scans.
    assert scan(husky.lidar, 1.0, "lidar") is not None
    _move(m, "spot", 30.0)
    _move(m, "anymal", 30.0)
    before = m.sensing.skipped
    assert scan(husky.lidar, 2.0, "lidar") is None
    assert m.sensing.skipped == before + 1
    assert len(husky.movers) == 0
    # Each sensor keeps its own last pose: the body cameras scan on their first call.
    assert scan(husky.near, 2.0, "near") is not None
    # Moving more than STILL_MOVE_M, a new lidar object (a fault) or age: scans again.
    _move(m, "husky", 2 * STILL_MOVE_M)
    assert scan(husky.lidar, 3.0, "lidar") is not None
    assert scan(husky.lidar, 4.0, "lidar") is None
    m._lidar_fault("husky", "lidar_noise")
    assert scan(husky.lidar, 5.0, "lidar") is not None
    assert scan(husky.lidar, 5.0 + STILL_MAX_AGE_S + 0.1, "lidar") is not None
    # Another robot coming within range brings the scans back.
    _move(m, "spot", -30.0)
    assert scan(husky.lidar, 16.0, "lidar") is not None
