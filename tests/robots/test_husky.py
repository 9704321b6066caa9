"""Husky A200 + UR10: model structure and figures, driving, arm work, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import robots.husky as husky
from robots.base import Capabilities
from robots.husky import constants as C
from robots.husky.skid_steer import HuskyController, SkidSteerController
from robots.ur10 import constants as UR10
from tests.scenes import physics_spec
from worlds.valves import MANIPULATION_BIT

CONTROL_EVERY = 5  # physics steps per control tick: 100 Hz at 2 ms


def _world_spec(terrain: str = "flat") -> tuple[mujoco.MjSpec, object]:
    return physics_spec(terrain)


def _attach(
    spec: mujoco.MjSpec, world, prefix: str, x: float, y: float, yaw: float = 0.0, dz: float = 0.03
) -> None:
    z = world.ground_height(x, y) + husky.CAPABILITIES.stand_height + dz
    frame = spec.worldbody.add_frame(
        pos=[x, y, z], quat=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    )
    spec.attach(husky.build_spec().copy(), prefix=prefix, frame=frame)


def _scene(terrain: str = "flat", yaw: float = 0.0):
    spec, world = _world_spec(terrain)
    _attach(spec, world, "husky/", 0.0, 0.0, yaw)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ctrl = husky.make_controller(model, "husky/")
    ctrl.reset(model, data)
    return model, data, ctrl


def _run(model, data, ctrl, seconds: float, record: list | None = None) -> None:
    for _ in range(int(round(seconds / (CONTROL_EVERY * model.opt.timestep)))):
        ctrl.step(model, data)
        if record is not None:
            record.append((data.time, *ctrl.drive.measured))
        mujoco.mj_step(model, data, CONTROL_EVERY)


def _base(model) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "husky/base")


def _tilt(data, bid: int) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, data.xmat[bid][8]))))


# --- structure and figures ---------------------------------------------------------------
def test_spec_has_one_free_root_body_named_base() -> None:
    spec = husky.build_spec()
    roots = list(spec.worldbody.bodies)
    assert [b.name for b in roots] == ["base"]
    model = spec.compile()
    assert model.jnt_type[model.body_jntadr[1]] == mujoco.mjtJoint.mjJNT_FREE
    assert int(np.sum(model.body_parentid == 0)) == 2  # world + base


def test_attaches_with_prefix_twice_and_compiles() -> None:
    spec, world = _world_spec()
    _attach(spec, world, "husky/", 0.0, 0.0)
    _attach(spec, world, "husky2/", 3.0, 0.0)
    model = spec.compile()
    for p in ("husky/", "husky2/"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, p + "base") > 0
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, p + "arm/tool") >= 0
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, p + "wheel_fl") >= 0
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, p + "arm/elbow") >= 0
    # Radians survive attach into a degree-default parent spec.
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "husky2/arm/shoulder_lift_joint")
    assert model.qpos0[model.jnt_qposadr[jid]] == pytest.approx(UR10.STOWED_Q[1])
    assert model.nu == 20


def test_constants_match_model() -> None:
    model = husky.build_spec().compile()
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    arm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "arm/base_link")
    assert model.body_subtreemass[base] == pytest.approx(C.MASS + UR10.MASS)
    assert model.body_subtreemass[arm] == pytest.approx(UR10.MASS)
    assert model.body_subtreemass[base] - model.body_subtreemass[arm] == pytest.approx(50.0)
    pos = {}
    for name in C.WHEEL_NAMES:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom_size[g][0] == pytest.approx(0.165)
        assert 0.4 <= model.geom_friction[g][0] <= 0.6
        assert model.geom_priority[g] > 0  # the tyre's friction is the contact's
        pos[name] = model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)]
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert model.actuator_gainprm[a, 0] >= 150
        np.testing.assert_allclose(model.actuator_forcerange[a], [-60, 60])
    assert pos["wheel_fl"][1] - pos["wheel_fr"][1] == pytest.approx(0.555)  # track
    assert pos["wheel_fl"][0] - pos["wheel_rl"][0] == pytest.approx(0.512)  # wheelbase
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
    half = model.geom_size[chassis]
    assert 2 * half[0] == pytest.approx(0.990)
    # Ground (wheel bottom) to chassis top = 390 mm; ground to chassis bottom = clearance.
    top = C.WHEEL_RADIUS + model.geom_pos[chassis][2] + half[2]
    assert top == pytest.approx(0.390)
    assert top - 2 * half[2] == pytest.approx(0.130)
    # Overall width: the real tyre faces (track + tyre width) span 670 mm.
    assert C.TRACK + C.WHEEL_WIDTH == pytest.approx(0.670)
    for i, name in enumerate(UR10.ACTUATOR_NAMES):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "arm/" + name)
        assert model.actuator_forcerange[a][1] == pytest.approx(UR10.JOINT_MAX_TORQUE[i])


def test_capabilities() -> None:
    cap = husky.CAPABILITIES
    assert isinstance(cap, Capabilities)
    assert cap.kind == "husky" and not cap.legged
    assert cap.task_kinds == (
        "rock_analysis",
        "ground_analysis",
        "exploration",
        "rock_candidate",
        "recharge",
        "valve",
        "button",
        "radiation_mapping",
        "return_to_comm",
    )
    assert cap.top_speed == 1.0 and cap.battery_wh == 480.0
    assert cap.endurance_s == pytest.approx(3 * 3600)
    assert cap.stand_height == pytest.approx(0.165)


def test_registry_loads_husky() -> None:
    from robots.registry import load

    d = load("husky")
    spec, world = _world_spec()
    _attach(spec, world, "h/", 0.0, 0.0)
    model = spec.compile()
    ctrl = d.make_controller(model, "h/", world.terrain.height_at)
    assert isinstance(ctrl, HuskyController) and ctrl.prefix == "h/"
    assert isinstance(ctrl.drive, SkidSteerController) and ctrl.arm is not None


def test_no_self_collision_but_robots_collide() -> None:
    spec, world = _world_spec()
    _attach(spec, world, "a/", 0.0, 0.0)
    _attach(spec, world, "b/", 0.0, 0.0, dz=0.6)  # dropped onto the first one
    model = spec.compile()
    data = mujoco.MjData(model)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
    owner = [n.split("/")[0] if "/" in n else "" for n in names]
    for g in range(model.ngeom):
        if owner[model.geom_bodyid[g]]:
            body = names[model.geom_bodyid[g]]
            # The arm is visual only (see robots/ur10/model.py) but for its valve key, which
            # touches valve handles only; the rest collides.
            gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
            want = (MANIPULATION_BIT if "/arm/tip_bar" in gname else 0) if "/arm/" in body else 1
            assert model.geom_contype[g] == want and model.geom_conaffinity[g] == want
    n_bodies = sum(1 for o in owner if o == "a")
    assert model.nexclude == 2 * n_bodies * (n_bodies - 1) // 2
    robot_pairs = set()
    for _ in range(300):
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            o1, o2 = owner[model.geom_bodyid[c.geom1]], owner[model.geom_bodyid[c.geom2]]
            assert not (o1 and o1 == o2), "self-collision"
            if o1 and o2:
                robot_pairs.add((o1, o2))
    assert robot_pairs, "the two robots never touched"


# --- driving -------------------------------------------------------------------------------
def test_drives_commanded_distance_and_speed() -> None:
    model, data, ctrl = _scene()
    bid = _base(model)
    _run(model, data, ctrl, 0.5)
    start = data.xpos[bid].copy()
    ctrl.set_goal(0.6, 0.3, 0.0)  # vy is ignored
    rec: list = []
    _run(model, data, ctrl, 5.0, rec)
    travelled = np.linalg.norm(data.xpos[bid][:2] - start[:2])
    # The goal ramps at 1 m/s^2: 0.6 * 5 - 0.6^2 / 2 = 2.82 m.
    assert travelled == pytest.approx(0.6 * 5.0 - 0.18, rel=0.05)
    r = np.array(rec)
    steady = r[r[:, 0] > r[0, 0] + 2.0, 1]
    assert abs(steady.mean() - 0.6) <= 0.05 * 0.6
    assert np.sqrt(np.mean((steady - 0.6) ** 2)) <= 0.15
    assert abs(data.xpos[bid][1] - start[1]) < 0.1  # no strafing
    assert not ctrl.fallen


def test_turns_in_place_at_commanded_rate() -> None:
    model, data, ctrl = _scene()
    bid = _base(model)
    _run(model, data, ctrl, 0.5)
    start = data.xpos[bid].copy()
    ctrl.set_goal(0.0, 0.0, 0.5)
    rec: list = []
    _run(model, data, ctrl, 5.0, rec)
    r = np.array(rec)
    w = r[r[:, 0] > r[0, 0] + 1.5, 2]
    assert abs(w.mean() - 0.5) <= 0.05
    assert np.linalg.norm(data.xpos[bid][:2] - start[:2]) < 0.15  # in place
    assert not ctrl.fallen


def test_stays_upright_on_bumps() -> None:
    model, data, ctrl = _scene("bumps_10cm")
    bid = _base(model)
    ctrl.set_goal(0.8, 0.0, 0.25)
    for _ in range(10):
        _run(model, data, ctrl, 1.0)
        assert not ctrl.fallen
    assert _tilt(data, bid) < 30
    assert np.linalg.norm(data.xpos[bid][:2]) > 3.0  # it got somewhere


def test_fall_detection() -> None:
    model, data, ctrl = _scene()
    bid = _base(model)
    jid = model.body_jntadr[bid]
    qa = model.jnt_qposadr[jid]
    data.qpos[qa + 2] += 0.4
    data.qpos[qa + 3 : qa + 7] = [math.cos(1.2), math.sin(1.2), 0, 0]  # rolled 137°
    mujoco.mj_forward(model, data)
    ctrl.step(model, data)
    assert ctrl.fallen


# --- arm -----------------------------------------------------------------------------------
def test_arm_reaches_grind_pose_while_standing() -> None:
    model, data, ctrl = _scene()
    bid = _base(model)
    _run(model, data, ctrl, 0.5)
    start = data.xpos[bid].copy()
    point = data.xpos[bid] + np.array([0.85, 0.1, -C.STAND_HEIGHT])
    ctrl.arm.move_named("grind", ground_point=point)
    max_tilt = 0.0
    while not ctrl.arm.reached and data.time < 10.0:
        _run(model, data, ctrl, 0.1)
        max_tilt = max(max_tilt, _tilt(data, bid))
    assert ctrl.arm.reached and ctrl.arm.exact
    _run(model, data, ctrl, 1.0)  # hold
    tool = ctrl.arm.tool_pose(data)
    np.testing.assert_allclose(tool[:3, 3], point + [0, 0, 0.15], atol=0.01)
    assert tool[2, 2] < -0.99  # pointing down
    assert max_tilt < 5 and not ctrl.fallen
    assert np.linalg.norm(data.xpos[bid][:2] - start[:2]) < 0.02
    ctrl.arm.move_named("stowed")
    _run(model, data, ctrl, 5.0)
    assert ctrl.arm.reached


def test_same_initial_state_same_trajectory() -> None:
    def trajectory() -> np.ndarray:
        model, data, ctrl = _scene("bumps_10cm")
        ctrl.set_goal(0.7, 0.0, 0.4)
        out = []
        for _ in range(4):
            _run(model, data, ctrl, 0.5)
            out.append(data.qpos.copy())
        ctrl.arm.move_named("closeup")
        _run(model, data, ctrl, 0.5)
        out.append(data.qpos.copy())
        return np.array(out)

    np.testing.assert_array_equal(trajectory(), trajectory())


def test_drive_is_capped_while_arm_is_out() -> None:
    model, data, ctrl = _scene()
    assert not ctrl.arm_deployed  # a fresh compile starts stowed
    ctrl.arm.move_named("closeup")
    ctrl.set_goal(1.0, 0.0, 0.0)
    rec: list = []
    _run(model, data, ctrl, 3.0, rec)
    assert ctrl.arm_deployed
    assert max(v for _, v, _ in rec) < ctrl.arm_out_speed + 0.05
    ctrl.arm.move_named("stowed")
    _run(model, data, ctrl, 6.0, rec)
    assert not ctrl.arm_deployed
    assert rec[-1][1] == pytest.approx(1.0, abs=0.1)
