"""What a mission records: small registered panels, each logging one story to Rerun.

A scenario's ``mission.recording`` names the panels. Each panel is a function of a
:class:`RecordingContext` and the sim time, run at its rate: ``fast`` (every 0.5 s) or
``slow`` (every 5 s). Only :mod:`sim.recorder` talks to Rerun; panels call it.

Panels that ship (each entity path is listed in :data:`ENTITIES`):

* ``robots`` (fast): body poses, trails, battery and health per robot, each in its robot's
  colour (:func:`sim.recorder.robot_color`);
* ``coverage``: the team's coverage on its own axis;
* ``tasks``: one entity per task under ``world/tasks/<kind>/<id>``, written when its state
  changes, coloured through the task kinds' annotation context (the viewer's legend);
* ``paths`` (when they change), ``lidar`` (every 30 s, decimated);
* ``utilities``: paper Fig. 3 per robot — its plan's candidates coloured by total utility
  and by each weighted term, the others' bids, the chosen plan as arrows — and step 1's
  utility terms and selection optimality over time;
* ``maps``: top-down 2-D maps with a scale bar: each robot's own elevation and
  traversability map, what it knows only from the others' map tiles (``from_others``), its
  frontier targets and rock candidates (from its own replica),
  the team's coverage by who mapped each cell first, mission control's team map (only the
  tiles its narrow link delivered, ``maps/mc``), ground samples and the measured
  deposit over the hidden truth (its own entity, to toggle);
* ``log``: the mission's event log, and the images mission control received (context
  images after the delayed link with the operators' verdicts, the Husky's close-ups);
* ``onboard_camera``: each robot's view ahead from its camera mount every 30 s (JPEG; a
  software-GL render of the scene costs ~80 ms here, so not more often).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autonomy.agent import map_layers
from autonomy.messages import AgentReport, MapLayers, ReportRequest
from autonomy.registry import Registry
from autonomy.tasks import Stage, kind_index, kind_names, kind_spec
from missions.evaluation import CoverageTracker, deposit_from_samples
from missions.ledger import AgentLedger
from missions.robot_sim import RobotSim
from sim.recorder import MapFrame, Recorder, colorize, robot_color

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
    #: Ask every agent (the dead ones too) for a report with these parts, folded into its
    #: ledger (the mission's port call); by robot.
    pull: Callable[[ReportRequest], dict[str, AgentReport]] | None = None
    #: The mission's end: the panels' last call there writes every snapshot once more.
    end_s: float | None = None
    events_logged: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Mission control keeps the images it receives only for a reader (see control.py).
        if self.mc is not None and getattr(self.mc, "image_hook", 0) is None:
            self.mc.image_hook = []

    def due(self, key: str, t: float, every: float) -> bool:
        """Whether a snapshot written every ``every`` s is due at ``t`` (always at the end)."""
        if t - self.extra.get(key, -1e9) < every and not (self.end_s is not None and t >= self.end_s - 1e-6):
            return False
        self.extra[key] = t
        return True

    def reports(self, request: ReportRequest) -> dict[str, AgentReport]:
        """Reports with the requested parts, by robot (empty without a ``pull``)."""
        return self.pull(request) if self.pull is not None else {}

    @property
    def frame(self) -> MapFrame:
        """The pixel frame of the 2-D map views (the mission's map grid)."""
        f = self.rec.map_frame
        if f is None:
            spec = self.coverage.spec
            f = self.rec.map_frame = MapFrame(tuple(spec.origin), float(spec.resolution), tuple(spec.shape))
        return f


Panel = Callable[[RecordingContext, float], None]
_PANELS: Registry[tuple[str, Panel]] = Registry(
    "recording panel", lambda e: isinstance(e, tuple) and e[0] in ("fast", "slow") and callable(e[1]),
    "a (rate, function) pair", ordered=True)


def register_panel(name: str, rate: str, fn: Panel, *, builtin: bool = False) -> None:
    """Register a recording panel; ``rate`` is ``fast`` (0.5 s) or ``slow`` (5 s)."""
    if rate not in ("fast", "slow"):
        raise ValueError(f"panel {name!r}: rate must be 'fast' or 'slow', got {rate!r}")
    if name in _PANELS and _PANELS.get(name) == (rate, fn):
        return  # the same panel again
    _PANELS.register(name, (rate, fn), builtin=builtin)


def unregister_panel(name: str) -> None:
    """Remove a panel added at run time (tests); those that ship stay."""
    _PANELS.unregister(name)


def panel_names() -> list[str]:
    """Registered recording panels, in registration order."""
    return _PANELS.names()


def panels(names: list[str], rate: str) -> list[Panel]:
    """The named panels of one rate, in order.

    Raises:
        UnknownPartError: An unknown panel; the message lists what exists.
    """
    return [fn for r, fn in (_PANELS.get(n) for n in names) if r == rate]


# ---------------------------------------------------------------------- entities

#: Class id of a task kind in the annotation context; done or closed tasks are ``+ DONE``.
DONE = 100


def task_classes() -> list[tuple[int, str, tuple[int, int, int]]]:
    """The task kinds' annotation classes: live in the kind's colour, done ones greyed."""
    out = []
    for k in kind_names():
        c = _kind_color(k)
        out.append((kind_index(k), k, c))
        out.append((kind_index(k) + DONE, f"{k} (done or closed)", tuple(int(0.35 * v + 0.65 * 90) for v in c)))
    return out


def entities(robots: list[str]) -> list[str]:
    """Every entity path the mission recording holds after a run of some minutes
    (tasks and trails have children per task / segment)."""
    out = ["/world/terrain", "/world/arena", "/world/tasks", "/world/paths", "/world/lidar",
           "/world/trails", "/metrics/coverage", "/maps/team/coverage", "/maps/team/frontiers",
           "/maps/team/rock_candidates", "/maps/team/robots", "/maps/team/scale", "/maps/team/legend",
           "/maps/science/truth", "/maps/science/scale", "/maps/science/robots", "/log",
           "/maps/mc/elevation", "/maps/mc/traversability", "/maps/mc/frontiers",
           "/maps/mc/rock_candidates", "/maps/mc/robots", "/maps/mc/scale"]
    for r in robots:
        out += [f"/world/robots/{r}", f"/world/trails/{r}", f"/metrics/battery/{r}",
                f"/metrics/health/{r}", f"/maps/{r}/elevation", f"/maps/{r}/traversability",
                f"/maps/{r}/from_others", f"/maps/{r}/frontiers", f"/maps/{r}/rock_candidates",
                f"/maps/{r}/pose", f"/maps/{r}/scale",
                f"/utility/{r}/candidates/total", f"/utility/{r}/candidates/type",
                f"/utility/{r}/candidates/path", f"/utility/{r}/candidates/battery",
                f"/utility/{r}/candidates/health", f"/utility/{r}/plan",
                f"/plots/utility/{r}/total", f"/plots/optimality/{r}", f"/images/onboard/{r}"]
    return out


#: What appears once the mission got that far (a science sample, an image, a verdict).
LATER_ENTITIES = ["/maps/science/samples", "/maps/science/deposit", "/images/context",
                  "/images/context/caption", "/images/verdicts", "/images/closeup",
                  "/images/closeup/caption", "/utility/{robot}/bids"]


# ---------------------------------------------------------------------- panels


def _once(ctx: RecordingContext, key: str) -> bool:
    """True the first time ``key`` is asked for (static content, series styles)."""
    done = ctx.extra.setdefault("_once", set())
    if key in done:
        return False
    done.add(key)
    return True


#: Battery and health are written every ``SERIES_EVERY``-th fast tick (2 s; a 4 h plot
#: holds 7200 points per line, every row costs ~40 B with its row id).
SERIES_EVERY = 4
#: Legs' and arms' poses every ``LIMB_EVERY``-th fast tick (5 s); the bases' every tick.
LIMB_EVERY = 10


def robots_panel(ctx: RecordingContext, t: float) -> None:
    """Poses of every body, each robot's trail, battery and health."""
    rec = ctx.rec
    d = ctx.scene.data
    if _once(ctx, "robots"):
        rec.limb_every = LIMB_EVERY
        for s in ctx.sims:
            for what in ("battery", "health"):
                rec.series_style(f"metrics/{what}/{s.name}", s.name, robot_color(s.kind))
    rec.record_poses(t, d)
    n = ctx.extra["robots_n"] = ctx.extra.get("robots_n", -1) + 1
    for s in ctx.sims:
        rec.trail(s.name, d.xpos[s.handle.base_body].copy())
        if n % SERIES_EVERY == 0:
            rec.scalar(f"metrics/battery/{s.name}", t, s.battery.charge)
            rec.scalar(f"metrics/health/{s.name}", t, s.health.health)


def coverage_panel(ctx: RecordingContext, t: float) -> None:
    """The team's coverage over time."""
    if _once(ctx, "coverage"):
        ctx.rec.series_style("metrics/coverage", "team coverage", (240, 240, 240))
    ctx.rec.scalar("metrics/coverage", t, ctx.coverage.curve[-1][1])


def _all_tasks(ctx: RecordingContext) -> list:
    """Every task any replica holds (mission control's first), one per id."""
    tasks = list(ctx.mc.db.tasks)
    seen = {tk.id for tk in tasks}
    for s in ctx.sims:
        for tk in ctx.ledgers[s.name].tasks:
            if tk.id not in seen:
                tasks.append(tk)
                seen.add(tk.id)
    return tasks


def tasks_panel(ctx: RecordingContext, t: float) -> None:
    """Every task any replica holds, one entity each, written when it changes; coloured by
    kind through the annotation context (done and closed ones greyed)."""
    if _once(ctx, "tasks"):
        ctx.rec.annotations("/", task_classes())
    ctx.reports(ReportRequest(tasks=True))
    state: dict = ctx.extra.setdefault("task_state", {})
    for tk in _all_tasks(ctx):
        key = (tk.stage, tk.status, tk.owner)
        if state.get(tk.id) == key:
            continue
        state[tk.id] = key
        live = tk.stage == Stage.LIVE
        z = float(ctx.world.terrain.height_at(tk.x, tk.y)) + 0.3
        cid = _kind_class(tk.kind) + (0 if live else DONE)
        ctx.rec.points(f"world/tasks/{tk.kind}/{tk.id}", t, np.array([tk.x, tk.y, z]),
                       radii=0.25 if (live and tk.owner) else (0.18 if live else 0.12),
                       labels=[f"{tk.kind} {tk.id} {tk.status}" + (f" ({tk.owner})" if tk.owner else "")],
                       class_ids=[cid], show_labels=live and bool(tk.owner))


def _kind_class(kind: str) -> int:
    try:
        return kind_index(kind)
    except KeyError:
        return DONE - 1


def _kind_color(kind: str) -> tuple[int, int, int]:
    try:
        return tuple(kind_spec(kind).color)
    except KeyError:
        return (200, 200, 200)


def paths_panel(ctx: RecordingContext, t: float) -> None:
    """The path each robot follows (written when it changes)."""
    last: dict = ctx.extra.setdefault("paths", {})
    for s in ctx.sims:
        path = ctx.ledgers[s.name].path
        if path is not None and len(path) >= 2:
            key = (len(path), float(path[-1, 0]), float(path[-1, 1]), float(path[0, 0]))
            if last.get(s.name) == key:
                continue
            last[s.name] = key
            zp = np.asarray(ctx.world.terrain.height_at(path[:, 0], path[:, 1])) + 0.15
            ctx.rec.lines(f"world/paths/{s.name}", t, [np.column_stack([path, zp])],
                          color=robot_color(s.kind))


#: Seconds between lidar snapshots (the 3-D world only; the maps hold what was sensed).
LIDAR_EVERY_S = 30.0


def lidar_panel(ctx: RecordingContext, t: float) -> None:
    """Each robot's latest mapping scan, decimated, every ``LIDAR_EVERY_S``."""
    if not ctx.due("lidar_t", t, LIDAR_EVERY_S):
        return
    for s in ctx.sims:
        if s.last_scan is not None:
            ctx.rec.points(f"world/lidar/{s.name}", t, s.last_scan.points[::8],
                           colors=robot_color(s.kind), radii=0.025)


#: Seconds between Fig. 3 candidate maps of one robot.
CANDIDATES_EVERY_S = 30.0
TERMS = ("type", "path", "battery", "health")


def utilities_panel(ctx: RecordingContext, t: float) -> None:
    """Paper Fig. 3 per robot: the candidates of its latest plan coloured by total utility
    and by each weighted term, the others' bids on them, the chosen plan as arrows in
    order; step 1's utility terms and selection optimality over time."""
    rec = ctx.rec
    if _once(ctx, "utilities"):
        for s in ctx.sims:
            c = robot_color(s.kind)
            rec.series_style(f"plots/optimality/{s.name}", s.name, c)
            rec.series_style(f"plots/utility/{s.name}/total", f"{s.name} total", c)
            for k, term in enumerate(TERMS):
                shade = tuple(int(v * (0.45 + 0.13 * k)) for v in c)
                rec.series_style(f"plots/utility/{s.name}/{term}", f"{s.name} {term}", shade)
    for s in ctx.sims:
        plan = ctx.ledgers[s.name].plan
        if plan:
            st = plan[0]
            if math.isfinite(st.utility):
                rec.scalar(f"plots/utility/{s.name}/total", t, st.utility)
            for term, v in st.terms.items():
                if math.isfinite(v):
                    rec.scalar(f"plots/utility/{s.name}/{term}", t, v)
            if math.isfinite(st.selection_optimality):
                rec.scalar(f"plots/optimality/{s.name}", t, st.selection_optimality)
    if not ctx.due("cand_t", t, CANDIDATES_EVERY_S):
        return
    f = ctx.frame
    reps = ctx.reports(ReportRequest(candidates=True))
    for s in ctx.sims:
        rep = reps.get(s.name)
        if rep is None or rep.candidates is None or not rep.alive:
            continue
        cd = rep.candidates
        px = f.px(cd.xy)
        base = f"utility/{s.name}"
        fin = np.isfinite(cd.total)
        if not fin.any():
            continue
        lo, hi = float(cd.total[fin].min()), float(cd.total[fin].max())
        rec.points2d(f"{base}/candidates/total", t, px, colors=colorize(cd.total, "viridis", lo, hi),
                     radii=3.0, draw_order=10.0,
                     labels=[f"{tid} u={u:.1f}" + (f" bid={b:.1f}" if math.isfinite(b) else "")
                             for tid, u, b in zip(cd.task_ids, cd.total, cd.bid, strict=True)],
                     show_labels=False)
        for term in TERMS:
            rec.points2d(f"{base}/candidates/{term}", t, px, colors=colorize(getattr(cd, term), "viridis"),
                         radii=3.0, draw_order=10.0)
        hb = np.isfinite(cd.bid)
        if hb.any():
            rec.points2d(f"{base}/bids", t, px[hb], colors=(200, 200, 200), radii=5.0, draw_order=9.0,
                         labels=[f"bid {b:.1f}" for b in cd.bid[hb]], show_labels=False)
        # The chosen plan, in order, from where the robot stands.
        where = {tid: xy for tid, xy in zip(cd.task_ids, cd.xy, strict=True)}
        pts = [np.array([s.position()])]
        labels = []
        for k, st in enumerate(rep.plan):
            if st.task_id in where:
                pts.append(where[st.task_id][None])
                labels.append(f"{k + 1}: {st.task_id} u={st.utility:.1f} o={st.selection_optimality:+.1f}")
            else:
                break
        if len(pts) >= 2:
            p = f.px(np.vstack(pts))
            rec.arrows2d(f"{base}/plan", t, p[:-1], np.diff(p, axis=0), colors=robot_color(s.kind),
                         labels=labels)


#: Seconds between map snapshots (each robot's only when its map changed).
MAPS_EVERY_S = 120.0
#: Traversability classes (see :class:`autonomy.messages.MapLayers`) as RGBA over elevation.
TRAV_RGBA = np.array([(0, 0, 0, 0), (40, 200, 90, 70), (250, 200, 40, 130), (230, 40, 40, 200)], np.uint8)


def maps_panel(ctx: RecordingContext, t: float) -> None:
    """Top-down 2-D maps: each robot's own elevation and traversability with its frontier
    targets and rock candidates, the team's coverage by who mapped each cell first, the
    ground samples and the measured deposit over the hidden truth; a scale bar in each."""
    rec, f = ctx.rec, ctx.frame
    names = [s.name for s in ctx.sims]
    team_map = getattr(ctx.mc, "team_map", None)
    if _once(ctx, "maps"):
        for n in [*names, "team", "science", *(["mc"] if team_map is not None else [])]:
            rec.scale_bar(f"maps/{n}/scale", f)
        # The task kinds' legend below the team map (labels from the annotation context).
        kinds = kind_names()
        pts = [[95.0 + 95.0 * (i % 2), f.shape[0] + 10.0 + 14.0 * (i // 2)] for i in range(len(kinds))]
        rec.points2d("maps/team/legend", 0.0, np.array(pts), class_ids=[kind_index(k) for k in kinds],
                     radii=4.0, show_labels=True, static=True)
        _truth(ctx)
    # Where the robots are, in every map view (cheap: three labelled points).
    xy = np.array([s.position() for s in ctx.sims])
    cols = [robot_color(s.kind) for s in ctx.sims]
    for n in ("team", "science", *(["mc"] if team_map is not None else [])):
        rec.points2d(f"maps/{n}/robots", t, f.px(xy), colors=cols, radii=4.0, labels=names,
                     show_labels=True, draw_order=40.0)
    for s, p in zip(ctx.sims, f.px(xy), strict=True):
        rec.points2d(f"maps/{s.name}/pose", t, p, colors=robot_color(s.kind), radii=4.0,
                     labels=s.name, show_labels=True, draw_order=40.0)
    # Frontier targets and rock candidates: the team's (all replicas) and each robot's own.
    tasks = _all_tasks(ctx)
    _targets(ctx, "maps/team", t, tasks)
    if team_map is not None:
        _targets(ctx, "maps/mc", t, list(ctx.mc.db.tasks))
    for s in ctx.sims:
        _targets(ctx, f"maps/{s.name}", t, ctx.ledgers[s.name].tasks)
    _science(ctx, t)
    if not ctx.due("maps_t", t, MAPS_EVERY_S):
        return
    ctx.reports(ReportRequest(maps=True))
    cov = ctx.coverage
    first = cov.first_seen
    img = np.zeros((*first.shape, 3), np.uint8)
    img[cov.arena_mask] = (55, 55, 60)
    for i, s in enumerate(ctx.sims):
        img[first == i] = robot_color(s.kind)
    rec.picture("maps/team/coverage", t, f.image(img), draw_order=0.0)
    versions: dict = ctx.extra.setdefault("map_versions", {})
    lo, hi = ctx.extra.setdefault("zrange", _zrange(ctx.world))
    if team_map is not None and versions.get("mc") != team_map.merged.version:
        # The team's map as mission control holds it: only the tiles its link delivered.
        versions["mc"] = team_map.merged.version
        _map_pictures(ctx, "mc", t, map_layers(team_map.merged), lo, hi)
    for name, rep in ctx.reports(ReportRequest(layers=True, merged=True)).items():
        lay = rep.layers
        if lay is None or versions.get(name) == lay.version:
            continue
        versions[name] = lay.version
        merged = rep.merged_mask()
        if merged is not None:
            # What it knows from the others' map tiles (merged view minus its own sensing).
            shared = np.zeros((*merged.shape, 4), np.uint8)
            shared[merged & (lay.traversability == 0)] = (170, 190, 255, 110)
            rec.picture(f"maps/{name}/from_others", t, f.image(shared), draw_order=0.5)
        _map_pictures(ctx, name, t, lay, lo, hi)


def _map_pictures(ctx: RecordingContext, name: str, t: float, lay: MapLayers, lo: float, hi: float) -> None:
    """One map's elevation and traversability pictures under ``maps/<name>/``."""
    f = ctx.frame
    # Elevation at two cells a pixel and 48 colour levels: a quarter of the PNG, and
    # the traversability layer above keeps the full resolution.
    e = lay.elevation
    e2 = np.repeat(np.repeat(e[::2, ::2], 2, axis=0), 2, axis=1)[: e.shape[0], : e.shape[1]]
    q = lo + np.round((e2 - lo) / max(hi - lo, 1e-9) * 47) / 47 * (hi - lo)
    elev = colorize(q, "terrain", lo, hi, nan_color=(20, 20, 24))
    ctx.rec.picture(f"maps/{name}/elevation", t, f.image(elev), draw_order=0.0)
    ctx.rec.picture(f"maps/{name}/traversability", t, f.image(TRAV_RGBA[lay.traversability]), draw_order=1.0)


def _zrange(world) -> tuple[float, float]:
    h = world.terrain.heights
    return float(np.percentile(h, 1)), float(np.percentile(h, 99.5))


def _targets(ctx: RecordingContext, base: str, t: float, tasks) -> None:
    """Live frontier targets (exploration tasks) and rock candidates of one replica."""
    f = ctx.frame
    for kind, ent in (("exploration", "frontiers"), ("rock_candidate", "rock_candidates")):
        live = [tk for tk in tasks if tk.kind == kind and tk.stage == Stage.LIVE]
        xy = np.array([[tk.x, tk.y] for tk in live]).reshape(-1, 2)
        ctx.rec.points2d(f"{base}/{ent}", t, f.px(xy), radii=2.5, draw_order=20.0,
                         class_ids=[_kind_class(kind)] * len(live), show_labels=False)


def _truth(ctx: RecordingContext) -> None:
    """The hidden titanium field (static, its own entity so the view can hide it)."""
    fld = getattr(ctx.world, "fields", {}).get("TiO2")
    if fld is None:
        return
    spec = ctx.coverage.spec
    gx, gy = spec.centers()
    v = np.asarray(fld.value_at(gx.ravel(), gy.ravel()), float).reshape(spec.shape)
    thr = ctx.science[2]
    rgba = np.zeros((*spec.shape, 4), np.uint8)
    rgba[..., :3] = colorize(v, "inferno", 0.0, 2.0 * thr)
    rgba[..., 3] = np.where(v >= thr, 230, 90)
    rgba[~ctx.coverage.arena_mask, 3] = 0
    ctx.rec.picture("maps/science/truth", 0.0, ctx.frame.image(rgba), draw_order=0.0, static=True)


def _science(ctx: RecordingContext, t: float) -> None:
    """Ground samples and the deposit measured from them (written when a sample arrives)."""
    samples = [g for s in ctx.sims if s.caps.arm for g in ctx.ledgers[s.name].ground_samples]
    if not samples or len(samples) == ctx.extra.get("samples_n"):
        return
    ctx.extra["samples_n"] = len(samples)
    f = ctx.frame
    thr = ctx.science[2]
    arr = np.asarray(samples, float)
    ctx.rec.points2d("maps/science/samples", t, f.px(arr[:, :2]), colors=colorize(arr[:, 2], "inferno", 0.0, 2.0 * thr),
                     radii=3.5, labels=[f"TiO2 {v:.1f}" for v in arr[:, 2]], show_labels=False, draw_order=30.0)
    dep = deposit_from_samples(ctx.science, samples)
    spec = ctx.coverage.spec
    gx, gy = spec.centers()
    est = dep.outline(np.column_stack([gx.ravel(), gy.ravel()])).reshape(spec.shape)
    rgba = np.zeros((*spec.shape, 4), np.uint8)
    rgba[est > 0] = (60, 230, 255, 150)
    ctx.rec.picture("maps/science/deposit", t, f.image(rgba), draw_order=5.0)


def log_panel(ctx: RecordingContext, t: float) -> None:
    """The mission log's new lines, and the images mission control and the robots took."""
    for et, kind, text in ctx.events[ctx.events_logged:]:
        ctx.rec.text(et, text, level="WARN" if kind in WARN_KINDS else "INFO")
    ctx.events_logged = len(ctx.events)
    _images(ctx, t)


def _images(ctx: RecordingContext, t: float) -> None:
    """Context images as the operators received them (after the delayed link) with their
    verdicts, and the close-ups of rock analyses (from the arm robots' reports)."""
    rec = ctx.rec
    hook = getattr(ctx.mc, "image_hook", None)
    if hook:
        for item in hook:
            if item[0] == "image":
                _, ti, tid, src, data = item
                if data:
                    rec.camera_image("images/context", ti, data)
                rec.text_doc("images/context/caption", ti,
                             f"**{tid}** — context image from **{src}**, received by mission control "
                             f"at {ti:.0f} s ({len(data)} B); awaiting an operator")
            else:
                _, ti, tid, op, analyse, truth = item
                rec.text(ti, f"{tid}: operator {op} → {'analyse' if analyse else 'skip'} "
                         f"(truth: {'science rock' if truth else 'not of interest'})",
                         level="INFO" if analyse == truth else "WARN", path="images/verdicts")
        hook.clear()
    arm = [s.name for s in ctx.sims if s.caps.arm]
    if not arm:
        return
    reps = ctx.reports(ReportRequest(closeups=True))
    for name in arm:
        rep = reps.get(name)
        if rep is None:
            continue
        comps = dict(ctx.ledgers[name].analysed_rocks)
        for cu in rep.closeups:
            rec.camera_image("images/closeup", cu.time, cu.data)
            comp = comps.get(cu.task_id)
            rec.text_doc("images/closeup/caption", cu.time,
                         f"**{cu.task_id}** — close-up by **{name}** at {cu.time:.0f} s"
                         + (f"; XRF: {', '.join(f'{k} {v:.1f}' for k, v in comp.items())}" if comp else ""))


#: Sim seconds between onboard camera frames of each robot.
ONBOARD_EVERY_S = 30.0


def onboard_panel(ctx: RecordingContext, t: float) -> None:
    """A low-rate onboard camera per robot: what it sees ahead, from its own camera mount
    (rendered in the sim for the recording; nothing goes over the robots' links)."""
    if not ctx.due("onboard_t", t, ONBOARD_EVERY_S):
        return
    for s in ctx.sims:
        if not s.alive:
            continue
        img = s.onboard_view()
        if img is None:  # no OpenGL here: the camera said so in the log once
            return
        ctx.rec.photo(f"images/onboard/{s.name}", t, img)


register_panel("robots", "fast", robots_panel, builtin=True)
register_panel("coverage", "slow", coverage_panel, builtin=True)
register_panel("tasks", "slow", tasks_panel, builtin=True)
register_panel("paths", "slow", paths_panel, builtin=True)
register_panel("lidar", "slow", lidar_panel, builtin=True)
register_panel("utilities", "slow", utilities_panel, builtin=True)
register_panel("maps", "slow", maps_panel, builtin=True)
register_panel("log", "slow", log_panel, builtin=True)
register_panel("onboard_camera", "slow", onboard_panel, builtin=True)
