"""Each quadruped's constants against its compiled model, attached into a scene."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots import anymal, spot
from robots.anymal import constants as anymal_c
from robots.base import Capabilities
from robots.quadruped.builder import JOINTS, LEGS
from robots.spot import constants as spot_c

CASES = {"spot": (spot, spot_c), "anymal": (anymal, anymal_c)}


def _scene(mod, prefixes: tuple[str, ...]) -> mujoco.MjModel:
    world = mujoco.MjSpec()
    world.option.timestep = 0.002
    world.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    world.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    world.option.impratio = 10
    world.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20, 20, 0.1], contype=1, conaffinity=1
    )
    for i, prefix in enumerate(prefixes):
        frame = world.worldbody.add_frame(pos=[0, 2.0 * i, 0.55])
        world.attach(mod.build_spec(), prefix=prefix, frame=frame)
    return world.compile()


@pytest.mark.parametrize("kind", sorted(CASES))
def test_spec_has_one_free_root_named_base(kind: str) -> None:
    spec = CASES[kind][0].build_spec()
    roots = list(spec.worldbody.bodies)
    assert [b.name for b in roots] == ["base"]
    model = spec.compile()
    assert model.jnt_type[model.body_jntadr[model.body("base").id]] == mujoco.mjtJoint.mjJNT_FREE


@pytest.mark.parametrize("kind", sorted(CASES))
def test_masses(kind: str) -> None:
    mod, c = CASES[kind]
    model = _scene(mod, ("r/",))
    base = model.body("r/base").id
    assert model.body_subtreemass[base] == pytest.approx(c.TOTAL_MASS, rel=1e-9)
    dims = c.DIMS
    for leg in LEGS:
        assert model.body(f"r/{leg}_thigh").mass[0] == pytest.approx(dims.thigh_link.mass)
        assert model.body(f"r/{leg}_shank").mass[0] == pytest.approx(dims.shank_link.mass)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_link_lengths_from_body_positions(kind: str) -> None:
    mod, c = CASES[kind]
    model = _scene(mod, ("r/",))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for leg in LEGS:
        thigh = data.xpos[model.body(f"r/{leg}_thigh").id]
        shank = data.xpos[model.body(f"r/{leg}_shank").id]
        foot = data.site_xpos[model.site(f"r/{leg}_foot").id]
        assert np.linalg.norm(shank - thigh) == pytest.approx(c.THIGH_LENGTH, abs=5e-4)
        assert np.linalg.norm(foot - shank) == pytest.approx(c.SHANK_LENGTH, abs=5e-4)
        geom = model.geom(f"r/{leg}_foot")
        assert geom.size[0] == pytest.approx(c.FOOT_RADIUS)
        assert geom.friction[0] == pytest.approx(c.FOOT_FRICTION)
    # Hip (HAA) joint positions in the base frame.
    hip = data.xpos[model.body("r/LF_hip").id] - data.xpos[model.body("r/base").id]
    assert np.allclose(hip, c.HIP_POS, atol=1e-9)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_joint_ranges_and_actuators(kind: str) -> None:
    mod, c = CASES[kind]
    model = _scene(mod, ("r/",))
    limits = {"HAA": c.DIMS.torque_limits[0], "HFE": c.DIMS.torque_limits[1]}
    limits["KFE"] = c.DIMS.torque_limits[2]
    for leg in LEGS:
        left = leg[0] == "L"
        lo, hi = c.HAA_RANGE
        want = (lo, hi) if left else (-hi, -lo)
        assert np.allclose(model.joint(f"r/{leg}_HAA").range, want)
        assert np.allclose(model.joint(f"r/{leg}_HFE").range, c.HFE_RANGE)
        kfe = model.joint(f"r/{leg}_KFE").range
        assert np.allclose(sorted(np.abs(kfe)), sorted(np.abs(c.KFE_RANGE)))
        for jn in JOINTS:
            act = model.actuator(f"r/{leg}_{jn}")
            assert np.allclose(act.forcerange, [-limits[jn], limits[jn]])
            assert act.forcelimited[0] == 1
            assert act.gainprm[0] == pytest.approx(c.KP)
            assert -act.biasprm[2] == pytest.approx(c.KV)
            assert model.jnt_qposadr[act.trnid[0]] == model.joint(f"r/{leg}_{jn}").qposadr[0]
    # Spot's published figures, spelled out.
    if kind == "spot":
        assert c.HX_TORQUE == pytest.approx(44.88)
        assert np.allclose(c.HAA_RANGE, np.radians([-45, 45]), atol=1e-6)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_capabilities(kind: str) -> None:
    mod, c = CASES[kind]
    cap = mod.CAPABILITIES
    assert isinstance(cap, Capabilities)
    assert cap.kind == kind
    assert cap.task_kinds == ("exploration", "rock_candidate", "recharge", "radiation_mapping",
                              "return_to_comm")
    assert cap.stand_height == pytest.approx(c.DIMS.stand_height)
    assert cap.lidar.pos[2] > c.BASE_HALF_SIZE[2] and cap.lidar.pos[0] > 0  # top, front
    assert cap.camera.pos[0] > 0.3  # front
    endurance_min = cap.endurance_s / 60
    if kind == "spot":
        assert cap.top_speed == pytest.approx(1.6)
        assert cap.battery_wh == pytest.approx(605)
        assert endurance_min == pytest.approx(90, rel=1e-6)
    else:
        assert cap.top_speed == pytest.approx(1.0)
        assert cap.battery_wh == pytest.approx(930)
        assert 90 - 1e-6 <= endurance_min <= 120
    model = _scene(mod, ("r/",))
    for site in ("lidar", "camera", "imu"):
        assert model.site(f"r/{site}").id >= 0
    assert np.allclose(model.site("r/lidar").pos, cap.lidar.pos)


def test_robots_collide_with_each_other_but_not_themselves() -> None:
    """Contact filtering: feet/base touch the ground and other robots, never their own legs."""
    model = _scene(spot, ("a/", "b/"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)

    def collides(g1: int, g2: int) -> bool:
        b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
        bits = (model.geom_contype[g1] & model.geom_conaffinity[g2]) or (
            model.geom_contype[g2] & model.geom_conaffinity[g1]
        )
        if not bits:
            return False
        # exclude_signature packs (body1 << 16) + body2.
        ex = {(int(s) >> 16, int(s) & 0xFFFF) for s in model.exclude_signature}
        return (b1, b2) not in ex and (b2, b1) not in ex

    g = {n: model.geom(n).id for n in ("a/LF_foot", "a/RF_foot", "a/body", "b/LF_foot", "b/body")}
    assert collides(g["a/LF_foot"], g["b/body"])
    assert collides(g["a/body"], g["b/body"])
    assert collides(g["a/LF_foot"], g["b/LF_foot"])
    assert not collides(g["a/LF_foot"], g["a/RF_foot"])
    assert not collides(g["a/LF_foot"], g["a/body"])
    # Only feet and the base box collide at all.
    colliding = [
        model.geom(i).name
        for i in range(model.ngeom)
        if model.geom_contype[i] or model.geom_conaffinity[i]
    ]
    assert sorted(colliding) == sorted(
        [f"{p}{leg}_foot" for p in ("a/", "b/") for leg in LEGS] + ["a/body", "b/body", ""]
    )


@pytest.mark.parametrize("kind", list(CASES))
def test_a_foot_lifted_over_a_rock_stays_within_the_hip_range(kind: str) -> None:
    """The highest rock-clearance swing (``max_swing_lift``) keeps the HAA inside its range
    with margin, from the foot under the hip and a stride either way (an unreachable lift
    drove ANYmal's leg over the top on the rock field)."""
    from robots.quadruped.ik import leg_ik

    _, consts = CASES[kind]
    dims, lift = consts.DIMS, consts.GAIT.max_swing_lift
    lo, hi = dims.joint_ranges()[0, :, 0], dims.joint_ranges()[0, :, 1]
    for dx in (-0.15, 0.0, 0.15):
        feet = dims.stand_feet()
        feet[0] += dx
        feet[2] += lift
        q = leg_ik(dims.geometry(), feet)
        assert np.all(np.isfinite(q))
        # 0.1 rad of margin for the body's own roll while the foot is up.
        assert np.all(q[0] > lo + 0.1) and np.all(q[0] < hi - 0.1), (kind, dx, q[0])
