"""The Husky's tipping check: the arm out near the support edge is pulled in."""

from __future__ import annotations

from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import make_world


def _husky():
    scene = build_scene(make_world("flat", 0), [Placement("husky", "husky", 0.0, 0.0, 0.0)])
    h = scene.robots[0]
    runner = Runner(scene)
    runner.run(1.0)
    return scene, h.controller, runner


def test_grinding_ahead_on_flat_ground_keeps_its_margin() -> None:
    scene, c, runner = _husky()
    assert c.support_margin(scene.data) > 0.2  # stowed: the centre of mass near the middle
    c.arm.move_named("grind", (1.2, 0.0, 0.0))
    runner.run(6.0)
    assert c.arm.reached and not c.arm.stowed
    assert c.tip_margin < c.support_margin(scene.data) < 0.15
    assert c.tip_stops == 0


def test_too_little_margin_stows_the_arm_and_keeps_it_stowed() -> None:
    scene, c, runner = _husky()
    c.tip_margin = 0.15  # as if the ground ate 6 cm of the margin (a downhill reach)
    c.arm.move_named("grind", (1.2, 0.0, 0.0))
    runner.run(8.0)
    assert c.tip_stops == 1
    assert c.arm.stow_commanded
    c.arm.move_named("grind", (1.2, 0.0, 0.0))  # asked again without moving: refused
    runner.run(4.0)
    assert c.arm.stowed and c.tip_stops == 1
    assert c.support_margin(scene.data) > 0.2
