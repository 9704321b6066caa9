"""An idle robot does not stand in a doorway: it walks out of the doorway's keep-clear box.

ENRICH seed 1's drain: ANYmal's messages left as its link came back in the entry doorway,
it stood there idle, and the Husky's way to mission control's coverage ended stuck behind
it with 23 messages queued. Point robot, integrated at the decision rate on a flat, fully
observed square.
"""

from __future__ import annotations

import math

import numpy as np

from autonomy.agent import Observation
from autonomy.mapping import points_in_boxes
from autonomy.navigator import DOORWAY_CLEAR_M
from tests.autonomy.test_tracked_avoidance import _agent, _flat_scan

#: A door sill across x = 8 (a wall along y), 2.4 m wide, as the slow zone the agent gets.
SILL = (7.85, 8.8, 8.15, 11.2, 0.3)


def _idle(start: tuple[float, float, float], zones: tuple, seconds: float = 20.0) -> tuple[float, float]:
    a = _agent("r0", start[:2], 1.0)
    a.navigator.slow_zones = np.array(zones, float).reshape(-1, 5)
    x, y, yaw = start
    dt = 0.25
    for k in range(int(seconds / dt)):
        obs = Observation(k * dt, x, y, yaw, scan_points=_flat_scan() if k == 0 else None,
                          sensor_origin=np.array([x, y, 0.5]) if k == 0 else None)
        a.perceive(obs)
        if k == 0:
            a.share.refresh_local()
        cmd = a.decide(obs)  # no task: the idle path
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt
    return x, y


def test_an_idle_robot_walks_out_of_a_doorway_to_its_own_side() -> None:
    box = np.array(SILL[:4]) + np.array([-1.0, -1.0, 1.0, 1.0]) * DOORWAY_CLEAR_M
    x, y = _idle((7.77, 10.0, math.pi), (SILL,))
    assert not points_in_boxes(np.array([[x, y]]), box[None, :])[0].any()
    assert x < 7.85  # out on the side it stood on, not through the doorway
    x, y = _idle((8.4, 10.0, 0.0), (SILL,))
    assert x > 8.15 and not points_in_boxes(np.array([[x, y]]), box[None, :])[0].any()


def test_an_idle_robot_away_from_doorways_stands_still() -> None:
    assert _idle((3.0, 10.0, 0.0), (SILL,), seconds=5.0) == (3.0, 10.0)
    assert _idle((7.77, 10.0, 0.0), (), seconds=5.0) == (7.77, 10.0)  # outdoors: no zones
