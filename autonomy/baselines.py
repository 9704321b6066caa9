"""Baseline planners behind the same interface as the paper planner, and the registry.

* ``uncoordinated``: own utility only; blind to others' claims and bids, and keeps working a
  task after losing its claim (it stops only when it learns the task is done).
* ``greedy``: respects the claims in its replica, ignores others' utilities, one task at a
  time (o = u, depth 1).
* ``nearest``: the closest claimable task it is capable of.
* ``oracle``: centralized reference: a Hungarian assignment (maximum total utility) over all
  robots and all open tasks every cycle, with perfect instant knowledge of every robot's
  state and of the true task set (:class:`OracleCoordinator`, fed by the harness).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from autonomy.planner import (
    EstState,
    PaperPlanner,
    Plan,
    PlanContext,
    Planner,
    PlanStep,
    candidates,
    select_plan,
)
from autonomy.utility import EuclideanPathCost, PathCostProvider, RobotProfile, battery_pull


class _DepthOnePlanner:
    """One task at a time on the robot's own utility, never looking at others' bids.

    The three simple baselines differ only in whether they respect claims and how they
    score candidates; this base holds the rest.
    """

    name = ""
    respects_claims = True
    score = "utility"

    def __init__(self, path: PathCostProvider | None = None, hysteresis: float = 2.0) -> None:
        self.path = path or EuclideanPathCost()
        self.hysteresis = hysteresis

    def plan(self, ctx: PlanContext) -> Plan:
        """The best single task by this planner's score."""
        c = candidates(ctx, respect_claims=self.respects_claims, use_bids=False, floor="zero",
                       contest_margin=None)
        if self.score == "utility":
            return select_plan(ctx, c, 1, self.path, self.hysteresis)
        return select_plan(ctx, c, 1, self.path, self.hysteresis, score=self.score)


class UncoordinatedPlanner(_DepthOnePlanner):
    """Own utility only; ignores claims and bids."""

    name = "uncoordinated"
    respects_claims = False


class GreedyPlanner(_DepthOnePlanner):
    """Best own-utility unclaimed task, depth 1, no bids."""

    name = "greedy"
    respects_claims = True


class NearestPlanner(_DepthOnePlanner):
    """Closest claimable task the robot is capable of."""

    name = "nearest"
    respects_claims = True
    score = "nearest"


class OracleCoordinator:
    """Centralized assignment with perfect, instant knowledge (the reference).

    The harness calls :meth:`update` once per tick with every robot's true state and the
    true set of open tasks; each robot's :class:`OraclePlanner` then reads its assignment.

    Args:
        profiles: robot id → profile.
        path: Path-length provider for robots without one of their own in ``paths``.
        paths: robot id → that robot's path-length provider (on a map, the robot's own
            path costs: straight lines across craters made the oracle send robots where
            they could not go).
    """

    def __init__(self, profiles: dict[str, RobotProfile], path: PathCostProvider | None = None,
                 paths: dict[str, PathCostProvider] | None = None) -> None:
        self.profiles = profiles
        self.path = path or EuclideanPathCost()
        self.paths: dict[str, PathCostProvider] = dict(paths or {})
        self.assigned: dict[str, tuple[str, float]] = {}

    def update(self, states: dict[str, EstState], tasks: list[tuple[str, str, float, float]],
               executing: dict[str, str | None]) -> None:
        """Recompute the assignment.

        Args:
            states: robot id → true state (dead robots omitted).
            tasks: open tasks as (id, kind, x, y).
            executing: robot id → task it is executing (kept, not reassigned) or None.
        """
        self.assigned = {}
        busy = {t for t in executing.values() if t}
        for r, t in executing.items():
            if t and r in states:
                self.assigned[r] = (t, 0.0)
        robots = [r for r in sorted(states) if not executing.get(r)]
        free = [t for t in tasks if t[0] not in busy]
        if not robots or not free:
            return
        pos = np.array([[t[2], t[3]] for t in free])
        big = -1e9
        u = np.full((len(robots), len(free)), big)
        for ri, r in enumerate(robots):
            p, s = self.profiles[r], states[r]
            w = p.weights
            dist = self.paths.get(r, self.path).distances((s.x, s.y), pos)
            bd = np.hypot(pos[:, 0] - p.base[0], pos[:, 1] - p.base[1])
            for ti, t in enumerate(free):
                if t[1] in p.type_utility:
                    u[ri, ti] = (w.type * p.type_utility[t[1]] - w.path * dist[ti]
                                 - w.battery * battery_pull(s.battery) * bd[ti]
                                 + w.health * s.health)
        rows, cols = linear_sum_assignment(u, maximize=True)
        for ri, ti in zip(rows, cols, strict=True):
            if u[ri, ti] > big:
                self.assigned[robots[ri]] = (free[ti][0], float(u[ri, ti]))


class OraclePlanner:
    """Reads its robot's assignment from an :class:`OracleCoordinator`."""

    name = "oracle"
    respects_claims = False  # the coordinator, not the replica, decides

    def __init__(self, coordinator: OracleCoordinator) -> None:
        self.coordinator = coordinator

    def plan(self, ctx: PlanContext) -> Plan:
        """The coordinator's assignment for this robot (if the replica knows the task)."""
        a = self.coordinator.assigned.get(ctx.profile.robot_id)
        if a is None or a[0] not in ctx.db:
            return Plan()
        t = ctx.db.get(a[0])
        assert t is not None
        return Plan([PlanStep(t.id, ctx.db.slot(t.id), a[1], 0.0,
                              EstState(t.x, t.y, ctx.state.battery, ctx.state.health))])


_REGISTRY: dict[str, Callable[..., Planner]] = {
    "paper": PaperPlanner,
    "uncoordinated": UncoordinatedPlanner,
    "greedy": GreedyPlanner,
    "nearest": NearestPlanner,
    "oracle": OraclePlanner,
}


def planner_names() -> list[str]:
    """Names accepted by :func:`make_planner`."""
    return sorted(_REGISTRY)


def make_planner(name: str, **kwargs: Any) -> Planner:
    """Build a planner by name.

    Args:
        name: One of :func:`planner_names`.
        **kwargs: Passed to the planner's constructor (``oracle`` needs ``coordinator``).

    Raises:
        ValueError: For an unknown name (the message lists the known ones).
    """
    try:
        cls = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; known: {planner_names()}") from None
    return cls(**kwargs)
