"""Self-righting in physics: a knocked-down quadruped stands again, from its belly, its sides
and its back; one whose legs are too weak gives up."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robots.quadruped.recovery import SelfRighting
from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import make_world


def _scene(kind: str):
    scene = build_scene(make_world("flat", 0), [Placement(kind, kind, 0.0, 0.0, 0.0)])
    return scene, scene.robots[0]


def _run(scene, handle, seconds: float, goal=(0.0, 0.0, 0.0), push=None) -> Runner:
    runner = Runner(scene)
    t_end = scene.data.time + seconds

    def tick(t: float) -> None:
        handle.controller.set_goal(*goal)
        f = np.zeros(6)
        if push is not None and push[0] <= t < push[1]:
            f[:3] = push[2]
        scene.data.xfrc_applied[handle.base_body] = f

    runner.every("goal", runner.control_dt, tick)
    runner.run(t_end - scene.data.time)
    return runner


@pytest.mark.parametrize("kind", ["spot", "anymal"])
def test_knocked_flat_it_stands_again_and_walks(kind: str) -> None:
    scene, h = _scene(kind)
    c = h.controller
    # A 2.5 kN shove down on the back for 0.3 s folds the legs: the belly hits the ground.
    _run(scene, h, 3.0, push=(1.0, 1.3, (0.0, 0.0, -2500.0)))
    assert c.falls == 1 and c.fallen
    _run(scene, h, 20.0)
    assert not c.fallen and c.recoveries == 1 and not c.gave_up
    z = scene.data.xpos[h.base_body][2]
    assert z > 0.85 * h.capabilities.stand_height
    # And it walks on: 0.5 m/s for 4 s carries it more than a metre.
    x0 = scene.data.xpos[h.base_body][0]
    _run(scene, h, 4.0, goal=(0.5, 0.0, 0.0))
    assert scene.data.xpos[h.base_body][0] - x0 > 1.0
    assert not c.fallen


def _on_its_back(scene, h, z: float) -> None:
    d = scene.data
    d.qpos[h.qpos_adr + 2] = z
    d.qpos[h.qpos_adr + 3 : h.qpos_adr + 7] = [0.0, 1.0, 0.0, 0.0]  # rolled 180° about x
    mujoco.mj_forward(scene.model, d)


def test_with_its_legs_too_weak_it_gives_up_on_its_back_after_its_tries() -> None:
    """Spot on its back with every joint at a tenth of its torque (an actuator fault): the
    legs cannot lift their own weight, let alone the body's, so every try fails and it says
    so after ``max_tries``."""
    from sim.faults import weaken_actuators

    scene, h = _scene("spot")
    c = h.controller
    assert len(weaken_actuators(scene.model, "spot/", "", 0.9)) == 12
    _on_its_back(scene, h, 0.25)
    _run(scene, h, 1.0)
    assert c.fallen and c.recovering
    _run(scene, h, 40.0)
    assert c.gave_up and c.fallen and not c.recovering
    assert c._righting.tries == c._righting.params.max_tries
    assert c._righting.state == SelfRighting.FAILED
    assert c.recoveries == 0


def test_without_self_righting_it_holds_forever() -> None:
    from robots.quadruped.trot import TrotController
    from robots.spot.constants import DIMS, GAIT

    scene, h = _scene("spot")
    m, d = scene.model, scene.data
    c = TrotController(m, "spot/", DIMS, GAIT, None, None)
    c.reset(m, d)
    h.controller = c
    d.qpos[h.qpos_adr + 3 : h.qpos_adr + 7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]
    mujoco.mj_forward(m, d)
    _run(scene, h, 0.1)
    acts = [a for a in range(m.nu) if m.actuator(a).name.startswith("spot/")]
    hold = d.ctrl[acts].copy()
    _run(scene, h, 5.0)
    np.testing.assert_array_equal(d.ctrl[acts], hold)
    assert c.fallen and c.gave_up and c.recoveries == 0


def test_lunar_gravity_stretches_the_gait_and_spot_walks() -> None:
    from robots.quadruped.trot import adapt_to_gravity
    from robots.spot.constants import GAIT
    from sim.drive import Segment, drive, tracking_stats

    moon = adapt_to_gravity(GAIT, 1.62)
    assert moon.period_slow == pytest.approx(2.0 * GAIT.period_slow)  # Froude, capped at 2×
    assert moon.max_speed == pytest.approx(GAIT.max_speed / 2.0)
    assert adapt_to_gravity(GAIT, 9.81) is GAIT
    res = drive(make_world("flat", 0), "spot", [Segment(0.0, 0.6, 0.0, 0.0)], 14.0,
                start=(-9.0, 0.0, 0.0), gravity=1.62)
    assert res.fell_at is None
    assert tracking_stats(res, settle=4.0)["mean"]["vx"] == pytest.approx(0.6, rel=0.05)


@pytest.mark.parametrize(("kind", "side"), [
    ("spot", 1.0),
    ("spot", -1.0),
    ("anymal", 1.0),
    ("anymal", -1.0),
], ids=["spot-left", "spot-right", "anymal-left", "anymal-right"])
def test_pushed_over_onto_its_side_it_stands_again_within_20_s(kind: str, side: float) -> None:
    """A shove at the body's side rolls the standing robot onto its side (the push is real
    physics, applied as an external force); it rolls to its belly and stands again. ``side``
    +1 shoves it towards its left (+y), -1 towards its right."""
    scene, h, down_at, up_at, tilted = _shove(kind, side, 900.0, 200.0, 0.0)
    c = h.controller
    d = scene.data
    assert down_at is not None and tilted > 70.0, "the push did not knock it onto its side"
    assert c.falls == 1
    assert up_at is not None and up_at - down_at <= 20.0, f"still down {d.time - down_at:.1f} s after the push"
    assert c.recoveries == 1 and not c.gave_up
    rot = d.xmat[h.base_body].reshape(3, 3)
    assert rot[2, 2] > math.cos(math.radians(20.0))
    assert d.xpos[h.base_body][2] > 0.8 * h.capabilities.stand_height  # flat ground at z = 0


@pytest.mark.parametrize(("kind", "z"), [("spot", 0.25), ("anymal", 0.3)])
def test_on_its_back_it_rolls_over_and_stands_within_20_s(kind: str, z: float) -> None:
    """Dropped on its back, it rolls over onto its belly and stands again in physics:
    ANYmal's legs swing to one side (their weight tips it off its back) and its phased side
    roll brings it onto its belly; Spot's phased roll (weight shift, the lower side's knees
    kick, then it stands on its legs upside down and topples over) takes it from its back
    over a side onto its belly."""
    scene, h = _scene(kind)
    c = h.controller
    d = scene.data
    _on_its_back(scene, h, z)
    _run(scene, h, 0.5)
    assert c.fallen and c.recovering
    down_at = d.time
    up_at = None
    while d.time < down_at + 20.0 and up_at is None:
        _run(scene, h, 0.1)
        if not c.fallen:
            up_at = d.time
    assert up_at is not None, "still down 20 s after landing on its back"
    assert c.recoveries == 1 and not c.gave_up
    rot = d.xmat[h.base_body].reshape(3, 3)
    assert rot[2, 2] > math.cos(math.radians(20.0))
    assert d.xpos[h.base_body][2] > 0.8 * h.capabilities.stand_height


def _shove(kind: str, side: float, force: float, torque: float, yaw: float):
    """Shove the robot, standing 1 s at heading ``yaw``, sideways (``side`` +1: to its left)
    with ``force`` N plus ``torque`` N·m of roll about its long axis for 0.25 s (real
    physics, an external force), then run 22 s.

    Returns:
        The scene, the robot, when it fell and when it was up again (None: never), and its
        largest tilt, deg.
    """
    scene = build_scene(make_world("flat", 0), [Placement(kind, kind, 0.0, 0.0, yaw)])
    h = scene.robots[0]
    c = h.controller
    d = scene.data
    _run(scene, h, 1.0)
    t0 = d.time
    cy, sy = math.cos(yaw), math.sin(yaw)
    runner = Runner(scene)

    def tick(t: float) -> None:
        c.set_goal(0.0, 0.0, 0.0)
        f = np.zeros(6)
        if t0 <= t < t0 + 0.25:
            f[:3] = (-sy * force * side, cy * force * side, 0.0)
            f[3:] = (-torque * side * cy, -torque * side * sy, 0.0)
        d.xfrc_applied[h.base_body] = f

    runner.every("push", runner.control_dt, tick)
    down_at = up_at = None
    tilted = 0.0
    while d.time < t0 + 22.0:
        runner.run(0.05)
        rot = d.xmat[h.base_body].reshape(3, 3)
        tilted = max(tilted, math.degrees(math.acos(min(1.0, rot[2, 2]))))
        if down_at is None and c.fallen:
            down_at = d.time
        if down_at is not None and up_at is None and not c.fallen:
            up_at = d.time
    d.xfrc_applied[h.base_body] = 0.0
    return scene, h, down_at, up_at, tilted


@pytest.mark.slow
def test_spot_shoved_over_24_ways_stands_again_in_most() -> None:
    """Spot shoved over 24 ways (720/900/1080 N sideways plus 160/200/240 N·m of roll for
    0.25 s, both directions, headings 0, 0.5, 1 and 1.5 rad) is up again within 20 s in 18
    (the swing-back and lever moves it had before its phased roll: 8); the misses land with
    their feet wedged in the heightfield (docs/design.md §4.5)."""
    def up_within_20_s(side: float, force: float, torque: float, yaw: float) -> bool:
        _scene_, _h, down_at, up_at, _tilt = _shove("spot", side, force, torque, yaw)
        return down_at is not None and up_at is not None and up_at - down_at <= 20.0

    ups = sum(up_within_20_s(side, force, torque, yaw)
              for side in (1.0, -1.0)
              for force, torque in ((720.0, 160.0), (900.0, 200.0), (1080.0, 240.0))
              for yaw in (0.0, 0.5, 1.0, 1.5))
    assert ups >= 16, f"up again in {ups} of 24"
