"""The summary's stance slips (missions/slips.py) and science rocks first seen (t80)."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from autonomy.mapping import GridSpec
from missions.evaluation import CoverageTracker, science_seen
from missions.slips import SLIP_M, StanceSlips
from worlds.terrain import Rock


def _block_on_slope(friction: float, degrees: float = 20.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A 10 kg block (one 'foot', a leaf body) resting on a plane tilted ``degrees``."""
    # Seated on the plane: its centre half its height along the plane's normal.
    n = np.array([0.0, -np.sin(np.radians(degrees)), np.cos(np.radians(degrees))]) * 0.05
    xml = f"""
    <mujoco><option timestep="0.002"/>
      <worldbody>
        <geom name="ground" type="plane" size="20 20 0.1" euler="{degrees} 0 0" friction="{friction} 0.005 0.0001"/>
        <body name="bot/base" pos="{n[0]} {n[1]} {n[2]}" euler="{degrees} 0 0">
          <freejoint/><geom type="box" size="0.1 0.1 0.05" mass="10" friction="{friction} 0.005 0.0001"/>
        </body>
      </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def _count(friction: float, fallen: bool = False, seconds: float = 1.0) -> int:
    model, data = _block_on_slope(friction)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "bot/base")
    slips = StanceSlips(model, "bot/", base)
    steps = int(round(0.1 / model.opt.timestep))
    for _ in range(int(seconds / 0.1)):
        mujoco.mj_step(model, data, steps)
        slips.update(model, data, fallen)
    return slips.count


def test_a_loaded_foot_sliding_down_a_slope_is_one_slip_and_a_gripping_one_none() -> None:
    assert _count(friction=1.0) == 0  # tan 20° = 0.36 < 1: it holds
    # μ 0.3 < tan 20°: it slides while loaded, one stance episode, one slip (not one a sample).
    assert _count(friction=0.3) == 1
    # Nothing counts while the robot is down.
    assert _count(friction=0.3, fallen=True) == 0


def test_the_slip_distance_is_the_threshold() -> None:
    model, data = _block_on_slope(0.3)
    slips = StanceSlips(model, "bot/", mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "bot/base"))
    for _ in range(10):
        mujoco.mj_step(model, data, 50)
        slips.update(model, data, False)
    assert slips.count == 1 and slips.slides[0] > SLIP_M


def test_science_rocks_first_seen_and_t80() -> None:
    spec = GridSpec((0.0, 0.0), 0.2, (50, 50))
    arena = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    cov = CoverageTracker(spec, arena)
    rocks = [Rock((1.0 + 2 * i, 5.0, 0.0), 0.3, science=True) for i in range(5)]
    rocks.append(Rock((5.0, 1.0, 0.0), 0.3, science=False))  # not a science rock
    rocks.append(Rock((50.0, 50.0, 0.0), 0.3, science=True))  # outside the arena
    cx, _cy = spec.centers()
    for t, x_max in ((10.0, 2.0), (20.0, 4.0), (30.0, 6.0), (40.0, 8.0), (50.0, 10.0)):
        cov.update(t, [cx < x_max], [True])
    rec = SimpleNamespace(coverage=cov, world=SimpleNamespace(rocks=rocks))
    s = science_seen(rec)
    assert s["science_targets"] == 5 and s["science_seen"] == 5
    # Rock i (x = 1 + 2i, radius 0.3) is first seen when the seen edge passes x - 0.5.
    assert s["t80_science_s"] == pytest.approx(40.0)
    assert s["science_median_first_seen_s"] == pytest.approx(30.0)
    cov2 = CoverageTracker(spec, arena)
    cov2.update(10.0, [cx < 2.0], [True])
    s2 = science_seen(SimpleNamespace(coverage=cov2, world=SimpleNamespace(rocks=rocks)))
    assert s2["science_seen"] == 1 and s2["t80_science_s"] is None
