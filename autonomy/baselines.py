"""Baseline planners behind the same interface as the paper planner, and the registry.

* ``uncoordinated``: own utility only; blind to others' claims and bids, and keeps working a
  task after losing its claim (it stops only when it learns the task is done).
* ``greedy``: respects the claims in its replica, ignores others' utilities, one task at a
  time (o = u, depth 1).
* ``nearest``: the closest claimable task it is capable of.
* ``paper+makespan``: the paper's planner with a makespan-aware allocation (a simulated
  team schedule by the sufferage rule, :mod:`autonomy.makespan`).
* ``oracle``: centralized reference: a Hungarian assignment (maximum total utility) over all
  robots and all open tasks every cycle, with perfect instant knowledge of every robot's
  state and of the true task set (:class:`OracleCoordinator`, fed by the harness).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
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
from autonomy.utility import EuclideanPathCost, PathCostProvider, RobotProfile, utility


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

    def join(self, robot_id: str, profile: RobotProfile, path: PathCostProvider | None = None) -> None:
        """A robot joins the assignment with its profile and (optionally) its path costs."""
        self.profiles[robot_id] = profile
        if path is not None:
            self.paths[robot_id] = path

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
            dist = self.paths.get(r, self.path).distances((s.x, s.y), pos)
            bd = np.hypot(pos[:, 0] - p.base[0], pos[:, 1] - p.base[1])
            cap = np.array([t[1] in p.type_utility for t in free])
            c = np.array([p.type_utility.get(t[1], 0.0) for t in free], dtype=float)
            row = utility(p.weights, c, dist, s.battery, bd, s.health).total
            u[ri] = np.where(cap, row, big)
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


# ---------------------------------------------------------------------------- registry
# Every factory takes the same keywords (``path``, ``depth``, ``coordinator``, plus its
# planner's own options) and ignores the ones its planner does not use, so callers can pass
# all three uniformly.


def _paper(*, path: PathCostProvider | None = None, depth: int = 3,
           coordinator: OracleCoordinator | None = None, **kw: Any) -> Planner:
    return PaperPlanner(depth=depth, path=path, **kw)


def _makespan(*, path: PathCostProvider | None = None, depth: int = 3,
              coordinator: OracleCoordinator | None = None, **kw: Any) -> Planner:
    from autonomy.makespan import MakespanPlanner

    return MakespanPlanner(depth=depth, path=path, **kw)


def _depth_one(cls: type[_DepthOnePlanner]) -> Callable[..., Planner]:
    def factory(*, path: PathCostProvider | None = None, depth: int = 3,
                coordinator: OracleCoordinator | None = None, **kw: Any) -> Planner:
        return cls(path=path, **kw)

    factory.__name__ = f"make_{cls.name}"
    return factory


def _oracle(*, path: PathCostProvider | None = None, depth: int = 3,
            coordinator: OracleCoordinator | None = None, **kw: Any) -> Planner:
    if coordinator is None:
        raise ValueError("planner 'oracle' needs coordinator= (an OracleCoordinator)")
    return OraclePlanner(coordinator, **kw)


@dataclass(frozen=True)
class PlannerInfo:
    """A registered planner.

    Attributes:
        name: Registry name (scenario ``planner.name``, CLI ``--planner``).
        factory: ``factory(*, path=None, depth=3, coordinator=None, **kw) -> Planner``.
        centralized: Needs an :class:`OracleCoordinator` (perfect, instant knowledge of every
            robot and task; perfect comms) rather than only the robot's own replica.
    """

    name: str
    factory: Callable[..., Planner]
    centralized: bool = False


_REGISTRY: dict[str, PlannerInfo] = {}
_BUILTIN: frozenset[str] = frozenset()


def register_planner(name: str, factory: Callable[..., Planner], *, centralized: bool = False,
                     replace: bool = False) -> PlannerInfo:
    """Add a planner to the registry.

    Args:
        name: The planner's name.
        factory: Called as ``factory(path=..., depth=..., coordinator=..., **options)``; it
            must accept those three keywords (and ignore the ones it does not need).
        centralized: True for a planner that needs the coordinator (like ``oracle``).
        replace: Allow replacing an entry (never one that ships).

    Raises:
        ValueError: The name is taken, or ``factory`` is not callable.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"planner name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise ValueError(f"planner {name!r}: factory must be callable, got {factory!r}")
    if name in _REGISTRY and (not replace or name in _BUILTIN):
        raise ValueError(f"planner {name!r} is already registered")
    info = PlannerInfo(name, factory, bool(centralized))
    _REGISTRY[name] = info
    return info


def unregister_planner(name: str) -> None:
    """Remove a registered planner (for tests); the planners that ship cannot be removed."""
    if name in _BUILTIN:
        raise ValueError(f"planner {name!r} ships with fieldsim and cannot be unregistered")
    planner_info(name)  # raises for an unknown name
    del _REGISTRY[name]


register_planner("paper", _paper)
register_planner("uncoordinated", _depth_one(UncoordinatedPlanner))
register_planner("greedy", _depth_one(GreedyPlanner))
register_planner("nearest", _depth_one(NearestPlanner))
register_planner("oracle", _oracle, centralized=True)
# Issue 16: the paper's planner allocating by a simulated team schedule (autonomy/makespan.py).
register_planner("paper+makespan", _makespan)
_BUILTIN = frozenset(_REGISTRY)


def planner_names() -> list[str]:
    """Names accepted by :func:`make_planner`, sorted."""
    return sorted(_REGISTRY)


def planner_info(name: str) -> PlannerInfo:
    """The registry entry of planner ``name`` (``.centralized``: needs the coordinator).

    Raises:
        ValueError: For an unknown name (the message lists the known ones).
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown planner {name!r}; expected one of: {', '.join(planner_names())}"
        ) from None


def make_planner(name: str, **kwargs: Any) -> Planner:
    """Build a planner by name.

    Args:
        name: One of :func:`planner_names`.
        **kwargs: ``path=``, ``depth=`` (paper), ``coordinator=`` (centralized planners:
            oracle) and any planner-specific options; a planner ignores the three common
            keywords it does not use.

    Raises:
        ValueError: For an unknown name (the message lists the known ones), or a
            centralized planner without ``coordinator``.
    """
    return planner_info(name).factory(**kwargs)

# The ``paper+sweep`` planner (autonomy/sweep.py), an extension beside the shipped ones.
from autonomy import sweep as _sweep  # noqa: E402

_sweep.register()
