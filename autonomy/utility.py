"""Utility features of the paper (§2.2, docs/design.md §3.1), vectorized over tasks.

``u(i, s) = w_type·u_type + w_path·u_path + w_battery·u_battery + w_health·u_health``

* type: ``c(kind)``, a per-robot constant; a kind the robot cannot do has no constant and is
  never evaluated (capability mask).
* path: ``−path length`` from a :class:`PathCostProvider` (Euclidean here, a grid planner
  elsewhere). Euclidean distance is a lower bound of every path length, which gives the
  upper bound the planner's branch-and-bound uses.
* battery: the paper prints ``−u_battery = (b·cos π/2)^5·|p_base − p_robot|`` which is 0
  for every b (cos π/2 = 0). We read it as ``−u_battery = cos(b·π/2)^5·|p_base − p_task|``:
  ≈0 at full charge (b = 1), ``|p_base − p_task|`` when empty, so a draining robot prefers
  tasks near the base and, as its plan moves on, the return trip.
* health: ``u_health = h``. Health also scales the robot's expected performance
  (:func:`autonomy.health.expected_performance`, 1 for a healthy robot): below it the path
  term is ``−L / perf(h)``, the metres a healthy robot walks in the time the hurt one needs,
  so a damaged robot's utilities fall most for the far tasks and the others take them
  (paper §2.5: "its utility for tasks are reduced").

:func:`utility` is the one place the weighted sum is written: the planner (every candidate
of a cycle), the task node (the utility of a claim, a lease refresh, a takeover) and the
oracle's cost matrix all call it, and it returns each weighted term too (the breakdown of
the paper's Fig. 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from autonomy.health import expected_performance
from autonomy.tasks import kind_index, kind_names


class PathCostProvider(Protocol):
    """Path lengths from one start to many goals (batch query)."""

    def distances(self, start: tuple[float, float], goals: np.ndarray) -> np.ndarray:
        """Path lengths (m) from ``start`` to each row of ``goals`` (shape (N, 2));
        ``inf`` for unreachable goals. Must be ≥ the Euclidean distance."""


class EuclideanPathCost:
    """Straight-line path lengths (the default, and the bound of every other provider)."""

    def distances(self, start: tuple[float, float], goals: np.ndarray) -> np.ndarray:
        """Euclidean distances from ``start`` to each goal."""
        d = goals - np.asarray(start, dtype=float)
        return np.hypot(d[:, 0], d[:, 1])


@dataclass(slots=True)
class Weights:
    """Per-robot weights of the utility features."""

    type: float = 1.0
    path: float = 1.0
    battery: float = 1.0
    health: float = 10.0


@dataclass(slots=True)
class RobotProfile:
    """What a robot knows about itself for utility evaluation.

    Attributes:
        robot_id: Its id.
        type_utility: kind → constant c(kind); kinds absent here are not capabilities.
        weights: Feature weights.
        base: Position of the base/charging station.
        speed: Top speed (m/s), for time estimates.
        battery_per_m: Initial battery fraction used per metre (learned online after).
        battery_per_s_task: Battery fraction used per second of task execution.
        battery_reserve: Battery the look-ahead keeps for the trip home (feasibility).
    """

    robot_id: str
    type_utility: dict[str, float]
    weights: Weights = field(default_factory=Weights)
    base: tuple[float, float] = (0.0, 0.0)
    speed: float = 1.0
    battery_per_m: float = 0.0
    battery_per_s_task: float = 0.0
    battery_reserve: float = 0.05

    def type_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(capable mask, type constant) indexed by kind index."""
        n = len(kind_names())
        cap = np.zeros(n, dtype=bool)
        c = np.zeros(n)
        for k, v in self.type_utility.items():
            cap[kind_index(k)] = True
            c[kind_index(k)] = v
        return cap, c


def battery_pull(battery: float) -> float:
    """cos(b·π/2)^5 for b clipped to [0, 1]: 0 when full, 1 when empty."""
    b = min(max(battery, 0.0), 1.0)
    return math.cos(b * math.pi / 2.0) ** 5


def u_battery(battery: float, base_dist: np.ndarray) -> np.ndarray:
    """Unweighted battery feature −cos(b·π/2)^5·|p_base − p_task| (``base_dist`` =
    |p_base − p_task|); :func:`utility` weighs it."""
    return -battery_pull(battery) * base_dist


class UtilityTerms(NamedTuple):
    """The weighted terms of the utility and their sum, per candidate.

    ``total = type + path + battery + health``, summed in that order. Each term is an array
    over the candidates (or a float for a scalar query), except ``health``, which is the
    same for every candidate and stays a scalar (it broadcasts).
    """

    type: np.ndarray | float
    path: np.ndarray | float
    battery: np.ndarray | float
    health: float
    total: np.ndarray | float


def utility(w: Weights, type_u: np.ndarray | float, path_len: np.ndarray | float,
            battery: float, base_dist: np.ndarray | float, health: float) -> UtilityTerms:
    """The paper's utility ``Σ_j w_j·u_j`` of candidate tasks for one robot state.

    Vectorized over candidates (arrays broadcast; plain floats give plain floats). The
    capability mask, feasibility (battery reserve) and contest bars are the caller's.

    The terms are ``w_type·c``, ``−w_path·L``, ``−(w_battery·cos(b·π/2)^5)·D`` and
    ``w_health·h``, where a robot that expects less than its full performance at health h
    walks ``L / perf(h)`` (healthy: ``L`` itself, bit for bit), and ``total`` is ``((type + path) + battery) + health``. Negation is
    exact in IEEE arithmetic, so this is bit for bit the expression
    ``w_type·c − w_path·L − w_battery·pull·D + w_health·h`` evaluated left to right, as
    the planner, task node and oracle used to write it each on its own.

    Args:
        w: The robot's weights.
        type_u: ``c(kind)`` of each candidate.
        path_len: Path length L to each candidate (m); ``inf`` gives ``−inf``.
        battery: Charge fraction b of the state (clipped to [0, 1] for the pull).
        base_dist: |p_base − p_task| D of each candidate (m).
        health: Health h of the state.

    Returns:
        The weighted terms and their sum.
    """
    t = w.type * type_u
    perf = expected_performance(health)
    p = -w.path * path_len if perf == 1.0 else -w.path * (path_len / perf)
    b = -(w.battery * battery_pull(battery)) * base_dist
    h = w.health * health
    return UtilityTerms(t, p, b, h, t + p + b + h)


class ConsumptionEstimator:
    """Online estimate of battery use per metre from observed battery and odometry.

    An exponential moving average of Δbattery/Δdistance over windows of at least
    ``min_dist_m`` travelled (short windows are dominated by quantisation noise); charging
    (battery rising) resets the window.

    Args:
        initial: Prior estimate (fraction per metre).
        alpha: EMA weight of a new window.
        min_dist_m: Distance a window must span.
    """

    def __init__(self, initial: float, alpha: float = 0.3, min_dist_m: float = 5.0) -> None:
        self.per_m = float(initial)
        self.alpha = alpha
        self.min_dist_m = min_dist_m
        self._start: tuple[float, float] | None = None
        self._last_pos: tuple[float, float] | None = None
        self._dist = 0.0
        self.samples = 0

    def observe(self, pos: tuple[float, float], battery: float) -> None:
        """Feed one observation (position, battery fraction)."""
        if self._last_pos is None or self._start is None:
            self._last_pos, self._start, self._dist = pos, (0.0, battery), 0.0
            return
        self._dist += math.dist(pos, self._last_pos)
        self._last_pos = pos
        b0 = self._start[1]
        if battery > b0 + 1e-9:  # charging: not a consumption sample
            self._start, self._dist = (0.0, battery), 0.0
            return
        if self._dist >= self.min_dist_m:
            rate = (b0 - battery) / self._dist
            self.per_m = (1 - self.alpha) * self.per_m + self.alpha * max(rate, 0.0)
            self.samples += 1
            self._start, self._dist = (0.0, battery), 0.0
