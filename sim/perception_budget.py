"""The perception benchmark's timing helpers and budget model (no world, no physics).

:mod:`sim.perception_bench` measures; this folds what it measured into the
docs/design.md §8.2 budget: the ms of wall time that sensing, mapping and planning cost per
simulated second for a team. A benchmark tool, so it lives beside the bench, not in the
on-robot code of ``autonomy/``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Timer:
    """Collects wall-time samples of one stage (the bench's only use of a wall clock)."""

    samples: list[float] = field(default_factory=list)

    def time(self, fn: Callable[[], object]) -> object:
        """Run ``fn``, record its duration, return its result."""
        t0 = time.perf_counter()
        out = fn()
        self.samples.append(time.perf_counter() - t0)
        return out

    @property
    def mean_ms(self) -> float:
        """Mean duration, milliseconds (0 without samples)."""
        return 1e3 * float(np.mean(self.samples)) if self.samples else 0.0

    @property
    def median_ms(self) -> float:
        """Median duration, milliseconds (0 without samples)."""
        return 1e3 * float(np.median(self.samples)) if self.samples else 0.0


@dataclass(frozen=True)
class Rates:
    """How often a stage runs per robot, Hz (~2 Hz scans, ≤ 1 Hz replans; docs/design.md §8.2).

    Attributes:
        scan_hz: Lidar scans (each followed by a map insert and rock detection).
        plan_hz: Coarse path-cost fields for the task planner (one per planning cycle).
        replan_hz: Driven-path replans on the fine grid (new task, blocked, or a periodic
            refresh; the follower keeps the old path in between).
        frontier_hz: Frontier extraction on the merged map.
        share_hz: Map updates made and merged (a tile changed five times goes out once).
    """

    scan_hz: float = 2.0
    plan_hz: float = 1.0
    replan_hz: float = 0.2
    frontier_hz: float = 0.2
    share_hz: float = 0.2


def budget_ms_per_sim_s(stage_ms: dict[str, float], robots: int = 3, rates: Rates | None = None) -> float:
    """Wall ms per simulated second that a team's perception stack costs.

    Args:
        stage_ms: Per-call costs: ``scan``, ``map``, ``rocks``, ``field``, ``replan``,
            ``frontier``, ``share`` (missing ones count as 0).
        robots: Team size.
        rates: Per-robot rates.
    """
    r = rates or Rates()
    g = stage_ms.get
    per_robot = (
        r.scan_hz * (g("scan", 0.0) + g("map", 0.0) + g("rocks", 0.0))
        + r.plan_hz * g("field", 0.0)
        + r.replan_hz * g("replan", 0.0)
        + r.frontier_hz * g("frontier", 0.0)
        + r.share_hz * g("share", 0.0)
    )
    return robots * per_robot


def loop_share(budget_ms: float, physics_real_time_factor: float = 12.0) -> float:
    """Share of the loop's wall time the budget takes, when everything else (physics and
    control) runs at ``physics_real_time_factor`` on its own: ``P / (1000 / rtf + P)``."""
    other = 1000.0 / physics_real_time_factor
    return budget_ms / (other + budget_ms)
