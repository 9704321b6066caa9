"""Standing still, a stance that lets the body creep over is planted again (re-stance).

Traced in ENRICH seed 4: Spot with its arm stopped in mid-turn, stood idle 115 s while its
roll crept from -3° to -11° (its lightly loaded feet slid under the legs' sideways push),
then tipped over. The same stop on flat ground: 1.8 s of 0.3 m/s sideways while turning at
-0.6 rad/s, then a zero goal.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import make_world


class _Standing:
    """Spot with its arm on flat ground, stopped in mid-turn as in the ENRICH trace."""

    def __init__(self, restance_tilt_deg: float | None) -> None:
        self.scene = build_scene(make_world("flat", 0),
                                 [Placement("spot_arm", "spot_arm", 0.0, 0.0, 0.0)])
        self.h = self.scene.robots[0]
        self.c = self.h.controller
        if restance_tilt_deg is not None:
            self.c.trot.params = dataclasses.replace(self.c.trot.params,
                                                     restance_tilt_deg=restance_tilt_deg)
        self.runner = Runner(self.scene)
        self.goal = [0.0, 0.0, 0.0]
        self.runner.every("goal", self.runner.control_dt, lambda t: self.c.set_goal(*self.goal))
        self.runner.run(1.0)
        self.goal[:] = (0.0, 0.3, -0.6)
        self.runner.run(1.8)
        self.goal[:] = (0.0, 0.0, 0.0)

    def stand(self, seconds: float) -> list[float]:
        """Roll every 0.5 s while standing, deg."""
        d = self.scene.data
        rolls = []
        for _ in range(int(round(seconds / 0.5))):
            self.runner.run(0.5)
            rot = d.xmat[self.h.base_body].reshape(3, 3)
            rolls.append(math.degrees(math.atan2(rot[2, 1], rot[2, 2])))
        return rolls


@pytest.mark.slow
def test_without_re_stance_the_stance_creeps_over() -> None:
    # The fault the re-stance is for: with it off the roll keeps growing (5° at the stop,
    # past 8° within 100 s; Spot with its arm in ENRICH tipped over at 11°) while the legs'
    # set points stay constant.
    s = _Standing(90.0)
    rolls = s.stand(100.0)
    assert s.c.trot.restances == 0
    assert abs(rolls[-1]) > 8.0 and abs(rolls[-1]) > abs(rolls[10]) + 2.0


def test_a_creeping_stance_is_planted_again_and_holds() -> None:
    s = _Standing(None)  # Spot's own setting: 4° off, grown 2° since the stance settled
    rolls = s.stand(90.0)
    c = s.c
    assert not c.fallen
    assert c.trot.restances >= 1
    # After the steps in place the body stands near level and stays so (no more creep),
    # without stepping again.
    n = c.trot.restances
    more = s.stand(40.0)
    assert c.trot.restances == n and not c.fallen
    assert max(abs(r) for r in more) < 3.0
    assert abs(more[-1] - more[0]) < 0.5
    assert abs(more[-1]) < abs(max(rolls, key=abs)) - 3.0
