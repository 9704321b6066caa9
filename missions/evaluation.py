"""What a run is scored on: small named evaluation terms, each one function.

Like a reward made of named terms, the summary is a dict of sections, each computed by one
registered term from a :class:`RunRecord` — what the mission gathered from the simulator's
side of the robots, the agents' reports, mission control, the network and the invariant
checker. A scenario's ``mission.evaluation`` names the terms it wants; a new one is a
function and one :func:`register_term` line.

Terms that ship: ``coverage``, ``robots``, ``tasks``, ``science``, ``comms``,
``reliability``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from autonomy.mapping import GridSpec
from autonomy.registry import Registry
from autonomy.science import DepositMapper
from autonomy.tasks import Stage, Task
from missions.effort import EffortTracker, duplicated_effort
from missions.ledger import AgentLedger
from missions.metrics import iou, polygon_area, sweep_bound_s, time_to_fraction
from missions.robot_sim import RobotSim

#: Ground-analysis progress is reported at 35 min, the field team's time to map ESRIC.
GRID_CHECKPOINT_S = 35 * 60.0


def unseeable_cells(world: Any, spec: GridSpec, sensor_height_m: float) -> np.ndarray:
    """(ny, nx) bool: ground no robot's lidar can observe — under a structure whose roof
    stands higher above the ground than ``sensor_height_m``.

    The elevation map marks a cell observed once a beam ends in it; from the ground a
    lidar sees a structure's walls but never a roof above it (ESRIC's habitat is 2.2 m
    tall, its lander 1.2 m, the lidars sit at 0.5-0.8 m), so those cells can be mapped only
    where a wall hit happens to fall in them. Rocks are not structures: their tops are in
    view. Cells are tested by their centres, as :meth:`GridSpec.polygon_mask` does.
    """
    ny, nx = spec.shape
    r = spec.resolution
    xs = spec.origin[0] + (np.arange(nx) + 0.5) * r
    ys = spec.origin[1] + (np.arange(ny) + 0.5) * r
    x, y = np.meshgrid(xs, ys)
    hidden = np.zeros(spec.shape, dtype=bool)
    for st in getattr(world, "structures", ()):
        ground = float(world.terrain.height_at(st.center[0], st.center[1]))
        if st.center[2] + st.half_size[2] - ground <= sensor_height_m:
            continue  # a low box: its top is in view
        c, sn = np.cos(st.yaw), np.sin(st.yaw)
        dx, dy = x - st.center[0], y - st.center[1]
        u, v = c * dx + sn * dy, -sn * dx + c * dy
        hidden |= (np.abs(u) < st.half_size[0]) & (np.abs(v) < st.half_size[1])
    return hidden


class CoverageTracker:
    """Coverage of the arena over time, who saw each cell first, explorer overlap.

    Beside the coverage of the whole arena (the figure regressed since the first release)
    it keeps the coverage of its *observable* part — the arena less ``hidden`` cells no
    robot can observe (:func:`unseeable_cells`) — the figure set against the sweep bound.

    Args:
        spec: The map grid.
        arena: The mission area polygon.
        hidden: (ny, nx) bool cells no robot can observe (None: none).
    """

    def __init__(self, spec: GridSpec, arena: np.ndarray, hidden: np.ndarray | None = None) -> None:
        self.spec = spec
        self.arena = arena
        self.arena_mask = spec.polygon_mask(arena)
        #: The arena cells a robot can observe.
        self.observable = self.arena_mask & ~hidden if hidden is not None else self.arena_mask
        self._n_observable = max(int(self.observable.sum()), 1)
        #: Coverage of the observable arena over time.
        self.curve_observable: list[tuple[float, float]] = [(0.0, 0.0)]
        self.first_seen = np.full(spec.shape, -1, np.int8)
        #: Sim time each cell was first seen (NaN: not yet).
        self.first_seen_t = np.full(spec.shape, np.nan, np.float32)
        self.curve: list[tuple[float, float]] = [(0.0, 0.0)]
        #: Explorer overlap when coverage first reached 99 % (None until then).
        self.overlap_at_t99: float | None = None

    def update(self, t: float, masks: list[np.ndarray], explorers: list[bool]) -> float:
        """Fold in every robot's observed cells (team order); returns the coverage."""
        for i, obs in enumerate(masks):
            new = obs & (self.first_seen < 0)
            self.first_seen[new] = i
            self.first_seen_t[new] = t
        # One union of the masks for both curves (autonomy.mapshare.coverage_fraction's
        # figure, on the arena mask made once).
        union = np.zeros(self.spec.shape, dtype=bool)
        for m in masks:
            union |= m
        arena = self.arena_mask
        cov = float((union & arena).sum() / arena.sum()) if arena.any() else 0.0
        self.curve.append((round(t, 2), round(float(cov), 5)))
        seen = int((union & self.observable).sum())
        self.curve_observable.append((round(t, 2), round(seen / self._n_observable, 5)))
        if self.overlap_at_t99 is None and cov >= 0.99:
            self.overlap_at_t99 = self.overlap(masks, explorers)
        return cov

    def overlap(self, masks: list[np.ndarray], explorers: list[bool]) -> float | None:
        """Share of the arena the explorers observed that more than one of them observed.

        The paper credits look-ahead and communicated utilities for robots exploring separate
        areas; this is the figure that shows whether they do (0: no cell seen twice).
        """
        seen = [m & self.arena_mask for m, e in zip(masks, explorers, strict=True) if e]
        if len(seen) < 2:
            return None
        count = np.sum(seen, axis=0)
        union = int((count >= 1).sum())
        return round(float((count >= 2).sum()) / union, 4) if union else None


@dataclass
class RunRecord:
    """Everything the evaluation terms read, gathered by the mission at the end of a run."""

    t_end: float
    mapping_range: float
    arena: np.ndarray
    sims: list[RobotSim]
    ledgers: dict[str, AgentLedger]
    coverage: CoverageTracker
    mc: Any  # missions.control.MissionControl
    checker: Any  # missions.invariants.InvariantChecker
    net: Any  # autonomy.network.SimNetwork
    world: Any
    science: tuple[tuple[float, float], float, float]
    titanium_threshold: float
    blackouts: list[tuple[float, float]]
    intruders: list = field(default_factory=list)
    quiesce_s: float | None = None
    #: Where each robot's time went and its pursuits (None: not tracked).
    effort: EffortTracker | None = None
    #: The mission log, (t, kind, text) (terms that count logged events read it).
    events: list = field(default_factory=list)
    #: When the first scheduled fault struck (None: none did); area shares are also
    #: reported for what was mapped after it (who took over the work).
    first_fault_s: float | None = None
    #: Indoor missions: each live robot's unacknowledged outbox messages at the end, by
    #: sequence number (None: not read, e.g. agents in their own processes).
    outbox_left: dict[str, list[int]] | None = None

    @cached_property
    def reliability(self) -> dict:
        """The invariant checker's report plus the end-of-run figures (computed once)."""
        rel = self.checker.report(self.t_end)
        bad_ids = {i.node_id for i in self.intruders}
        rel["final_heal_s"] = round(self.t_end, 2)
        rel["converged_after_final_heal_s"] = self.quiesce_s
        rel["intruder_sent"] = sum(sum(i.sent.values()) for i in self.intruders)
        rel["intruder_accepted"] = sum(
            1 for tk in self.task_union.values() if tk.creator in bad_ids or tk.owner in bad_ids)
        return rel

    @cached_property
    def task_union(self) -> dict[str, Task]:
        """Every task id any live replica holds, in its newest state."""
        union: dict[str, Task] = {}
        reps = [self.ledgers[s.name].tasks for s in self.sims if s.alive] + [tuple(self.mc.db.tasks)]
        for rep in reps:
            for tk in rep:
                cur = union.get(tk.id)
                if cur is None or tk.version > cur.version:
                    union[tk.id] = tk
        return union

    @cached_property
    def duplicated(self) -> dict[str, float | int]:
        """Duplicated effort (:func:`missions.effort.duplicated_effort`), computed once."""
        completions = [(t, s.name, tid) for s in self.sims
                       for t, tid, _kind in self.ledgers[s.name].completed]
        pursuits = self.effort.pursuits if self.effort is not None else []
        return duplicated_effort(completions, self.checker.executions, pursuits)

    def explorer_flags(self) -> list[bool]:
        """Which robots explore (team order)."""
        return [self.ledgers[s.name].explorer for s in self.sims]

    def masks(self) -> list[np.ndarray]:
        """Every robot's observed cells (team order)."""
        return [self.ledgers[s.name].observed for s in self.sims]

    def deposit(self) -> DepositMapper | None:
        """The team's deposit outline from every ground sample the robots reported."""
        samples = [g for s in self.sims for g in self.ledgers[s.name].ground_samples]
        if not any(s.caps.arm for s in self.sims):
            return None
        return deposit_from_samples(self.science, samples)


def deposit_from_samples(science: tuple[tuple[float, float], float, float],
                         samples: list[tuple[float, float, float]]) -> DepositMapper:
    """A deposit mapper holding ``samples`` (x, y, TiO2) in the order they were taken."""
    origin, spacing, threshold = science
    dep = DepositMapper(origin, spacing, threshold)
    for x, y, v in samples:
        dep.add_sample((x, y), v, inside=None)
    return dep


Term = Callable[[RunRecord], dict]
_TERMS: Registry[Term] = Registry("evaluation term", callable, "a function of a RunRecord",
                                  ordered=True)


def register_term(name: str, fn: Term, *, builtin: bool = False) -> None:
    """Register an evaluation term: ``fn(record) -> dict`` becomes ``summary[name]``."""
    _TERMS.register(name, fn, builtin=builtin)


def unregister_term(name: str) -> None:
    """Remove a term added at run time (tests); those that ship stay."""
    _TERMS.unregister(name)


def term_names() -> list[str]:
    """Registered evaluation terms, in registration order."""
    return _TERMS.names()


def evaluate(record: RunRecord, names: list[str]) -> dict[str, dict]:
    """The named terms' sections, in order.

    Raises:
        UnknownPartError: An unknown term; the message lists what exists.
    """
    return {n: _TERMS.get(n)(record) for n in names}


# ---------------------------------------------------------------------- the terms


def coverage_term(rec: RunRecord) -> dict:
    """Coverage over time, t90/95/99, the sweep bound and the explorers' overlap."""
    cov = rec.coverage
    curve = cov.curve
    area = polygon_area(rec.arena)
    explorers = [s for s, e in zip(rec.sims, rec.explorer_flags(), strict=True) if e]
    bound = sweep_bound_s(area, [rec.mapping_range] * len(explorers),
                          [s.caps.top_speed for s in explorers])
    t99 = time_to_fraction(curve, 0.99)
    # The same against the observable arena (roofs out of every lidar's sight left out).
    obs_m2 = float(cov.observable.sum()) * float(cov.spec.resolution) ** 2
    hidden_m2 = float((cov.arena_mask & ~cov.observable).sum()) * float(cov.spec.resolution) ** 2
    bound_obs = sweep_bound_s(max(area - hidden_m2, 0.0), [rec.mapping_range] * len(explorers),
                              [s.caps.top_speed for s in explorers])
    t99_obs = time_to_fraction(cov.curve_observable, 0.99)
    return {
        "area_m2": round(area, 1),
        "final": curve[-1][1],
        "curve": curve,
        "t90_s": time_to_fraction(curve, 0.90),
        "t95_s": time_to_fraction(curve, 0.95),
        "t99_s": t99,
        "sweep_bound_s": round(bound, 1),
        "t99_over_sweep_bound": round(t99 / bound, 2) if t99 else None,
        "observable": {
            "area_m2": round(obs_m2, 1),
            "hidden_m2": round(hidden_m2, 1),
            "final": cov.curve_observable[-1][1],
            "t90_s": time_to_fraction(cov.curve_observable, 0.90),
            "t99_s": t99_obs,
            "sweep_bound_s": round(bound_obs, 1),
            "t99_over_sweep_bound": round(t99_obs / bound_obs, 2) if t99_obs else None,
        },
        "mapping_range_m": rec.mapping_range,
        # At 99 % coverage (at the end if never reached): seen by ≥ 2 explorers.
        "explorer_overlap": (cov.overlap_at_t99 if cov.overlap_at_t99 is not None
                             else cov.overlap(rec.masks(), rec.explorer_flags())),
    }


def robots_term(rec: RunRecord) -> dict:
    """Per robot: distance, area share, tasks done, battery, health, falls, where the time
    went (``time_s``: :data:`missions.effort.CATEGORIES`) and the area it mapped first per
    metre walked."""
    cov = rec.coverage
    arena_cells = max(int(cov.arena_mask.sum()), 1)
    cell_m2 = float(cov.spec.resolution) ** 2
    after = None
    if rec.first_fault_s is not None:
        # Cells first seen after the fault (NaN compares False: never-seen cells are out).
        after = cov.arena_mask & (cov.first_seen_t >= rec.first_fault_s)
    robots = {}
    for i, s in enumerate(rec.sims):
        led = rec.ledgers[s.name]
        first = int(((cov.first_seen == i) & cov.arena_mask).sum())
        robots[s.name] = {
            "kind": s.kind,
            "distance_m": round(s.distance, 2),
            "area_share": round(first / arena_cells, 4),
            "new_area_m2": round(first * cell_m2, 1),
            "new_m2_per_m": round(first * cell_m2 / s.distance, 2) if s.distance > 0 else None,
            "time_s": rec.effort.time_budget(s.name) if rec.effort is not None else None,
            "tasks_done": dict(Counter(kind for _t, _id, kind in led.completed)),
            "battery_min": round(s.battery_min, 4),
            "battery_end": round(s.battery.charge, 4),
            "health_end": round(s.health.health, 3),
            "health_min": round(s.health_min, 3),
            # The share of its scored time it read healthy (≥ 0.9): normal gait and turning
            # must not read as damage.
            "healthy_fraction": round(s.healthy_s / s.health_time_s, 4) if s.health_time_s > 0 else None,
            "falls": s.falls,
            # Loaded feet that slid (missions/slips.py), not swing feet scuffing.
            "slips": s.slips.count,
            # Cautious slowdown episodes (None: off, or a kind without one).
            "caution_triggers": getattr(getattr(s.handle.controller, "caution", None), "triggers", None),
            "recoveries": s.recoveries,
            "time_down_s": round(s.down_s, 1),
            "alive": s.alive,
            "map_bytes_sent": led.map_bytes_sent,
        }
        if after is not None:
            n_after = int(after.sum())
            robots[s.name]["area_share_after_fault"] = (
                round(int((after & (cov.first_seen == i)).sum()) / n_after, 4) if n_after else None)
    return robots


def tasks_term(rec: RunRecord) -> dict:
    """Tasks by kind: created, done, open, closed as pointless; duplicated effort; lost.

    ``duplicated_work_s`` is the work of everyone but a task's first completer; the walk
    toward tasks a teammate completed first is ``duplicated_walk_m`` / ``_s``
    (:func:`missions.effort.duplicated_effort`).
    """
    union = rec.task_union.values()
    rel = rec.reliability
    dup = rec.duplicated
    return {
        "created": dict(Counter(tk.kind for tk in union)),
        "done": dict(Counter(tk.kind for tk in union if tk.stage == Stage.DONE)),
        "open": dict(Counter(tk.kind for tk in union if tk.stage == Stage.LIVE)),
        "closed_pointless": dict(Counter(tk.kind for tk in union if tk.stage == Stage.CANCELLED)),
        "duplicated_work_s": dup["duplicated_work_s"],
        "duplicated_walk_m": dup["duplicated_walk_m"],
        "duplicated_walk_s": dup["duplicated_walk_s"],
        "done_twice": dup["done_twice"],
        "extra_completions": dup["extra_completions"],
        "lost": rel["lost"],
    }


def science_term(rec: RunRecord) -> dict:
    """Ground samples, the grid's progress at 35 min, the deposit's IoU, rocks."""
    arm = [s for s in rec.sims if s.caps.arm]
    ground = [g for s in arm for g in rec.ledgers[s.name].ground_samples]
    mc = rec.mc
    grid_ids = {tk.id for tk in mc.db.tasks if tk.kind == "ground_analysis" and tk.params.get("grid")}
    grid_done_35 = sum(1 for s in arm for t, tid, kind in rec.ledgers[s.name].completed
                       if kind == "ground_analysis" and tid in grid_ids and t <= GRID_CHECKPOINT_S)
    dep = rec.deposit()
    deposit_iou = None
    tio2 = rec.world.fields.get("TiO2")
    if tio2 is not None and dep is not None:
        spec = rec.coverage.spec
        gx, gy = spec.centers()
        xy = np.column_stack([gx.ravel(), gy.ravel()])
        inside = rec.coverage.arena_mask.ravel()
        truth = np.asarray(tio2.value_at(xy[:, 0], xy[:, 1])) >= rec.titanium_threshold
        est = dep.outline(xy)
        deposit_iou = round(iou(est[inside], truth[inside]), 3) if truth[inside].any() else None
    rock_tasks = [tk for tk in mc.db.tasks if tk.kind == "rock_candidate"]
    found = {tk.id for s in rec.sims for tk in rec.ledgers[s.name].tasks if tk.kind == "rock_candidate"}
    decisions = mc.desk.decisions
    analysed = [r for s in arm for r in rec.ledgers[s.name].analysed_rocks]
    n_grid = len(mc.grid_points)
    return {
        "ground_samples": len(ground),
        "ground_grid_points": n_grid,
        "ground_grid_fraction_at_35min": round(grid_done_35 / n_grid, 3) if n_grid else None,
        "titanium_positive_samples": dep.positives if dep is not None else 0,
        "deposit_iou": deposit_iou,
        "rocks_found": len(found) or len(rock_tasks),
        "rocks_reviewed": len(decisions),
        "rocks_confirmed": sum(1 for dd in decisions if dd.analyse),
        "rocks_truly_science": sum(1 for dd in decisions if dd.truth),
        "rocks_analysed": len(analysed),
        "science_rocks_in_world": sum(1 for rk in rec.world.rocks if rk.science),
        **science_seen(rec),
    }


def science_seen(rec: RunRecord) -> dict:
    """When the team first saw each science rock in the arena: the earliest first-seen time
    (the coverage tracker's, at its 5 s updates, over every robot's own map) of the map
    cells within the rock's radius plus one cell of its centre.

    ``t80_science_s`` is the time 80 % of the science rocks in the arena had been seen (None:
    never); the novelty target generator is meant to bring it earlier.
    """
    cov = rec.coverage
    spec = cov.spec
    first: list[float] = []
    for rk in rec.world.rocks:
        if not rk.science:
            continue
        c = np.asarray(rk.center[:2], np.float64)
        iy, ix = spec.cell_of(c)
        if not (spec.contains_cell(iy, ix)[0] and cov.arena_mask[iy[0], ix[0]]):
            continue
        k = int(np.ceil(rk.radius / spec.resolution)) + 1
        y0, x0 = max(int(iy[0]) - k, 0), max(int(ix[0]) - k, 0)
        y1, x1 = min(int(iy[0]) + k + 1, spec.shape[0]), min(int(ix[0]) + k + 1, spec.shape[1])
        gy, gx = np.mgrid[y0:y1, x0:x1]
        ctr = spec.center_of(gy.ravel(), gx.ravel())
        near = np.hypot(*(ctr - c).T) <= rk.radius + spec.resolution
        ts = cov.first_seen_t[gy.ravel()[near], gx.ravel()[near]].astype(np.float64)
        ts = ts[~np.isnan(ts)]
        first.append(float(ts.min()) if len(ts) else float("nan"))
    f = np.asarray(first, np.float64)
    n = len(f)
    got = np.sort(f[~np.isnan(f)])
    k80 = int(np.ceil(0.8 * n))
    return {
        "science_targets": n,
        "science_seen": len(got),
        "science_median_first_seen_s": round(float(np.median(got)), 1) if len(got) else None,
        "t80_science_s": round(float(got[k80 - 1]), 1) if n and len(got) >= k80 else None,
    }


def comms_term(rec: RunRecord) -> dict:
    """Messages, bytes, drops, duplicates, blackout time, rejected frames."""
    stats = rec.net.stats()
    rejected = sum(sum(rec.ledgers[s.name].rejected.values()) for s in rec.sims) + sum(
        rec.mc.decode_errors.values())
    t_end = rec.t_end
    blackout_s = sum(max(0.0, min(e, t_end) - s) for s, e in rec.blackouts if s < t_end)
    out = {
        "messages": stats.get("sent", 0),
        "delivered": stats.get("delivered", 0),
        "bytes": stats.get("bytes_sent", 0),
        "dropped": stats.get("lost", 0) + stats.get("unavailable", 0) + stats.get("overflow", 0),
        "duplicated": stats.get("duplicated", 0),
        "blackout_s": round(blackout_s, 1),
        "rejected_messages": rejected,
    }
    team_map = getattr(rec.mc, "team_map", None)
    if team_map is not None:
        # How much of what the team mapped mission control holds at the end (its link lags).
        arena = rec.coverage.arena_mask
        held = float((team_map.merged.observed & arena).sum() / max(arena.sum(), 1))
        out["mission_control_map"] = {"arena_fraction": round(held, 4),
                                      "bytes_received": team_map.bytes_received}
    return out


def reliability_term(rec: RunRecord) -> dict:
    """The invariant checker: lost, unexpected, regressed, double-owned; takeover; convergence."""
    return rec.reliability


register_term("coverage", coverage_term, builtin=True)
register_term("robots", robots_term, builtin=True)
register_term("tasks", tasks_term, builtin=True)
register_term("science", science_term, builtin=True)
register_term("comms", comms_term, builtin=True)
register_term("reliability", reliability_term, builtin=True)


# Indoor missions' terms (floor, radiation, dead_zones) register themselves.
from missions import indoor_eval  # noqa: E402, F401
