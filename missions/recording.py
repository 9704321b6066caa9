"""What a mission records: small registered panels, each logging one story to Rerun.

A scenario's ``mission.recording`` names the panels. Each panel is a function of a
:class:`RecordingContext` and the sim time, run at its rate: ``fast`` (every 0.5 s) or
``slow`` (every 5 s). Only :mod:`sim.recorder` talks to Rerun; panels call it.

Panels that ship: ``robots`` (poses, trails, battery and health), ``coverage``, ``tasks``,
``paths``, ``lidar``, ``utilities`` (each plan step's utility and selection optimality, paper
Alg. 1 / Fig. 3), ``maps`` (coverage and the measured titanium deposit, every 30 s) and
``log`` (the mission's event log).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autonomy.tasks import Stage, kind_spec
from missions.evaluation import CoverageTracker, deposit_from_samples
from missions.ledger import AgentLedger
from missions.robot_sim import RobotSim
from sim.recorder import Recorder, robot_color

#: Event kinds logged as warnings.
WARN_KINDS = ("fault", "fall", "reject", "give_up", "camera")


@dataclass
class RecordingContext:
    """What the panels read (the mission keeps it current)."""

    rec: Recorder
    scene: Any
    world: Any
    sims: list[RobotSim]
    ledgers: dict[str, AgentLedger]
    coverage: CoverageTracker
    mc: Any
    science: tuple[tuple[float, float], float, float]
    events: list[tuple[float, str, str]]
    #: Pull fresh task snapshots from every agent (the mission's port call).
    pull_tasks: Callable[[], None]
    #: Pull fresh map digests from every agent.
    pull_maps: Callable[[], None]
    events_logged: int = 0
    extra: dict = field(default_factory=dict)


Panel = Callable[[RecordingContext, float], None]
_PANELS: dict[str, tuple[str, Panel]] = {}


def register_panel(name: str, rate: str, fn: Panel) -> None:
    """Register a recording panel; ``rate`` is ``fast`` (0.5 s) or ``slow`` (5 s)."""
    if rate not in ("fast", "slow"):
        raise ValueError(f"panel {name!r}: rate must be 'fast' or 'slow', got {rate!r}")
    _PANELS[name] = (rate, fn)


def panel_names() -> list[str]:
    """Registered recording panels."""
    return list(_PANELS)


def panels(names: list[str], rate: str) -> list[Panel]:
    """The named panels of one rate, in order.

    Raises:
        KeyError: An unknown panel; the message lists what exists.
    """
    out = []
    for n in names:
        if n not in _PANELS:
            raise KeyError(f"unknown recording panel {n!r}; expected one of: {', '.join(panel_names())}")
        r, fn = _PANELS[n]
        if r == rate:
            out.append(fn)
    return out


# ---------------------------------------------------------------------- panels


def robots_panel(ctx: RecordingContext, t: float) -> None:
    """Poses of every body, each robot's trail, battery and health."""
    rec = ctx.rec
    d = ctx.scene.data
    rec.record_poses(t, d)
    for s in ctx.sims:
        rec.trail(s.name, d.xpos[s.handle.base_body].copy())
        rec.scalar(f"metrics/battery/{s.name}", t, s.battery.charge)
        rec.scalar(f"metrics/health/{s.name}", t, s.health.health)


def coverage_panel(ctx: RecordingContext, t: float) -> None:
    """The team's coverage over time."""
    ctx.rec.scalar("metrics/coverage", t, ctx.coverage.curve[-1][1])


def tasks_panel(ctx: RecordingContext, t: float) -> None:
    """Every task any replica holds, coloured by kind; done and closed ones greyed."""
    ctx.pull_tasks()
    tasks = list(ctx.mc.db.tasks)
    seen = {tk.id for tk in tasks}
    for s in ctx.sims:
        for tk in ctx.ledgers[s.name].tasks:
            if tk.id not in seen:
                tasks.append(tk)
                seen.add(tk.id)
    if not tasks:
        return
    xy = np.array([[tk.x, tk.y] for tk in tasks])
    z = np.asarray(ctx.world.terrain.height_at(xy[:, 0], xy[:, 1])) + 0.3
    colors, radii = [], []
    for tk in tasks:
        c = _kind_color(tk.kind)
        if tk.stage != Stage.LIVE:
            c = tuple(int(0.35 * v + 0.65 * 90) for v in c)  # done / closed: greyed
        colors.append(c)
        radii.append(0.12 if tk.stage != Stage.LIVE else (0.25 if tk.owner else 0.18))
    ctx.rec.points("world/tasks", t, np.column_stack([xy, z]), colors=colors, radii=radii,
                   labels=[f"{tk.kind} {tk.id} {tk.status}" + (f" ({tk.owner})" if tk.owner else "")
                           for tk in tasks])


def _kind_color(kind: str) -> tuple[int, int, int]:
    try:
        return tuple(kind_spec(kind).color)
    except KeyError:
        return (200, 200, 200)


def paths_panel(ctx: RecordingContext, t: float) -> None:
    """The path each robot follows."""
    for s in ctx.sims:
        path = ctx.ledgers[s.name].path
        if path is not None and len(path) >= 2:
            zp = np.asarray(ctx.world.terrain.height_at(path[:, 0], path[:, 1])) + 0.15
            ctx.rec.lines(f"world/paths/{s.name}", t, [np.column_stack([path, zp])],
                          color=robot_color(s.kind))


def lidar_panel(ctx: RecordingContext, t: float) -> None:
    """Each robot's latest mapping scan, decimated."""
    for s in ctx.sims:
        if s.last_scan is not None:
            ctx.rec.points(f"world/lidar/{s.name}", t, s.last_scan.points[::6],
                           colors=robot_color(s.kind), radii=0.02)


def utilities_panel(ctx: RecordingContext, t: float) -> None:
    """Utility and selection optimality of each planned step (paper Alg. 1, Fig. 3)."""
    for s in ctx.sims:
        for k, step in enumerate(ctx.ledgers[s.name].plan[:3]):
            if math.isfinite(step.utility):
                ctx.rec.scalar(f"utility/{s.name}/step{k}/utility", t, step.utility)
            if math.isfinite(step.selection_optimality):
                ctx.rec.scalar(f"utility/{s.name}/step{k}/selection_optimality", t,
                               step.selection_optimality)


def maps_panel(ctx: RecordingContext, t: float) -> None:
    """Every 30 s: the team's coverage map and the measured titanium deposit."""
    if int(t) % 30 >= 5:
        return
    ctx.pull_maps()
    cov = ctx.coverage
    spec = cov.spec
    union = np.zeros(spec.shape, bool)
    for s in ctx.sims:
        if ctx.ledgers[s.name].observed is not None:
            union |= ctx.ledgers[s.name].observed
    ctx.rec.grid("maps/coverage", t, np.where(cov.arena_mask, 0.3 + 0.7 * union, 0.0),
                 spec.resolution, spec.origin)
    samples = [g for s in ctx.sims if s.caps.arm for g in ctx.ledgers[s.name].ground_samples]
    if samples:
        dep = deposit_from_samples(ctx.science, samples)
        gx, gy = spec.centers()
        xy = np.column_stack([gx.ravel(), gy.ravel()])
        est = dep.outline(xy).reshape(spec.shape)
        ctx.rec.grid("maps/titanium", t, est.astype(float), spec.resolution, spec.origin,
                     colormap="inferno")


def log_panel(ctx: RecordingContext, t: float) -> None:
    """The mission log's new lines."""
    for et, kind, text in ctx.events[ctx.events_logged:]:
        ctx.rec.text(et, text, level="WARN" if kind in WARN_KINDS else "INFO")
    ctx.events_logged = len(ctx.events)


register_panel("robots", "fast", robots_panel)
register_panel("coverage", "slow", coverage_panel)
register_panel("tasks", "slow", tasks_panel)
register_panel("paths", "slow", paths_panel)
register_panel("lidar", "slow", lidar_panel)
register_panel("utilities", "slow", utilities_panel)
register_panel("maps", "slow", maps_panel)
register_panel("log", "slow", log_panel)
