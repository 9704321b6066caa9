"""Sweep-like exploration: the ``paper+sweep`` planner and the ``sweep`` target generator.

The paper values an exploration task by a constant (``c(exploration)``) less its path
length, so a robot walks to the nearest frontier, stops there, and turns to the next one:
on ESRIC seed 1 it mapped 2.8 m² per metre walked where the sweep bound assumes 10 (the
lidar's 2 × 5 m swath). This module is a named extension that values exploration the way
a sweep earns area, in the manner of Burgard et al.'s coordinated exploration
(*Coordinated multi-robot exploration*, IEEE T-RO 21(3), 2005: utility of a target = the
unknown area it shows, less the area the teammates' targets will show, against its cost):

* **area along the way** — an exploration task is worth the unknown area within the
  mapping range of the straight walk from the robot to it and on past it for
  ``THROUGH_RANGES`` mapping ranges (a capsule of radius ``range`` round that segment,
  summed on 1 m blocks of the merged map), not only the disc at its end point: a walk that
  grazes unknown ground on the way is a sweep, and one that heads into the unknown (where
  the frontier recedes ahead of the robot) sweeps twice the width of one along its edge;
* **the mapping range used fully** — that capsule's radius is the mapping range itself
  (the paper's viewpoint counts a disc of range − 1.5 m), and the ``sweep`` generator
  measures each target's gain the same way;
* **teammates' plans discounted** — blocks within range of a task a teammate bid for or
  claims (its broadcast plan) count ``1 − team_discount`` of their area: that robot will
  see them;
* **heading** — a turn away from the robot's heading costs ``turn_m_per_rad`` metres more
  (on top of the turn cost the path source already adds), so a robot keeps sweeping
  forward instead of turning back for a frontier behind it.

The value enters the paper's utility as a per-task addition to the type constant (area ×
``gain_per_m2``, in metres of path: at the default ``1 / range`` a detour of L metres pays
when it reveals what L metres along the frontier's edge would, range·L; ``1 / (2·range)``,
the bound's swath, moved t99 on seed 1 from 765 to 663 s, ``1 / range`` with the walk on
past the target to 519 s); everything else is the
paper planner (:class:`~autonomy.planner.PaperPlanner`) unchanged — bids, floor,
hysteresis, contests, branch-and-bound (the value is a constant per candidate, so the
straight-line bound stays a bound).

The planner reads the merged map and the robot's pose from its path source
(``PlannerPathCost``: ``.grid.gmap`` and ``.pose``) or from ``gmap=`` given directly; the
mission area from the ``sweep`` generator (:func:`note_arena`), else the whole map.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import replace
from typing import Any

import numpy as np
from scipy import ndimage

from autonomy.follower import wrap_angle
from autonomy.frontiers import FrontierConfig, FrontierTarget, find_targets
from autonomy.mapping import GridMap
from autonomy.planner import PaperPlanner, Plan, PlanContext, candidates, select_plan
from autonomy.tasks import kind_index
from autonomy.utility import PathCostProvider

_EXPLORATION = kind_index("exploration")

#: Edge of the blocks the unknown area is summed on, metres: 25 map cells per block keeps a
#: cycle's capsule sums at ~10⁵ distance evaluations for 100 candidates on ESRIC's arena.
BLOCK_M = 1.0
#: Share of a block's area a teammate's planned target within range takes away (Burgard et
#: al. discount the cells near another robot's target by the probability it sees them;
#: a teammate that bid for a task walks there, so most of it).
TEAM_DISCOUNT = 0.8
#: Metres of path one radian of turn away from the heading costs (on top of the path
#: source's turn cost): about what Spot walks in the second a 60° turn and its lateral-
#: acceleration cap cost.
TURN_M_PER_RAD = 1.0
#: The walk valued goes on past an exploration target this many mapping ranges, straight
#: on: a robot walking into the unknown maps 2·range per metre, one walking along the
#: frontier's edge half that, and only the walk beyond the viewpoint tells them apart.
THROUGH_RANGES = 1.0
#: Metres of path one m² of unknown is worth, times the mapping range: 1 / range pays a
#: metre of detour for what a metre of walk along the frontier's edge maps (range m²).
GAIN_RANGE_M = 1.0
#: Unknown pockets no larger than this (m²) ringed mostly by obstacle cells are out of
#: sight for good (the habitat's roof: its rim was 78 % wall on ESRIC seed 1; rock shadows
#: and the open pockets left at 300-420 s had 0-33 %): they count as no one's gain.
SEALED_MAX_M2 = 20.0
SEALED_WALL_SHARE = 0.7
#: Whether the ``sweep`` generator leaves sealed pockets out. Off: on ESRIC seeds 1-5 it
#: gave t99 495 / 651 / 564 / 681 / 700 s against 519 / 649 / 629 / 688 / 549 s without
#: (median 651 vs 629 s; seeds 1, 3, 4 better, 5 worse by 151 s): no gain shown yet.
SEAL_POCKETS = False
#: Tried and left out (session 7, ESRIC seed 1): weighting the area of small open unknown
#: pockets (≤ 30 m², sealed ones excepted) 3× in the sweep value, so a robot clears a pocket
#: before it walks away — t99 666 s against 514 s, observable t99 569 against 435 s.
#: A chunk of frontier is at most this many mapping ranges long for the ``sweep`` generator.
SWEEP_EXTENT_RANGES = 1.0


# ------------------------------------------------------------------------ the area


_ARENAS: dict[int, tuple[weakref.ref, np.ndarray]] = {}


def note_arena(gmap: GridMap, arena: np.ndarray) -> None:
    """Remember the mission area of ``gmap`` (the ``sweep`` generator calls this), so the
    planner counts only unknown ground inside it."""
    _ARENAS[id(gmap)] = (weakref.ref(gmap), arena)
    for k in [k for k, (r, _) in _ARENAS.items() if r() is None]:
        del _ARENAS[k]


def arena_of(gmap: GridMap) -> np.ndarray | None:
    """The mission area noted for ``gmap``, or None."""
    hit = _ARENAS.get(id(gmap))
    return hit[1] if hit is not None and hit[0]() is gmap else None


def unknown_blocks(gmap: GridMap, arena: np.ndarray | None = None,
                   block_m: float = BLOCK_M) -> tuple[np.ndarray, np.ndarray]:
    """Unknown area per block of the map, for the blocks that have some.

    Args:
        gmap: The (merged) map; a cell is unknown while nobody observed it.
        arena: (ny, nx) bool mission area (None: the whole map).
        block_m: Block edge, metres (rounded to whole cells).

    Returns:
        ``(centres (K, 2), area (K,) m²)`` of the blocks with unknown cells.
    """
    spec = gmap.spec
    k = max(1, int(round(block_m / spec.resolution)))
    unknown = gmap.count == 0
    if arena is not None:
        unknown = unknown & arena
    ny, nx = unknown.shape
    py, px = -ny % k, -nx % k
    u = np.pad(unknown, ((0, py), (0, px))).reshape((ny + py) // k, k, (nx + px) // k, k)
    area = u.sum(axis=(1, 3)) * spec.resolution**2
    by, bx = np.nonzero(area)
    r = spec.resolution
    centres = np.column_stack([spec.origin[0] + (bx * k + 0.5 * k) * r,
                               spec.origin[1] + (by * k + 0.5 * k) * r])
    return centres, area[by, bx].astype(np.float64)


def segment_distances(points: np.ndarray, start: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(N, K) distance of each of K points to each of the N segments ``start → ends[i]``."""
    ab = ends - start  # (N, 2)
    ap = points - start  # (K, 2)
    ll = np.maximum((ab**2).sum(axis=1), 1e-12)  # (N,)
    t = np.clip((ab @ ap.T) / ll[:, None], 0.0, 1.0)  # (N, K)
    dx = ap[None, :, 0] - t * ab[:, None, 0]
    dy = ap[None, :, 1] - t * ab[:, None, 1]
    return np.hypot(dx, dy)


def swept_gain(centres: np.ndarray, area: np.ndarray, start: np.ndarray, goals: np.ndarray,
               radius: float, teammates: np.ndarray | None = None,
               team_discount: float = TEAM_DISCOUNT, through: float = 0.0) -> np.ndarray:
    """Unknown area (m²) within ``radius`` of the walk from ``start`` to each goal.

    Args:
        centres: (K, 2) block centres; ``area``: (K,) their unknown area.
        start: (2,) the robot's position.
        goals: (N, 2) candidate targets.
        radius: The mapping range, metres.
        teammates: (T, 2) targets of the teammates' plans; blocks within ``radius`` of one
            count ``1 − team_discount`` of their area.
        team_discount: See above.
        through: The walk goes on this far past the goal, straight on (metres): an
            exploration viewpoint is a waypoint, and the frontier recedes ahead of it.

    Returns:
        (N,) area each walk would reveal.
    """
    goals = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    if len(goals) == 0 or len(centres) == 0:
        return np.zeros(len(goals))
    w = area
    if teammates is not None and len(teammates):
        tm = np.asarray(teammates, dtype=np.float64).reshape(-1, 2)
        near = np.zeros(len(centres), dtype=bool)
        for p in tm:  # a handful of tasks: a loop keeps memory at K
            near |= np.hypot(centres[:, 0] - p[0], centres[:, 1] - p[1]) <= radius
        w = np.where(near, area * (1.0 - team_discount), area)
    start = np.asarray(start, dtype=np.float64).reshape(2)
    if through > 0:
        v = goals - start
        n = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9)
        goals = goals + through * v / n[:, None]
    d = segment_distances(centres, start, goals)
    return (d <= radius).astype(np.float64) @ w


# ------------------------------------------------------------------------ the planner


class SweepPlanner(PaperPlanner):
    """The paper planner with exploration tasks valued by the area their walk sweeps.

    Args:
        depth: Planning depth.
        path: Path source; a ``PlannerPathCost`` also gives the map (``.grid.gmap``) and
            the pose (``.pose``).
        gmap: The merged map, when ``path`` does not carry it (tests, benches).
        gain_per_m2: Metres of path one m² of unknown is worth (None: ``GAIN_RANGE_M`` /
            range).
        team_discount: Share of a block the teammates' planned targets take away.
        turn_m_per_rad: Extra metres per radian of turn away from the heading.
        through: How far the valued walk goes on past the target, in mapping ranges.
        **kw: The paper planner's options (floor, hysteresis, contest_margin, ...).
    """

    name = "paper+sweep"

    def __init__(self, depth: int = 3, path: PathCostProvider | None = None,
                 gmap: GridMap | None = None, gain_per_m2: float | None = None,
                 team_discount: float = TEAM_DISCOUNT, turn_m_per_rad: float = TURN_M_PER_RAD,
                 through: float = THROUGH_RANGES, **kw: Any) -> None:
        super().__init__(depth=depth, path=path, **kw)
        self.gmap = gmap
        self.gain_per_m2 = gain_per_m2
        self.team_discount = team_discount
        self.turn_m_per_rad = turn_m_per_rad
        self.through = through
        #: The last cycle's sweep values (task id → metres of utility), for logs and tests.
        self.last_values: dict[str, float] = {}

    def _map(self) -> GridMap | None:
        if self.gmap is not None:
            return self.gmap
        return getattr(getattr(self.path, "grid", None), "gmap", None)

    def sweep_values(self, ctx: PlanContext, slots: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Metres of utility each exploration candidate (replica ``slots`` at ``pos``) adds."""
        gmap = self._map()
        if gmap is None or len(slots) == 0:
            return np.zeros(len(slots))
        radius = float(gmap.config.mapping_range)
        centres, area = unknown_blocks(gmap, arena_of(gmap))
        db, n = ctx.db, ctx.db.n
        # The teammates' broadcast plans: tasks they bid for this cycle or hold claims on.
        theirs = np.zeros(n, dtype=bool)
        if ctx.others_max is not None:
            theirs |= np.isfinite(ctx.others_max[:n])
        theirs |= db.other_until[:n] > ctx.now
        theirs &= ~db.mine[:n]
        gain = swept_gain(centres, area, np.array([ctx.state.x, ctx.state.y]), pos, radius,
                          db.pos[:n][theirs], self.team_discount, self.through * radius)
        per_m2 = self.gain_per_m2 if self.gain_per_m2 is not None else GAIN_RANGE_M / radius
        value = per_m2 * gain
        pose = getattr(self.path, "pose", None)
        if pose is not None and math.hypot(pose[0] - ctx.state.x, pose[1] - ctx.state.y) < 0.05:
            heading = np.arctan2(pos[:, 1] - ctx.state.y, pos[:, 0] - ctx.state.x)
            value = value - self.turn_m_per_rad * np.abs(wrap_angle(heading - pose[2]))
        return value

    def plan(self, ctx: PlanContext) -> Plan:
        """The paper's plan with each exploration candidate's sweep value added."""
        c = candidates(ctx, True, True, self.floor, self.contest_margin)
        expl = np.flatnonzero(ctx.db.kind[c.slot] == _EXPLORATION)
        values = self.sweep_values(ctx, c.slot[expl], c.pos[expl])
        c.type_u = c.type_u.astype(np.float64, copy=True)
        c.type_u[expl] += values
        ids = ctx.db.ids()
        self.last_values = {ids[int(s)]: float(v) for s, v in zip(c.slot[expl], values, strict=True)}
        return select_plan(ctx, c, self.depth, self.path, self.hysteresis, self.exhaustive,
                           spread_per_m=self.spread_per_m)


def _sweep_planner(*, path: PathCostProvider | None = None, depth: int = 3,
                   coordinator: Any = None, **kw: Any) -> SweepPlanner:
    return SweepPlanner(depth=depth, path=path, **kw)


# ------------------------------------------------------------------------ the targets


def sealed_pockets(gmap: GridMap, arena: np.ndarray, max_m2: float = SEALED_MAX_M2,
                   wall_share: float = SEALED_WALL_SHARE) -> np.ndarray:
    """(ny, nx) bool: unknown arena pockets of at most ``max_m2`` whose rim (the known
    cells round them) is at least ``wall_share`` obstacle — walls the lidar saw, with a
    top it cannot (a few stray roof hits look like ground, so the rim is a share, not all)."""
    unknown = (gmap.count == 0) & arena
    eight = np.ones((3, 3), dtype=bool)
    lab, n = ndimage.label(unknown, structure=eight)
    if n == 0:
        return np.zeros_like(unknown)
    rim = ndimage.binary_dilation(unknown, structure=eight) & ~unknown & arena
    owner = ndimage.maximum_filter(lab, size=3)[rim]  # the pocket each rim cell borders
    wall = (gmap.count > 0) & ~gmap.traversable
    total = np.bincount(owner, minlength=n + 1)
    walls = np.bincount(owner, weights=wall[rim], minlength=n + 1)
    size = np.bincount(lab.ravel(), minlength=n + 1) * gmap.spec.resolution**2
    sealed = (walls >= wall_share * np.maximum(total, 1)) & (total > 0) & (size <= max_m2)
    sealed[0] = False
    return sealed[lab]


class SweepTargets:
    """The ``sweep`` generator: frontier targets measured over the whole mapping range.

    The frontiers of :func:`~autonomy.frontiers.find_targets` with each chunk up to one
    mapping range long and its gain counted within the mapping range (the paper's: 4 m
    chunks, range − 1.5 m), so there are fewer, farther-apart stops, each worth a full
    lidar disc. With ``SEAL_POCKETS`` (off by default), sealed pockets
    (:func:`sealed_pockets`) are left out of the mission area it searches and notes for
    the ``paper+sweep`` planner: a viewpoint next to the habitat counted its roof as gain.
    """

    def __init__(self, ctx: Any = None) -> None:
        self.ctx = ctx

    def __call__(self, gmap: GridMap, arena: np.ndarray,
                 config: FrontierConfig | None = None) -> list[FrontierTarget]:
        if SEAL_POCKETS:
            arena = arena & ~sealed_pockets(gmap, arena)
        note_arena(gmap, arena)
        cfg = config or FrontierConfig()
        r = float(gmap.config.mapping_range)
        cfg = replace(cfg, view_radius=max(cfg.view_radius, r),
                      max_extent=max(cfg.max_extent, SWEEP_EXTENT_RANGES * r))
        return find_targets(gmap, arena, cfg)


def register() -> None:
    """Register ``paper+sweep`` (planners) and ``sweep`` (target generators); idempotent."""
    from autonomy.baselines import planner_names, register_planner
    from autonomy.targets import register_target_generator, target_generator_names

    if SweepPlanner.name not in planner_names():
        register_planner(SweepPlanner.name, _sweep_planner)
    if "sweep" not in target_generator_names():
        register_target_generator("sweep", SweepTargets, builtin=True)
