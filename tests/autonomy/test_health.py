"""The health estimator: a weakened limb reads as damage, normal gait and slowing do not."""

from __future__ import annotations

import numpy as np

from autonomy.health import HealthEstimator

DT = 0.1
LIMBS = np.repeat(np.arange(4), 3)  # four legs of three joints


def _run(est: HealthEstimator, seconds: float, rng, sat_leg0: float, sat_other: float = 0.02,
         cmd: float = 1.0, actual: float = 0.9) -> list[float]:
    out = []
    for _ in range(int(seconds / DT)):
        load = rng.uniform(0.1, 0.6, 12)
        if rng.random() < sat_leg0:
            load[0:3][rng.integers(3)] = 1.0
        for leg in range(1, 4):
            if rng.random() < sat_other:
                load[3 * leg + rng.integers(3)] = 1.0
        out.append(est.update(DT, cmd, actual, float(load.mean()), load_fraction=load))
    return out


def test_a_healthy_gait_reads_healthy() -> None:
    rng = np.random.default_rng(1)
    h = _run(HealthEstimator(groups=LIMBS), 300.0, rng, sat_leg0=0.02)
    assert np.mean(np.array(h) >= 0.9) >= 0.95


def test_a_weakened_leg_reads_as_damage_within_30_s() -> None:
    rng = np.random.default_rng(2)
    est = HealthEstimator(groups=LIMBS)
    _run(est, 60.0, rng, sat_leg0=0.02)
    assert est.health >= 0.9
    # The leg saturates 43 % of the time after a 60 % torque loss (ESRIC seed 1, Spot LF).
    h = _run(est, 30.0, rng, sat_leg0=0.43)
    assert h[-1] <= 0.7
    assert est.terms["saturation"] > 0.2 and est.terms["error"] == 0.0


def test_all_legs_busy_is_not_one_leg_hurt_unless_it_saturates() -> None:
    # ANYmal's busiest healthy leg saturated 0.12 of the time: under the baseline.
    rng = np.random.default_rng(3)
    h = _run(HealthEstimator(groups=LIMBS), 120.0, rng, sat_leg0=0.12, sat_other=0.08)
    assert min(h[300:]) >= 0.9


def test_standing_still_is_not_scored_and_a_fall_zeroes_health() -> None:
    rng = np.random.default_rng(4)
    est = HealthEstimator(groups=LIMBS)
    _run(est, 60.0, rng, sat_leg0=1.0, cmd=0.0, actual=0.0)  # braced, not walking
    assert est.health == 1.0
    assert est.update(DT, 1.0, 0.0, 0.3, fallen=True, lost=False) == 0.0
    assert est.update(DT, 1.0, 1.0, 0.3) > 0.9  # got up: health is back
    assert est.update(DT, 1.0, 0.0, 0.3, fallen=True) == 0.0  # down for good
    assert est.update(DT, 1.0, 1.0, 0.3) == 0.0


def test_a_hurt_robot_slows_down_and_a_healthy_one_does_not() -> None:
    """The agent's self-protective derate: the command scales by the expected performance
    (velocity and yaw rate alike, so the path's curvature is kept); healthy is untouched."""
    from autonomy.agent import _derated
    from autonomy.messages import Command

    cmd = Command(1.2, 0.2, 0.6)
    assert _derated(cmd, 0.75) is cmd
    slow = _derated(cmd, 0.5)
    f = (0.5 / 0.7) ** 2
    assert (slow.vx, slow.vy, slow.wz) == (1.2 * f, 0.2 * f, 0.6 * f)
    assert _derated(cmd, 0.05).vx == 1.2 * 0.3


def test_the_assessment_follows_damage_down_at_once_and_recovers_slowly() -> None:
    """A leg that saturates half the time drags the assessed health down with the estimate;
    when the strain stops (the robot spared the leg) the estimate recovers within tens of
    seconds but the assessment, below full performance, only over minutes."""
    rng = np.random.default_rng(4)
    est = HealthEstimator(groups=LIMBS)
    _run(est, 60.0, rng, sat_leg0=0.6)
    assert est.health <= 0.5 and est.assessed == est.health
    _run(est, 60.0, rng, sat_leg0=0.02)
    assert est.health >= 0.9
    assert est.assessed < 0.7  # not forgotten after a minute of sparing the leg


def test_a_healthy_robot_is_assessed_at_its_estimate_and_a_fall_is_no_damage() -> None:
    rng = np.random.default_rng(5)
    est = HealthEstimator(groups=LIMBS)
    for h in _run(est, 120.0, rng, sat_leg0=0.05):
        assert h >= 0.7
    assert est.assessed == est.health
    before = est.assessed
    est.update(DT, 1.0, 0.0, 0.5, fallen=True, lost=False)
    assert est.health == est.assessed == 0.0
    est.update(DT, 1.0, 0.9, 0.4, load_fraction=np.full(12, 0.3))  # up again
    assert est.assessed == est.health and abs(est.assessed - before) < 0.05
    est.update(DT, 1.0, 0.0, 0.5, fallen=True, lost=True)
    est.update(DT, 1.0, 0.9, 0.4)
    assert est.assessed == 0.0  # lost for good


# A skid-steer: four wheels (drive limbs) and a six-joint arm.
WHEELED = np.array([0, 1, 2, 3] + [4] * 6)
DRIVE = np.array([True, True, True, True, False])


def _drive(est: HealthEstimator, seconds: float, rng, sat_front: float, sat_other: float = 0.01,
           turning: bool = False) -> list[float]:
    """Drive (or turn in place) with the front wheels at their limit ``sat_front`` of the time."""
    out = []
    for _ in range(int(seconds / DT)):
        load = rng.uniform(0.05, 0.5, 10)
        load[0:2] = np.where(rng.random(2) < sat_front, 1.0, load[0:2])
        load[2:4] = np.where(rng.random(2) < sat_other, 1.0, load[2:4])
        cmd, yaw = (0.0, 1.0) if turning else (0.8, 0.0)
        out.append(est.update(DT, cmd, 0.8 if cmd else 0.0, float(load.mean()),
                              load_fraction=load, commanded_yaw_rate=yaw))
    return out


def test_a_weak_drive_reads_as_damage_though_each_wheel_saturates_less_than_a_weak_leg() -> None:
    """The Husky's front wheels at 40 % torque take turns at their limit, each 0.15-0.3 of
    the driving time on ESRIC (per wheel, against the legs' 0.2 baseline, unseen); the drive
    as one: any wheel saturated ≤ 0.11 of any 5 s healthy."""
    rng = np.random.default_rng(6)
    est = HealthEstimator(groups=WHEELED, drive=DRIVE)
    h = _drive(est, 120.0, rng, sat_front=0.03) + _drive(est, 30.0, rng, 0.03, turning=True)
    assert min(h) >= 0.9 and est.terms["drive"] == 0.0
    h = _drive(est, 10.0, rng, sat_front=0.2)
    assert h[-1] <= 0.7 and est.terms["drive"] > 0.3 and est.terms["saturation"] == 0.0
    assert float(est.saturation.max()) == 0.0  # the wheels are not scored one by one


def test_turning_in_place_scores_the_wheels_but_not_the_legs() -> None:
    rng = np.random.default_rng(7)
    wheeled = HealthEstimator(groups=WHEELED, drive=DRIVE)
    h = _drive(wheeled, 10.0, rng, sat_front=0.5, turning=True)
    assert h[-1] <= 0.7  # the scrub of a turn loads a weak wheel to its limit
    legged = HealthEstimator(groups=LIMBS)
    for _ in range(100):  # a legged robot turning in place: not scored, as before
        load = np.ones(12)
        legged.update(DT, 0.0, 0.0, 1.0, load_fraction=load, commanded_yaw_rate=1.0)
    assert legged.health == 1.0 and legged.terms["drive"] == 0.0
