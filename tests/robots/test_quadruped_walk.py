"""A few seconds of trotting per robot, in one multi-robot scene like the sim builds."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robots import anymal, spot
from robots.quadruped.trot import TrotController
from worlds.generators import make_world
from worlds.mujoco_terrain import add_terrain

KINDS = {"spot": spot, "anymal": anymal}
CONTROL_EVERY = 5  # physics steps per control tick: 2 ms physics, 100 Hz control


def _scene(world=None) -> tuple[mujoco.MjModel, mujoco.MjData, dict[str, TrotController]]:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    if world is None:
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1], contype=1, conaffinity=1
        )
    else:
        add_terrain(spec, world)
    for i, (kind, mod) in enumerate(KINDS.items()):
        y = 1.5 * i
        z = (0.0 if world is None else world.ground_height(0.0, y)) + mod.CAPABILITIES.stand_height
        frame = spec.worldbody.add_frame(pos=[0.0, y, z + 0.03])
        spec.attach(mod.build_spec(), prefix=f"{kind}/", frame=frame)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    height_fn = None if world is None else world.terrain.height_at
    ctrls = {k: m.make_controller(model, f"{k}/", height_fn) for k, m in KINDS.items()}
    for c in ctrls.values():
        c.reset(model, data)
    return model, data, ctrls


def _yaw(data: mujoco.MjData, model: mujoco.MjModel, kind: str) -> float:
    w, x, y, z = data.xquat[model.body(f"{kind}/base").id]
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _run(model, data, ctrls, goals: dict[str, tuple[float, float, float]], seconds: float):
    """Step the scene; returns per robot the integral of its rate-limited command."""
    for k, g in goals.items():
        ctrls[k].set_goal(*g)
    integral = {k: np.zeros(3) for k in ctrls}
    for _ in range(int(round(seconds / 0.01))):
        for k, c in ctrls.items():
            c.step(model, data)
            integral[k] += c.command * 0.01
        mujoco.mj_step(model, data, CONTROL_EVERY)
    return integral


def test_walks_the_commanded_distance_upright() -> None:
    model, data, ctrls = _scene()
    start = {k: data.xpos[model.body(f"{k}/base").id].copy() for k in KINDS}
    goals = {"spot": (1.0, 0.0, 0.0), "anymal": (0.6, 0.0, 0.0)}
    integral = _run(model, data, ctrls, goals, 4.0)
    for k in KINDS:
        pos = data.xpos[model.body(f"{k}/base").id]
        moved = pos[0] - start[k][0]
        want = integral[k][0]
        assert not ctrls[k].fallen, k
        assert abs(moved - want) < 0.05 * want + 0.05, (k, moved, want)
        assert abs(pos[1] - start[k][1]) < 0.15, k
        assert abs(_yaw(data, model, k)) < 0.15, k
        stand = KINDS[k].CAPABILITIES.stand_height
        assert abs(pos[2] - stand) < 0.06, k


def test_top_speed() -> None:
    model, data, ctrls = _scene()
    _run(model, data, ctrls, {"spot": (1.6, 0, 0), "anymal": (1.0, 0, 0)}, 2.5)
    x0 = {k: data.xpos[model.body(f"{k}/base").id][0] for k in KINDS}
    _run(model, data, ctrls, {}, 2.0)
    for k, top in (("spot", 1.6), ("anymal", 1.0)):
        speed = (data.xpos[model.body(f"{k}/base").id][0] - x0[k]) / 2.0
        assert not ctrls[k].fallen
        assert speed == pytest.approx(top, rel=0.05), k


def test_yaw_rate_command_turns() -> None:
    model, data, ctrls = _scene()
    yaw0 = {k: _yaw(data, model, k) for k in KINDS}
    integral = _run(model, data, ctrls, {k: (0.0, 0.0, 0.5) for k in KINDS}, 4.0)
    for k in KINDS:
        turned = (_yaw(data, model, k) - yaw0[k] + math.pi) % (2 * math.pi) - math.pi
        assert not ctrls[k].fallen
        assert turned == pytest.approx(integral[k][2], rel=0.1), k


def test_stands_still_without_a_goal() -> None:
    model, data, ctrls = _scene()
    start = {k: data.xpos[model.body(f"{k}/base").id].copy() for k in KINDS}
    _run(model, data, ctrls, {}, 2.0)
    for k in KINDS:
        pos = data.xpos[model.body(f"{k}/base").id]
        assert np.linalg.norm(pos[:2] - start[k][:2]) < 0.05
        assert ctrls[k].stance.all()  # no stepping in place
    # And it walks again, then stops again.
    _run(model, data, ctrls, {"spot": (0.5, 0, 0), "anymal": (0.5, 0, 0)}, 2.0)
    assert not ctrls["spot"].stance.all() or not ctrls["anymal"].stance.all()
    _run(model, data, ctrls, {"spot": (0, 0, 0), "anymal": (0, 0, 0)}, 2.0)
    for k in KINDS:
        assert ctrls[k].stance.all() and not ctrls[k].fallen


def test_same_start_same_trajectory_bitwise() -> None:
    runs = []
    for _ in range(2):
        model, data, ctrls = _scene()
        _run(model, data, ctrls, {"spot": (0.8, 0.1, 0.3), "anymal": (0.5, 0.0, -0.2)}, 1.5)
        runs.append((data.qpos.copy(), data.qvel.copy(), data.ctrl.copy()))
    for a, b in zip(runs[0], runs[1], strict=True):
        assert np.array_equal(a, b)


def test_fall_is_reported() -> None:
    model, data, ctrls = _scene()
    _run(model, data, ctrls, {}, 0.2)
    assert not any(c.fallen for c in ctrls.values())
    # Tip Spot over: roll it 90° about its forward axis.
    adr = model.joint("spot/root").qposadr[0]
    data.qpos[adr + 3 : adr + 7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]
    mujoco.mj_forward(model, data)
    _run(model, data, ctrls, {}, 0.05)
    assert ctrls["spot"].fallen
    assert not ctrls["anymal"].fallen
    # Fallen, it stops the gait: while it settles, goal or not, its joint targets are the
    # self-righting's (Spot's phased roll starts from the legs in the standing pose: they
    # go there within half the settle), while ANYmal keeps walking.
    from robots.spot.constants import DIMS as SPOT

    c = ctrls["spot"]
    acts = [a for a in range(model.nu) if model.actuator(a).name.startswith("spot/")]
    _run(model, data, ctrls, {"spot": (1.0, 0.0, 0.5), "anymal": (0.5, 0.0, 0.0)}, 0.9)
    stand = SPOT.stand_angles().T.ravel()
    np.testing.assert_allclose(data.ctrl[acts], stand, atol=1e-9)
    assert c.fallen and c.recovering
    jq = model.jnt_qposadr[model.actuator_trnid[acts, 0]]
    assert np.abs(data.qpos[jq] - stand).max() < 0.6  # the legs follow their targets


def test_walks_over_steps_with_terrain_heights() -> None:
    world = make_world("steps_5cm", 0)
    model, data, ctrls = _scene(world)
    _run(model, data, ctrls, {"spot": (0.8, 0, 0.2), "anymal": (0.6, 0, 0.2)}, 6.0)
    for k in KINDS:
        assert not ctrls[k].fallen, k
