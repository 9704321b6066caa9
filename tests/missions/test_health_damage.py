"""Issue 12's health floors in physics: a leg or a drive with 60 % torque loss reads ≤ 0.7 within 30 s,
while the healthy robots beside it read healthy (≥ 0.9) for ≥ 95 % of the run; and the
handover (paper §2.5): with that damage on Spot, ANYmal maps more of what is mapped after it
than it does in the same run undamaged."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import robots.husky as husky
from missions.robot_sim import health_estimator
from missions.runner import Mission, RunOptions
from missions.scenario import FaultSpec, load_scenario
from sim.faults import weaken_actuators
from tests.scenes import physics_spec

DAMAGE_S = 30.0  # Spot walks by then: standing still is not scored
END_S = DAMAGE_S + 31.0


@pytest.fixture(scope="module")
def damaged():
    scn = load_scenario("esric", ["seed=1"])
    scn = scn.model_copy(update={"faults": [
        FaultSpec(kind="actuator_damage", at_s=DAMAGE_S, robot="spot", severity=0.6)]})
    m = Mission(scn, RunOptions(duration_s=END_S, record=False))
    trace: list[tuple[float, float]] = []
    m.runner.every("health_trace", 1.0, lambda t: trace.append((t, m.robots[0].sim.health.health)),
                   phase=0.05)
    return m.run(), trace


def test_a_weakened_leg_reads_as_damage_within_30_s(damaged) -> None:
    _, trace = damaged
    before = [h for t, h in trace if t < DAMAGE_S]
    after = [h for t, h in trace if DAMAGE_S < t <= DAMAGE_S + 30.0]
    assert min(before) >= 0.9
    assert min(after) <= 0.7


def test_the_healthy_robots_beside_it_read_healthy(damaged) -> None:
    summary, _ = damaged
    for name in ("anymal", "husky"):
        r = summary["robots"][name]
        assert r["healthy_fraction"] >= 0.95, (name, r["healthy_fraction"])
    assert summary["robots"]["spot"]["healthy_fraction"] < 0.95


# The handover (paper §2.5), side by side: the same seed with and without the damage. The
# hurt Spot expects less of itself (autonomy.health.expected_performance): it walks slower
# and its paths cost it more, so ANYmal wins frontiers Spot would have taken.
HANDOVER_DAMAGE_S = 30.0
HANDOVER_END_S = 150.0


def _share_after(damage: bool) -> dict[str, float]:
    """Each robot's share of the arena cells first seen after ``HANDOVER_DAMAGE_S``."""
    scn = load_scenario("esric", ["seed=1"])
    faults = [FaultSpec(kind="actuator_damage", at_s=HANDOVER_DAMAGE_S, robot="spot",
                        severity=0.6)] if damage else []
    m = Mission(scn.model_copy(update={"faults": faults}),
                RunOptions(duration_s=HANDOVER_END_S, record=False))
    m.run()
    cov = m.coverage
    after = cov.arena_mask & (cov.first_seen_t >= HANDOVER_DAMAGE_S)
    n = max(int(after.sum()), 1)
    return {r.name: int((after & (cov.first_seen == i)).sum()) / n for i, r in enumerate(m.robots)}


@pytest.mark.slow
def test_anymal_takes_over_exploration_from_the_damaged_spot() -> None:
    healthy, hurt = _share_after(False), _share_after(True)
    assert hurt["anymal"] > healthy["anymal"] + 0.05, (healthy, hurt)
    assert hurt["spot"] < healthy["spot"], (healthy, hurt)


# The drive (issue 12): the Husky's front wheels at 40 % torque. Driving straight on flat
# ground needs under 24 N m a wheel, so only the turns show it: in the scrub of a turn in place
# the weak wheels run at their limit. The estimator is built as RobotSim builds it.
HUSKY_DAMAGE_S = 5.0


def _husky_health(damage: bool, seconds: float = HUSKY_DAMAGE_S + 30.0) -> list[tuple[float, float]]:
    """(t, health) every 0.1 s of a Husky on flat ground driving 3 s, turning in place 3 s."""
    spec, world = physics_spec("flat")
    z = world.ground_height(0.0, 0.0) + husky.CAPABILITIES.stand_height + 0.03
    spec.attach(husky.build_spec().copy(), prefix="husky/",
                frame=spec.worldbody.add_frame(pos=[0.0, 0.0, z]))
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    ctrl = husky.make_controller(m, "husky/")
    ctrl.reset(m, d)
    acts = np.array([a for a in range(m.nu) if (mujoco.mj_id2name(
        m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or "").startswith("husky/")])
    est = health_estimator(m, acts, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "husky/base"))
    out: list[tuple[float, float]] = []
    weakened = False
    for k in range(int(round(seconds / 0.1))):
        t = k * 0.1
        if damage and not weakened and t >= HUSKY_DAMAGE_S:
            assert len(weaken_actuators(m, "husky/", husky.CAPABILITIES.damage_actuators[0],
                                        0.6)) == 2
            weakened = True
        vx, wz = (0.8, 0.0) if t % 6.0 < 3.0 else (0.0, 1.0)
        ctrl.set_goal(vx, 0.0, wz)
        for _ in range(10):  # 100 Hz control, 2 ms physics
            ctrl.step(m, d)
            mujoco.mj_step(m, d, 5)
        load = np.abs(d.actuator_force[acts]) / np.abs(m.actuator_forcerange[acts]).max(axis=1)
        speed = float(math.hypot(d.qvel[0], d.qvel[1]))
        est.update(0.1, vx, speed, float(load.mean()), load_fraction=load, commanded_yaw_rate=wz)
        out.append((t + 0.1, est.health))
    return out


def test_a_weakened_drive_reads_as_damage_within_30_s_and_a_healthy_one_does_not() -> None:
    healthy = _husky_health(False)
    assert min(h for _, h in healthy) >= 0.9
    hurt = _husky_health(True)
    assert min(h for t, h in hurt if t <= HUSKY_DAMAGE_S) >= 0.9
    assert min(h for t, h in hurt if HUSKY_DAMAGE_S < t <= HUSKY_DAMAGE_S + 30.0) <= 0.7
