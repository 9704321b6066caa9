"""Scene composition and determinism of the physics loop (build_scene + Runner)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots.registry import names
from sim.benchmarks import esric_team_placements
from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import make_world


@pytest.fixture(scope="module")
def lunar():
    return make_world("lunar", 1)


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) or "" for i in range(count)]


def test_three_robots_with_unique_prefixed_names(lunar) -> None:
    scene = build_scene(lunar, esric_team_placements(lunar))
    m = scene.model
    assert [r.name for r in scene.robots] == ["spot", "anymal", "husky"]
    bodies = _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
    owned: set[int] = set()
    for r in scene.robots:
        assert r.prefix == f"{r.name}/"
        assert bodies[r.base_body] == f"{r.name}/base"
        assert r.body_ids and all(bodies[b].startswith(r.prefix) for b in r.body_ids)
        assert owned.isdisjoint(r.body_ids)
        owned.update(r.body_ids)
        assert r.controller is not None
    # Every body but the world body belongs to exactly one robot.
    assert owned == set(range(1, m.nbody))
    # Actuators, joints and sensors all carry a robot prefix, and no name repeats.
    for kind, n in (
        (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
        (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
        (mujoco.mjtObj.mjOBJ_SENSOR, m.nsensor),
    ):
        names = _names(m, kind, n)
        assert len(set(names)) == len(names)
        assert all(nm.split("/", 1)[0] in ("spot", "anymal", "husky") for nm in names), names
    assert sum(nm.startswith("spot/") for nm in _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)) == 12


def test_robots_start_above_the_ground_at_their_pose(lunar) -> None:
    placements = esric_team_placements(lunar)
    scene = build_scene(lunar, placements)
    for p, r in zip(placements, scene.robots, strict=True):
        pos = r.position(scene.data)
        assert pos[:2] == pytest.approx((p.x, p.y))
        ground = lunar.ground_height(p.x, p.y)
        clearance = pos[2] - ground
        # At least the stand height (plus the drop) over the ground under it; more where
        # the ground around it rises, but not by much on the base's gentle ground.
        want = r.capabilities.stand_height + 0.03
        assert want - 1e-9 <= clearance < want + 0.1
        assert r.yaw(scene.data) == pytest.approx(p.yaw)
    # Nothing of any robot starts inside the ground or a rock: no contacts yet.
    mujoco.mj_forward(scene.model, scene.data)
    assert scene.data.ncon == 0


def test_start_outside_the_world_is_a_clear_error(lunar) -> None:
    with pytest.raises(ValueError, match=r"robot 'spot': start \(80\.00, 5\.00\) is outside"):
        build_scene(lunar, [Placement("spot", "spot", 80.0, 5.0)])
    # Within the terrain but inside the 1 m margin counts as outside too.
    with pytest.raises(ValueError, match="1 m margin"):
        build_scene(lunar, [Placement("spot", "spot", 0.5, 5.0)])


def test_duplicate_names_are_rejected(lunar) -> None:
    with pytest.raises(ValueError, match="unique"):
        build_scene(lunar, [Placement("a", "spot", 5, 5), Placement("a", "anymal", 7, 7)])


def test_two_robots_of_one_kind(lunar) -> None:
    scene = build_scene(lunar, [Placement("spot1", "spot", 6, 6), Placement("spot2", "spot", 8, 6)])
    assert scene.robot("spot2").prefix == "spot2/"
    with pytest.raises(KeyError, match="spot3"):
        scene.robot("spot3")


def _trajectory(world, goals: list[tuple[float, float, float]], seconds: float) -> np.ndarray:
    scene = build_scene(world, esric_team_placements(world))
    for r, g in zip(scene.robots, goals, strict=True):
        r.controller.set_goal(*g)
    runner = Runner(scene)
    samples: list[np.ndarray] = []
    runner.every("sample", 0.1, lambda t: samples.append(scene.data.qpos.copy()))
    runner.run(seconds)
    samples.append(scene.data.qpos.copy())
    samples.append(scene.data.qvel.copy())
    return np.concatenate(samples)


def test_same_seed_same_trajectory_bitwise() -> None:
    goals = [(0.6, 0.0, 0.2), (0.4, 0.1, -0.2), (0.5, 0.0, 0.3)]
    a = _trajectory(make_world("lunar", 1), goals, 1.5)
    b = _trajectory(make_world("lunar", 1), goals, 1.5)
    assert np.array_equal(a, b)
    # The comparison can fail: a goal that differs in the last place changes the run.
    goals_c = [(0.6, 0.0, 0.2), (0.4, 0.1, -0.2), (np.nextafter(0.5, 1.0), 0.0, 0.3)]
    c = _trajectory(make_world("lunar", 1), goals_c, 1.5)
    assert not np.array_equal(a, c)


def test_runner_jobs_run_on_sim_time(lunar) -> None:
    scene = build_scene(lunar, esric_team_placements(lunar)[:1])
    runner = Runner(scene)
    seen: list[float] = []
    runner.every("job", 0.25, seen.append, phase=0.05)
    runner.run(1.0)
    assert seen == pytest.approx([0.05, 0.3, 0.55, 0.8])
    assert runner.time == pytest.approx(1.0)
    assert runner.substeps == 5 and runner.control_dt == pytest.approx(0.01)


@pytest.mark.parametrize("kind", names())
def test_no_foot_starts_in_a_slope(kind: str) -> None:
    world = make_world("slope_10deg", 0)
    scene = build_scene(world, [Placement(kind, kind, 2.0, 0.0, 0.0)])
    assert scene.data.ncon == 0


def test_a_diverging_state_stops_the_loop_instead_of_resetting_it(lunar) -> None:
    # MuJoCo's default on NaN/huge accelerations is to reset every robot to its start and
    # sim time to 0, silently. The loop stops with an error naming the robot instead.
    from sim.runner import PhysicsDiverged

    scene = build_scene(lunar, esric_team_placements(lunar))
    runner = Runner(scene)
    runner.run(0.2)
    anymal = next(r for r in scene.robots if r.name == "anymal")
    t_before = runner.time
    scene.data.qvel[anymal.qvel_adr + 2] = 1e12  # a blow-up in ANYmal's base
    with pytest.raises(PhysicsDiverged) as err:
        runner.run(0.5)
    assert err.value.robot == "anymal"
    assert err.value.what == "qvel" and anymal.qvel_adr <= err.value.dof < anymal.qvel_adr + 18
    assert "anymal" in str(err.value)
    assert runner.time >= t_before  # not reset to 0
