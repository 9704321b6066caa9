"""On-robot health estimation from the robot's own signals (paper §2.5).

Damage is felt, not read from a flag. Four signals, each a moving average:

* **torque saturation per limb** — the fraction of time any joint of a leg (or the arm) runs
  at its current limit. A motor that lost torque hits its limit whenever the leg carries
  load; a healthy one seldom does. This is what sees a weakened leg: measured on ESRIC
  seed 1, Spot's left-front leg saturated 0.43 of the time after a 60 % torque loss against
  ≤ 0.02 healthy (ANYmal's busiest healthy leg: 0.12); tracking error and mean effort
  barely moved (docs/design.md §3.11).
* **velocity tracking error** — relative to what the locomotion controller was tracking
  (its rate-limited command, which a slope-capped gait lowers on purpose), not the
  planner's wish, so a robot that slows by design does not read as hurt.
* **mean effort** — |actuator force| / limit over all actuators.
* **drive saturation** — for a wheeled robot, the fraction of time *any* of its drive
  wheels (velocity servos) runs at its limit, scored while it drives *or turns in place*,
  with a shorter average than the legs': the drive is one limb, because the Husky's two weak
  front wheels take turns at their limit (their chatter), so each alone reads half of it. A
  healthy drive saturates on torque peaks only (≤ 0.11 of any 5 s of driving on ESRIC seeds
  1-3); with the front wheels at 40 % torque, on every push off a rock or scrub of a turn
  (docs/design.md §3.11). Per wheel against the legs' baseline it went unseen: the Husky
  read 0.71 / 0.98 / 0.98 with that damage (ESRIC seeds 1-3).

Each maps its excess over a healthy baseline to lost health; health is in [floor, 1] and
0 while the robot is down.

What the robot plans with is its *assessed* health (:attr:`HealthEstimator.assessed`): it
follows the estimate down at once, but once below full performance
(:data:`FULL_PERFORMANCE_AT`) it climbs back only slowly (``recover_tau_s``). A robot that
slows to spare a weak leg (:func:`expected_performance`) strains it less, and the estimate
recovers; the leg has not healed, so the assessment does not forget it within seconds. At
or above full performance the assessment is the estimate itself, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class HealthConfig:
    """Tuning of the estimator (calibrated in docs/design.md §3.11).

    Attributes:
        tau_s: Time constant of the tracking and effort averages, seconds.
        saturation_tau_s: Time constant of the per-limb saturation averages, seconds (short
            enough that a damaged leg reads within 30 s).
        healthy_error: Relative tracking error a healthy robot shows (gait ripple, slopes).
        healthy_effort: Mean fraction of actuator torque limit a healthy robot uses.
        healthy_saturation: Saturated fraction of time a healthy limb may show.
        error_gain: Health lost per unit of relative tracking error above the baseline.
        effort_gain: Health lost per unit of effort fraction above the baseline.
        saturation_gain: Health lost per unit of saturated fraction above the baseline
            (of the worst limb).
        saturated_at: Fraction of the force limit at which a joint counts as saturated.
        floor: Lowest health a moving robot is given (0 is reserved for a fallen robot).
        min_speed: Commands slower than this are not scored (standing still says little).
        recover_tau_s: Time constant with which the assessed health climbs back toward the
            estimate while below full performance, seconds.
        drive_tau_s: Time constant of the drive saturation average, seconds of
            driving (a wheeled robot drives seldom: a parked Husky feels nothing).
        healthy_drive_saturation: Fraction of driving time a healthy drive may show with any
            of its wheels saturated.
        drive_gain: Health lost per unit of drive saturation above its baseline.
        drive_min_yaw_rate: Yaw-rate commands at or above this, rad/s, score the drive
            limbs too (turning in place loads the wheels most).
    """

    tau_s: float = 20.0
    saturation_tau_s: float = 10.0
    healthy_error: float = 0.25
    healthy_effort: float = 0.45
    healthy_saturation: float = 0.2
    error_gain: float = 1.5
    effort_gain: float = 1.5
    saturation_gain: float = 3.0
    saturated_at: float = 0.95
    floor: float = 0.05
    min_speed: float = 0.15
    recover_tau_s: float = 300.0
    drive_tau_s: float = 5.0
    healthy_drive_saturation: float = 0.18
    drive_gain: float = 6.0
    drive_min_yaw_rate: float = 0.2


class HealthEstimator:
    """Moving-average health from limb saturation, tracking error and actuator effort.

    Args:
        config: Tuning.
        groups: Per actuator, the index of its limb (leg or wheel); None: one limb each.
        drive: Per limb, whether it is a drive wheel (the wheels are scored together by the
            drive term, not by the limb saturation term); None: none (a legged robot).
    """

    def __init__(self, config: HealthConfig | None = None,
                 groups: np.ndarray | None = None, drive: np.ndarray | None = None) -> None:
        self.config = config or HealthConfig()
        self.error = self.config.healthy_error
        self.effort = self.config.healthy_effort
        self.groups = None if groups is None else np.asarray(groups, int)
        n = 0 if self.groups is None or len(self.groups) == 0 else int(self.groups.max()) + 1
        self.saturation = np.zeros(n)
        self.drive = np.zeros(n, bool) if drive is None else np.asarray(drive, bool)
        if len(self.drive) != n:
            raise ValueError(f"drive names {len(self.drive)} limbs, groups {n}")
        self._limb = ~self.drive
        #: The fraction of driving time any drive wheel runs at its limit (the drive as one).
        self.drive_saturation = 0.0
        self.fallen = False
        self.health = 1.0
        #: The health the robot plans with (see the module docstring).
        self.assessed = 1.0
        self._before_fall: float | None = None
        self.terms: dict[str, float] = {"error": 0.0, "effort": 0.0, "saturation": 0.0,
                                        "drive": 0.0}

    def update(
        self,
        dt: float,
        commanded_speed: float,
        actual_speed: float,
        effort_fraction: float,
        fallen: bool = False,
        lost: bool | None = None,
        load_fraction: np.ndarray | None = None,
        commanded_yaw_rate: float = 0.0,
    ) -> float:
        """Fold one observation in and return the new health.

        Args:
            dt: Seconds since the last update.
            commanded_speed: Magnitude of the planar velocity being tracked, m/s.
            actual_speed: Magnitude of the achieved planar velocity, m/s.
            effort_fraction: Mean |actuator force| / force limit over the robot's actuators.
            fallen: Whether the robot is down now (health 0 while it is).
            lost: Whether it is down for good (health 0 from then on); by default a fall
                is taken as for good, as for a robot that cannot right itself.
            load_fraction: Per actuator |force| / its force limit now (for saturation).
            commanded_yaw_rate: The yaw rate commanded, rad/s (turning in place scores the
                drive limbs).
        """
        c = self.config
        if fallen and (lost is None or lost):
            self.fallen = True
        if self.fallen or fallen:
            self.health = 0.0
            if not self.fallen and self._before_fall is None:
                self._before_fall = self.assessed  # a fall it gets up from is no damage
            self.assessed = 0.0
            return self.health
        if self._before_fall is not None:
            self.assessed, self._before_fall = self._before_fall, None
        a = min(1.0, dt / c.tau_s)
        moving = commanded_speed >= c.min_speed
        driving = moving or abs(commanded_yaw_rate) >= c.drive_min_yaw_rate
        if moving:
            rel = abs(commanded_speed - actual_speed) / commanded_speed
            self.error += a * (rel - self.error)
            self.effort += a * (effort_fraction - self.effort)
        if driving and load_fraction is not None and len(self.saturation):
            sat = np.zeros(len(self.saturation))
            np.maximum.at(sat, self.groups, (load_fraction >= c.saturated_at).astype(float))
            if moving:
                k = min(1.0, dt / c.saturation_tau_s)
                self.saturation[self._limb] += k * (sat[self._limb] - self.saturation[self._limb])
            if self.drive.any():
                k = min(1.0, dt / c.drive_tau_s)
                self.drive_saturation += k * (float(sat[self.drive].max()) - self.drive_saturation)
        limbs = self.saturation[self._limb]
        worst = float(limbs.max()) if len(limbs) else 0.0
        self.terms = {
            "error": c.error_gain * max(0.0, self.error - c.healthy_error),
            "effort": c.effort_gain * max(0.0, self.effort - c.healthy_effort),
            "saturation": c.saturation_gain * max(0.0, worst - c.healthy_saturation),
            "drive": c.drive_gain * max(0.0, self.drive_saturation - c.healthy_drive_saturation),
        }
        self.health = max(c.floor, min(1.0, 1.0 - sum(self.terms.values())))
        self._assess(dt)
        return self.health

    def _assess(self, dt: float) -> None:
        """Down with the estimate at once; up slowly while below full performance."""
        h = self.health
        if h <= self.assessed or self.assessed >= FULL_PERFORMANCE_AT:
            self.assessed = h
        else:
            self.assessed += min(1.0, dt / self.config.recover_tau_s) * (h - self.assessed)


#: Health at or above which a robot expects its full performance: healthy gait and turning
#: read ≥ 0.9 (issue 12), so nothing a healthy robot does changes.
FULL_PERFORMANCE_AT = 0.7
#: The least performance a moving robot expects of itself (a leg at its torque limit still
#: walks, slowly).
MIN_PERFORMANCE = 0.3


def expected_performance(health: float) -> float:
    """The share of its healthy speed a robot expects of itself at ``health`` (paper §2.5).

    1 at or above :data:`FULL_PERFORMANCE_AT`, ``(h / FULL_PERFORMANCE_AT)²`` below it (a leg
    assessed at 0.5, where Spot's leg at 40 % torque settles once spared, walks at half speed),
    and never under :data:`MIN_PERFORMANCE`. Health 0 is reserved for a fallen robot (its
    estimate's floor is above it): the fall, not a weak limb, is what stops it, and it plans
    and is commanded as it was before this model. The planner divides path lengths by it (a damaged
    robot's tasks are farther away in time, so its utilities drop and the others take its
    tasks), its time estimates use it, and the agent derates its locomotion command by it
    (a weak leg is not asked to carry a trot at full speed).
    """
    if health >= FULL_PERFORMANCE_AT or health <= 0.0:
        return 1.0  # healthy, or down (0 is a fallen robot's: it walks at nothing, as before)
    return max(MIN_PERFORMANCE, (health / FULL_PERFORMANCE_AT) ** 2)
