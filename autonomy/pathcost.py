"""Path costs: the per-cell cost the path planner searches, registered by name.

A path cost turns a robot's (merged) map into cost per metre per cell (``inf`` refused),
the grid that :class:`~autonomy.pathplan.GridPathCost` runs Dijkstra on for the task
planner's path terms and the driven path. The scenario names one per mission
(``mission.path_cost``), and a scheduled swap may change it mid-run.

* ``shortest`` — :func:`~autonomy.pathplan.traversal_cost` itself (the shortest
  traversable path, docs/design.md §5.5): the default, bit-identical to before.
* ``risk_aware`` — the same cost divided by the robot's relative speed on the cell's ground
  type, plus a weighted risk of slip or fall from ground type, slope and roughness, per
  robot kind (:class:`RiskProfile`; the paper's intelliRISK2 planner "actively considers
  the dangers and advantages of different ground types", §3.2). It reads the robot's own
  ground-type layer (:mod:`autonomy.ground_classifier`); a cell it has no label for costs
  what the ground-type prior says.

Contract (checked over every entry by ``missions/tools/conformance.py``): a finite cost
where ``shortest`` is finite, ``inf`` where it is, never below it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from autonomy.mapping import GridMap
from autonomy.pathplan import PlanConfig, traversal_cost
from autonomy.registry import Registry


class CellCost(Protocol):
    """Cost per metre per cell of a map: ``cell_cost(gmap, config, allowed)``."""

    def __call__(self, gmap: GridMap, config: PlanConfig,
                 allowed: np.ndarray | None = None) -> np.ndarray:
        """(ny, nx) float64, finite ≥ 1 where passable, ``inf`` where refused."""
        ...


@dataclass(frozen=True)
class RiskProfile:
    """How a robot kind fares on each ground type (codes of :mod:`worlds.ground`).

    Attributes:
        speed: Relative speed on bedrock, gravel, gully floor, loose sand (≤ 1): the
            benefit of firm ground (a trot's feet sink and slide back in sand).
        slip: Slip propensity per type, 0..1 (sand gives under a stance foot).
        slip_slope_deg: Slope at which the slip risk doubles (slopes make a slip a slide).
        fall_slope_deg: Slope at which the fall risk reaches 1 (the robot's margin).
        rough_ref_m: Roughness at which the trip risk reaches 1.
        weight: Cost per metre of a risk of 1 (against 1 per metre of free flat ground):
            how many metres of detour one unit of risk is worth.
        prior: Ground-type probabilities for a cell without a label (a badlands mix).
    """

    speed: tuple[float, float, float, float] = (1.0, 0.95, 0.9, 0.7)
    slip: tuple[float, float, float, float] = (0.05, 0.2, 0.3, 1.0)
    slip_slope_deg: float = 12.0
    fall_slope_deg: float = 25.0
    rough_ref_m: float = 0.05
    weight: float = 3.0
    prior: tuple[float, float, float, float] = (0.3, 0.4, 0.1, 0.2)


#: Per robot kind (estimates from the kinds' constants, not measurements, except the
#: hexapod's slopes): the quadrupeds trot, so sand and slope cost them most; wheels slip on
#: sand. The hexapod was thought sure-footed, but measured walking across slopes (a drive
#: across a side slope, then standing, at each tile's μ): upright on bedrock to 22°,
#: on gravel (0.7) to 14° (slid 1.9 m at 18°, fell at 22°), on gully floor (0.6) to 12° (slid
#: 2.8 m at 14°), on sand (0.5) to 12° (slid 1.5-3.7 m and fell at 14-22°): its sprawled legs
#: load the downhill feet sideways to the friction limit. Hence sand and fines cost it as
#: much as a quadruped, and its fall slope is 16°.
RISK_PROFILES: dict[str, RiskProfile] = {
    "default": RiskProfile(),
    "spot": RiskProfile(),
    "anymal": RiskProfile(fall_slope_deg=24.0),
    "husky": RiskProfile(speed=(1.0, 0.9, 0.85, 0.5), slip=(0.05, 0.2, 0.4, 1.0),
                         fall_slope_deg=20.0, rough_ref_m=0.04),
    "hexapod": RiskProfile(speed=(1.0, 0.95, 0.95, 0.85), slip=(0.02, 0.2, 0.4, 1.0),
                           slip_slope_deg=10.0, fall_slope_deg=16.0, rough_ref_m=0.08),
}


def risk_profile(kind: str) -> RiskProfile:
    """The profile of robot kind ``kind`` (``default`` for a kind without one)."""
    return RISK_PROFILES.get(kind, RISK_PROFILES["default"])


def register_risk_profile(kind: str, profile: RiskProfile) -> None:
    """Give robot kind ``kind`` its own risk profile (a new robot's module)."""
    if not isinstance(profile, RiskProfile):
        raise TypeError(f"risk profile of {kind!r} must be a RiskProfile, got {profile!r}")
    RISK_PROFILES[kind] = profile


@dataclass(frozen=True)
class PathCostContext:
    """What a path cost may know of its robot.

    Attributes:
        kind: The robot kind (``spot``).
        ground_labels: () -> (ny, nx) int8 ground type per map cell, -1 unknown (the
            robot's own classifications), or None when it classifies nothing.
    """

    kind: str = ""
    ground_labels: Callable[[], np.ndarray] | None = None


class Shortest:
    """The shortest traversable path: :func:`~autonomy.pathplan.traversal_cost`."""

    def __init__(self, ctx: PathCostContext | None = None) -> None:
        self.ctx = ctx

    def __call__(self, gmap: GridMap, config: PlanConfig,
                 allowed: np.ndarray | None = None) -> np.ndarray:
        return traversal_cost(gmap, config, allowed)


class RiskAware:
    """Shortest-path cost over relative speed, plus the weighted risk of slip and fall.

    Per passable cell with base cost ``c`` (``shortest``), ground type ``g``, slope ``θ``
    and roughness ``r`` (NaN on unknown cells, where only the type prior counts)::

        risk = slip[g] · (1 + (θ / slip_slope)²) + (θ / fall_slope)⁴ + (r / rough_ref)²
        cost = c / speed[g] + weight · risk

    ``speed ≤ 1`` and ``risk ≥ 0``, so the cost is never below ``shortest``'s; refused cells
    stay refused. The fall term is quartic: mild slopes cost little, near the margin a lot.
    """

    def __init__(self, ctx: PathCostContext | None = None) -> None:
        self.ctx = ctx or PathCostContext()
        self.profile = risk_profile(self.ctx.kind)

    def __call__(self, gmap: GridMap, config: PlanConfig,
                 allowed: np.ndarray | None = None) -> np.ndarray:
        base = traversal_cost(gmap, config, allowed)
        p = self.profile
        speed = np.asarray(p.speed, np.float64)
        slip = np.asarray(p.slip, np.float64)
        prior = np.asarray(p.prior, np.float64) / float(np.sum(p.prior))
        labels = self.ctx.ground_labels() if self.ctx.ground_labels is not None else None
        if labels is None:
            labels = np.full(base.shape, -1, np.int8)
        known = labels >= 0
        g = np.where(known, labels, 0).astype(np.int64)
        inv_speed = np.where(known, 1.0 / speed[g], float(prior @ (1.0 / speed)))
        slip_g = np.where(known, slip[g], float(prior @ slip))
        theta = np.nan_to_num(np.degrees(gmap.slope), nan=0.0)
        rough = np.nan_to_num(gmap.roughness, nan=0.0)
        risk = (slip_g * (1.0 + (theta / p.slip_slope_deg) ** 2)
                + (theta / p.fall_slope_deg) ** 4 + (rough / p.rough_ref_m) ** 2)
        with np.errstate(invalid="ignore"):
            out = base * inv_speed + p.weight * risk
        out[~np.isfinite(base)] = np.inf
        return out


# ---------------------------------------------------------------------- registry

_COSTS: Registry[type] = Registry("path cost", lambda c: isinstance(c, type) and callable(c),
                                  "a class whose instances are CellCost callables")


def register_path_cost(name: str, cls: type, *, builtin: bool = False) -> type:
    """Register a path-cost class ``cls(ctx: PathCostContext)`` under ``name``."""
    return _COSTS.register(name, cls, builtin=builtin)


def unregister_path_cost(name: str) -> None:
    """Remove a path cost added at run time (tests); those that ship stay."""
    _COSTS.unregister(name)


def path_cost_names() -> list[str]:
    """Registered path costs, sorted."""
    return _COSTS.names()


def make_path_cost(name: str, ctx: PathCostContext | None = None, **_: Any) -> CellCost:
    """A new instance of the path cost registered as ``name``.

    Raises:
        UnknownPartError: An unknown name (a ``ValueError``); the message lists the known ones.
    """
    return _COSTS.get(name)(ctx or PathCostContext())


register_path_cost("shortest", Shortest, builtin=True)
register_path_cost("risk_aware", RiskAware, builtin=True)

#: The default (ESRIC's, and every scenario's that names none).
DEFAULT_PATH_COST = "shortest"
