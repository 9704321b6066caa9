"""One robot's autonomy: map → tasks → plan → behaviour → velocity goal.

:class:`RobotAgent` sees only what a real robot would: its own pose estimate, battery and
health, its lidar points, the results of its own instruments, and the messages its radio
delivers. It coordinates parts that each do one job:

* the maps: its own elevation map, and the merged view with the team's tiles
  (:mod:`autonomy.mapping`, :mod:`autonomy.mapshare`);
* task sources (:mod:`autonomy.task_sources`, ``AgentConfig.task_sources``): frontiers
  become ``exploration`` tasks, rock candidates ``rock_candidate`` tasks, a positive ground
  sample dense ``ground_analysis`` tasks;
* the task node (:mod:`autonomy.agent_sync`): sync, conflicts, leases, the paper's planner;
* behaviours (:mod:`autonomy.behaviours`, ``AgentConfig.behaviours``): the chosen task is
  executed as a short list of steps — go to, face, arm pose, wait, use an instrument,
  charge;
* the navigator (:mod:`autonomy.navigator`): paths, path following and the local safety
  round them (stuck detector, probe fan, other robots, lateral-acceleration cap).

Each :meth:`RobotAgent.tick` is :meth:`~RobotAgent.perceive` (scan into the maps, map
traffic, the sources' scan hook) then :meth:`~RobotAgent.decide` (the sources' decide hook,
the task node, the behaviour), which returns a :class:`Command` for the robot.

No MuJoCo, no Rerun, no wall clock: the same agent can drive a real robot.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from autonomy.agent_sync import NodeConfig, RobotState, TaskNode
from autonomy.baselines import make_planner
from autonomy.behaviours import (
    DEFAULT_BEHAVIOURS,
    FALLBACK_BEHAVIOUR,
    IMAGE_CHANNEL,
    RESULT_CHANNEL,
    Execution,
    behaviour_class,
    make_behaviour,
)
from autonomy.codec import Keyring, Priority
from autonomy.connectivity import ACK_CHANNEL, OUTBOX_CHANNEL, TELEOP_CHANNEL, Comms, CommsConfig
from autonomy.follower import PathFollower, wrap_angle
from autonomy.frontiers import FrontierConfig
from autonomy.ground_classifier import GroundLayer
from autonomy.health import expected_performance
from autonomy.mapping import GridMap, GridSpec, MapConfig
from autonomy.mapshare import MapShare, MapUplink
from autonomy.messages import (
    AgentReport,
    ArmPose,
    Candidates,
    Closeup,
    Command,
    Event,
    ImageRequest,
    ImageResult,
    InstrumentRequest,
    MapLayers,
    Observation,
    PlanStep,
    ReportRequest,
    Request,
)
from autonomy.navigator import Navigator, NavStatus, ThrottledGridPathCost
from autonomy.network import MC, Transport
from autonomy.pathcost import DEFAULT_PATH_COST, PathCostContext, make_path_cost
from autonomy.pathplan import PlanConfig
from autonomy.radiation_map import DoseTrack, RadiationConfig
from autonomy.science import DepositMapper
from autonomy.targets import DEFAULT_TARGETS, TargetContext, make_target_generator
from autonomy.task_sources import DEFAULT_TASK_SOURCES, make_task_source
from autonomy.tasks import Stage, Task
from autonomy.utility import RobotProfile, Weights

__all__ = [
    "IMAGE_CHANNEL", "MAP_CHANNEL", "NODE_TICK_S", "RESULT_CHANNEL", "AgentConfig", "Command",
    "NavStatus", "Observation", "PlannerPathCost", "RobotAgent", "StepTimes",
    "ThrottledGridPathCost",
]

MAP_CHANNEL = "map"
#: Period of the task node's tick (s). Sync and planning need no more than 2 Hz (the
#: planner itself replans every ``plan_period_s``); path following keeps the caller's rate.
NODE_TICK_S = 0.5
#: Assisted teleoperation: the operator's translation is stopped when the robot's own map
#: has an obstacle this far ahead along it (m from the base; past a Spot's 0.55 m half
#: length, with room to stop from 1 m/s).
TELEOP_GUARD_M = (0.6, 0.8, 1.0)


@dataclass(frozen=True)
class StepTimes:
    """Durations of task steps (sim seconds)."""

    image_s: float = 8.0
    grind_s: float = 60.0
    closeup_s: float = 10.0
    xrf_s: float = 60.0
    ground_s: float = 30.0
    recharge_s: float = 600.0


@dataclass
class AgentConfig:
    """Everything one robot's autonomy needs to know about itself and the mission.

    Attributes:
        robot_id: Its id (network node id, task creator id).
        top_speed: Top speed, m/s.
        top_yaw_rate: Top yaw rate, rad/s.
        type_values: Task kind → type constant c(kind); absent kinds are not capabilities.
        weights: Utility feature weights.
        base: Base station (x, y).
        arena: Mission area polygon (N, 2).
        map_bounds: (xmin, ymin, xmax, ymax) of the map grid.
        cell: Map cell size, metres.
        mapping_range: Hits beyond this from the sensor are not mapped, metres.
        max_step: The tallest step its map lets it cross (``Capabilities.max_step_m``), m.
        planner: Planner name.
        depth: Look-ahead depth (paper planner).
        plan_period_s: Planning cycle.
        lease_s: Claim lease.
        explorer: Whether it turns frontiers into exploration tasks.
        detect_rocks: Whether it turns rock candidates into tasks.
        arm: Whether it carries the arm and the instruments (grinder, XRF).
        arm_reach: Distance from the base centre to the tool's ground point, metres.
        times: Step durations.
        science: (grid origin (x, y), dense spacing, threshold) for ground analysis.
        battery_per_m: Initial guess of battery fraction per metre.
        team: Ids of the team's robots (map tiles go to them).
        mc_sync_period_s: Period of the task database sync with mission control.
        behaviours: Task kind → behaviour name (:mod:`autonomy.behaviours`); a kind without
            an entry gets ``visit`` (go there, wait the task's duration).
        task_sources: Names of the task sources the robot runs (:mod:`autonomy.task_sources`);
            ``explorer`` and ``detect_rocks`` still switch frontier tasks (not the closing of
            seen ones) and rock candidates off.
        comms: Indoor missions: messages to mission control wait in an outbox until
            acknowledged, and the robot maps its link (:mod:`autonomy.connectivity`);
            None: sent at once, as in ESRIC.
        radiation: Indoor missions: the dosimeter's readings are mapped and sent
            (:mod:`autonomy.radiation_map`); None: no dosimeter.
        kind: The robot kind (risk profiles of the path cost).
        path_cost: The path cost it plans on (:mod:`autonomy.pathcost`).
        targets: The exploration target generator (:mod:`autonomy.targets`).
        map_uplink: (period s, bytes per frame) of the own map tiles sent to mission control
            over its narrow link (:class:`autonomy.mapshare.MapUplink`); None: none sent.
    """

    robot_id: str
    top_speed: float
    top_yaw_rate: float
    type_values: dict[str, float]
    weights: Weights
    base: tuple[float, float]
    arena: np.ndarray
    map_bounds: tuple[float, float, float, float]
    cell: float = 0.2
    mapping_range: float = 5.0
    max_step: float = 0.15
    planner: str = "paper"
    depth: int = 3
    plan_period_s: float = 1.0
    lease_s: float = 30.0
    explorer: bool = True
    detect_rocks: bool = True
    arm: bool = False
    arm_reach: float = 0.85
    times: StepTimes = field(default_factory=StepTimes)
    science: tuple[tuple[float, float], float, float] = ((0.0, 0.0), 2.0, 0.04)
    battery_per_m: float = 2e-4
    team: tuple[str, ...] = ()
    mc_sync_period_s: float = 15.0
    behaviours: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_BEHAVIOURS))
    task_sources: tuple[str, ...] = DEFAULT_TASK_SOURCES
    comms: CommsConfig | None = None
    radiation: RadiationConfig | None = None
    #: Slow zones (xmin, ymin, xmax, ymax, speed m/s): door sills and cable ramps of an
    #: indoor floor plan, inflated by its margin (empty: none).
    slow_zones: tuple[tuple[float, float, float, float, float], ...] = ()
    #: m, indoors: the turn guard against other robots' lidar returns widened to this, with
    #: no turn kept while one is near (0: the outdoor guard, ``TurnClearance.MOVER_RADIUS``).
    turn_guard_m: float = 0.0
    #: Whether the robot walks (it can step sideways) or drives (``vy`` is ignored).
    legged: bool = True
    kind: str = ""
    path_cost: str = DEFAULT_PATH_COST
    targets: str = DEFAULT_TARGETS
    map_uplink: tuple[float, int] | None = None


#: The parts a running robot can swap (:meth:`RobotAgent.swap`).
SWAPPABLE = ("path_cost", "targets")


class PlannerPathCost:
    """The planner's path-length source: grid distances, reused near a start, with a blacklist.

    * A distance field from a start within ``reuse_m`` of an earlier one is reused with the
      offset added: ``d(s', g) ≤ d(s, g) + |s − s'|``, and the sum is still at least the
      straight line, so the planner's Euclidean upper bound stays valid.
    * Goals the robot recently failed to reach count as unreachable for ``hold_s``: a robot
      that gives a task up should not pick it straight back, and others may take it.
    """

    def __init__(self, grid: ThrottledGridPathCost, reuse_m: float = 1.5, hold_s: float = 180.0) -> None:
        self.grid = grid
        self.reuse_m = reuse_m
        self.hold_s = hold_s
        self.until: list[tuple[float, float, float]] = []
        self.now = 0.0
        #: The robot's pose (x, y, yaw), top speed and yaw rate, for the turn cost.
        self.pose: tuple[float, float, float] | None = None
        self.turn_m_per_rad = 0.0
        self._fields: list = []
        self._epoch = -1

    def add(self, xy: tuple[float, float], now: float) -> None:
        """Avoid goals near ``xy`` until ``now + hold_s``."""
        self.until.append((xy[0], xy[1], now + self.hold_s))

    def _field(self, start: np.ndarray):
        self.grid.refresh()
        if self.grid.epoch != self._epoch:
            self._fields = []
            self._epoch = self.grid.epoch
        for f in self._fields:
            if float(np.hypot(*(f.start - start))) <= self.reuse_m:
                return f
        f = self.grid.field(start)
        self._fields = [f, *self._fields[:5]]
        return f

    def distances(self, start_xy, goals_xy) -> np.ndarray:
        """Path cost from ``start_xy`` to each goal (inf: unreachable or avoided)."""
        goals = np.asarray(goals_xy, dtype=np.float64).reshape(-1, 2)
        if len(goals) == 0:
            return np.zeros(0)
        start = np.asarray(start_xy, dtype=np.float64).reshape(2)
        f = self._field(start)
        off = float(np.hypot(*(f.start - start)))
        d = self.grid.lookup(f, goals) + off
        d = np.maximum(d, np.hypot(goals[:, 0] - start[0], goals[:, 1] - start[1]))
        if self.pose is not None and float(np.hypot(start[0] - self.pose[0], start[1] - self.pose[1])) < 0.05:
            # From the robot's own pose the path starts with a turn toward the goal: its time
            # at the robot's speed is part of the cost (a goal behind costs a turn in place).
            heading = np.arctan2(goals[:, 1] - start[1], goals[:, 0] - start[0])
            turn = np.abs(wrap_angle(heading - self.pose[2]))
            d = d + self.turn_m_per_rad * turn
        self.until = [u for u in self.until if u[2] > self.now]
        for x, y, _ in self.until:
            d = np.where(np.hypot(goals[:, 0] - x, goals[:, 1] - y) < 0.3, np.inf, d)
        return d


def empty_map(cfg: AgentConfig) -> GridMap:
    """An empty map on the team's grid, with the robots' mapping settings (every robot's own
    map, and mission control's team map, live on it)."""
    spec = GridSpec.from_bounds(cfg.map_bounds, cfg.cell)
    return GridMap(spec, MapConfig(resolution=cfg.cell, mapping_range=cfg.mapping_range,
                                   max_slope_deg=22.0, max_step=cfg.max_step))


def map_layers(gmap: GridMap) -> MapLayers:
    """A map's elevation and traversability classes, for a recording."""
    trav = np.zeros(gmap.spec.shape, np.uint8)
    trav[gmap.observed] = 3
    fin = np.isfinite(gmap.cost)
    trav[fin] = np.where(gmap.cost[fin] >= 1.5, 2, 1)
    return MapLayers(gmap.version, tuple(gmap.spec.origin), float(gmap.spec.resolution),
                     gmap.elevation.astype(np.float32), trav)


class RobotAgent:
    """A robot's autonomy: the coordinator of its maps, task sources, task node, behaviours
    and navigator.

    Args:
        config: The robot's configuration.
        transport: Its radio.
        keyring: HMAC keys of the team (None: unsigned frames).
        authorized: Ids allowed to create tasks.
        coordinator: The oracle's coordinator (``planner == "oracle"`` only).

    Raises:
        ValueError: A behaviour or task source in ``config`` that is not registered.
    """

    def __init__(
        self,
        config: AgentConfig,
        transport: Transport,
        keyring: Keyring | None = None,
        authorized: set[str] | None = None,
        coordinator=None,
    ) -> None:
        self.config = cfg = config
        self.id = cfg.robot_id
        # Fail at start, not at the first task of an unknown behaviour.
        for name in sorted({*cfg.behaviours.values(), FALLBACK_BEHAVIOUR}):
            behaviour_class(name)
        self.own = empty_map(cfg)
        spec = self.own.spec
        self.share = MapShare(self.id, self.own)
        self.uplink = MapUplink(self.share, *cfg.map_uplink) if cfg.map_uplink else None
        self.arena_mask = spec.polygon_mask(cfg.arena)
        # Half a metre of clearance from obstacles: a foot on a rock's flank is how a trotting
        # robot trips.
        # Cost map rebuilt every 6 s (obstacles seen on the path force it sooner): each
        # rebuild drops the distance fields the planner reuses.
        self.path_cost = ThrottledGridPathCost(self.share.merged, PlanConfig(inflate_radius=0.45),
                                               refresh_s=6.0)
        # The robot's own ground-type layer (its classifier's labels; empty without one).
        self.ground = GroundLayer(spec)
        self.parts = {"path_cost": cfg.path_cost, "targets": cfg.targets}
        self._install("path_cost", cfg.path_cost)
        self._install("targets", cfg.targets)
        self.blacklist = PlannerPathCost(self.path_cost)
        # Half the distance the robot could have walked while turning in place.
        self.blacklist.turn_m_per_rad = 0.5 * cfg.top_speed / max(cfg.top_yaw_rate, 1e-3)
        self.profile = RobotProfile(
            robot_id=self.id,
            type_utility=dict(cfg.type_values),
            weights=cfg.weights,
            base=cfg.base,
            speed=cfg.top_speed,
            battery_per_m=cfg.battery_per_m,
        )
        # Every factory takes the depth (the depth-one baselines ignore it): the paper's
        # planner and its registered extensions plan as deep as the scenario says.
        kw: dict = {"path": self.blacklist, "depth": cfg.depth}
        if cfg.planner == "oracle":
            kw = {"coordinator": coordinator}
        planner = make_planner(cfg.planner, **kw)
        self.node = TaskNode(
            self.id,
            self.profile,
            planner,
            transport,
            NodeConfig(lease_s=cfg.lease_s, plan_period_s=cfg.plan_period_s,
                       peer_sync_period_s={"mc": cfg.mc_sync_period_s}),
            keyring=keyring,
            authorized=authorized,
            path=self.blacklist,
        )
        self.navigator = Navigator(self.id, self.own, self.share, self.path_cost,
                                   cfg.top_speed, cfg.top_yaw_rate, on_event=self._event)
        if cfg.turn_guard_m > 0:  # indoors
            self.navigator.close_quarters(cfg.turn_guard_m)
        self.navigator.slow_zones = np.asarray(cfg.slow_zones, float).reshape(-1, 5)
        origin, spacing, threshold = cfg.science
        self.deposit = DepositMapper(origin, spacing, threshold)
        self.frontier_cfg = FrontierConfig(view_radius=max(cfg.mapping_range - 1.5, 2.0))
        self.comms = Comms(cfg.comms, cfg.map_bounds) if cfg.comms is not None else None
        self.dose_track = (DoseTrack(cfg.radiation, cfg.map_bounds)
                           if cfg.radiation is not None else None)
        self._xy = (0.0, 0.0)
        self.sources = [make_task_source(name) for name in cfg.task_sources]
        self._sources_ctx = _SourceContext(self)
        self.events: list[Event] = []
        self.executions: list[tuple[str, float, float]] = []  # (task id, t0, t1)
        self.completed: list[tuple[float, str, str]] = []  # (t, task id, kind)
        self.ground_samples: list[tuple[float, float, float]] = []
        self.analysed_rocks: list[tuple[str, dict]] = []
        self.last_log: list[tuple[str, float, float]] = []
        self.closeups: list[Closeup] = []  # close-up images of rock analyses, for reports
        self.map_bytes_sent = 0
        self._exec: Execution | None = None
        self._next_merge = 0.0
        self._next_map_send = 0.0
        self._req = 0
        self._dead = False
        self._next_node_tick = -math.inf
        #: The operator's latest velocity goal (assisted teleoperation), and the planner
        #: held while it drives.
        self._teleop: dict | None = None
        self._held_planner = None
        #: The mission's end (:meth:`end_mission`): only the trip to send what waits.
        self._ending = False
        #: A fixture task was cut short: the next command stows the arm.
        self._stow_arm = False
        self._discs: dict[tuple[int, float], np.ndarray] = {}
        self._now = 0.0
        #: How much of each append-only log the reports have handed on already.
        self._reported: dict[str, int] = {}
        if coordinator is not None:
            # The oracle assigns on each robot's own path costs (straight lines across
            # craters sent robots where they could not go).
            coordinator.join(self.id, self.profile, self.blacklist)

    @property
    def follower(self) -> PathFollower:
        """The navigator's path follower in use (its ``path`` is the one being driven)."""
        return self.navigator.follower

    @property
    def stuck_events(self) -> int:
        """Times the robot found itself stuck and backed out (for logs and tests)."""
        return self.navigator.stuck_events

    @property
    def detours(self) -> int:
        """Detours planned round other robots (for logs and tests)."""
        return self.navigator.detours

    @property
    def execution(self) -> Execution | None:
        """The task being executed (its behaviour and steps), or None."""
        return self._exec

    # ------------------------------------------------------------------ parts

    def _install(self, part: str, name: str) -> None:
        labels = lambda: self.ground.labels  # noqa: E731  (read when the part needs it)
        if part == "path_cost":
            self.path_cost.set_cell_cost(make_path_cost(name, PathCostContext(self.config.kind, labels)))
        elif part == "targets":
            self.target_generator = make_target_generator(name, TargetContext(self.config.kind, labels))
        else:
            raise ValueError(f"unknown part {part!r}; expected one of: {', '.join(SWAPPABLE)}")
        self.parts[part] = name

    def swap(self, part: str, name: str, now: float | None = None) -> None:
        """Replace one part by the one registered as ``name``, now, touching nothing else
        (the task database, claims, maps and the other parts carry on).

        Raises:
            ValueError: An unknown part, or a name its registry does not have.
        """
        old = self.parts.get(part)
        self._install(part, name)
        t = self._now if now is None else now
        self._event(t, "swap", f"{self.id} swapped {part} {old} -> {name}")

    # ------------------------------------------------------------------ helpers

    def _event(self, now: float, kind: str, text: str) -> None:
        self.events.append(Event(now, self.id, kind, text))

    def _create(self, kind: str, pos: tuple[float, float], params: dict | None, now: float,
                duration: float | None = None) -> Task:
        t = self.node.create_task(kind, pos, params, duration)
        self._event(now, "create", f"{self.id} created {kind} {t.id} at ({pos[0]:.1f}, {pos[1]:.1f})")
        return t

    def _live_near(self, kind: str, xy: np.ndarray, radius: float, include_done: bool) -> bool:
        for t in self.node.db.tasks:
            if t.kind != kind:
                continue
            if t.stage == Stage.CANCELLED or (t.stage == Stage.DONE and not include_done):
                continue
            if math.hypot(t.x - xy[0], t.y - xy[1]) < radius:
                return True
        return False

    def _unknown_near(self, xy: tuple[float, float], radius: float) -> int:
        """Unobserved arena cells of the merged map within ``radius`` of ``xy``."""
        spec = self.own.spec
        r = int(math.ceil(radius / spec.resolution))
        disc = self._discs.get((r, radius))
        if disc is None:
            # One disc mask per radius: this runs for every live exploration task every
            # frontier cycle, and building the mask each time cost more than the count.
            yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
            disc = self._discs[(r, radius)] = np.hypot(yy, xx) * spec.resolution <= radius
        iy, ix = spec.cell_of(np.array([[xy[0], xy[1]]]))
        iy, ix = int(iy[0]), int(ix[0])
        ny, nx = spec.shape
        y0, y1, x0, x1 = max(iy - r, 0), min(iy + r + 1, ny), max(ix - r, 0), min(ix + r + 1, nx)
        if y0 >= y1 or x0 >= x1:
            return 0
        # Slice the hit counts, not the whole-grid ``observed`` property (a full mask per call).
        window = (self.share.merged.count[y0:y1, x0:x1] == 0) & self.arena_mask[y0:y1, x0:x1]
        d = disc[y0 - (iy - r): y1 - (iy - r), x0 - (ix - r): x1 - (ix - r)]
        return int((window & d).sum())

    def _area_seen(self, xy: tuple[float, float]) -> bool:
        """Whether a viewpoint at ``xy`` would show (nearly) nothing new on the merged map."""
        fc = self.frontier_cfg
        return self._unknown_near(xy, fc.view_radius) <= fc.min_gain * fc.done_fraction

    def _record_ground_sample(self, xy: tuple[float, float], value: float, now: float) -> bool:
        self.ground_samples.append((xy[0], xy[1], value))
        proposals = self.deposit.add_sample(xy, value, inside=None)
        for src in self.sources:
            src.on_ground_sample(self._sources_ctx, xy, value, proposals, now)
        return value >= self.deposit.threshold

    # ------------------------------------------------------------------ perception

    def _perceive(self, obs: Observation) -> None:
        if obs.scan_points is not None and len(obs.scan_points) and obs.sensor_origin is not None:
            window = self.own.insert(obs.scan_points, obs.sensor_origin)
            if obs.ground_labels is not None:
                self.ground.insert(obs.scan_points, obs.ground_labels)
            if obs.now >= self._next_merge:
                # Folding the own map into the merged view re-derives whole tiles; every 2 s
                # is plenty for planning, and costs a quarter of doing it per scan.
                self._next_merge = obs.now + 2.0
                self.share.refresh_local()
            for src in self.sources:
                src.on_scan(self._sources_ctx, window, obs.now)
        for src, channel, payload in self.node.app_inbox:
            if channel == TELEOP_CHANNEL and src == MC:
                try:
                    goal = json.loads(payload)
                    self._teleop = {k: float(goal[k]) for k in ("vx", "vy", "wz", "until")}
                except (ValueError, TypeError, KeyError):
                    self.node.decode_errors["app"] += 1
                continue
            if channel == ACK_CHANNEL and self.comms is not None and src == MC:
                try:
                    self.comms.outbox.ack(list(json.loads(payload)))
                except (ValueError, TypeError):
                    self.node.decode_errors["app"] += 1
                continue
            if channel == MAP_CHANNEL:
                try:
                    if src == MC:
                        # Mission control's digest of the tiles it holds of ours.
                        if self.uplink is not None:
                            self.uplink.receive_digest(payload)
                        continue
                    self.share.receive(payload)
                except ValueError as exc:
                    self.node.decode_errors["map"] += 1
                    self._event(obs.now, "reject", f"{self.id} rejected a map update from {src}: {exc}")
        self.node.app_inbox.clear()
        if obs.now >= self._next_map_send:
            self._next_map_send = obs.now + 5.0
            blob = self.share.make_update(max_bytes=48_000)
            if blob is not None:
                # Every change goes to the team's robots; mission control's narrow link gets
                # the slower uplink below.
                for peer in self.config.team:
                    if peer != self.id:
                        self.map_bytes_sent += self.node.send_app(peer, MAP_CHANNEL, blob, Priority.BULK)
        if self.uplink is not None and (blob := self.uplink.due(obs.now)) is not None:
            self.node.send_app(MC, MAP_CHANNEL, blob, Priority.BULK)

    # ------------------------------------------------------------------ tick

    def tick(self, obs: Observation) -> Command:
        """One autonomy cycle; returns what the robot should do until the next one."""
        self.perceive(obs)
        return self.decide(obs)

    def perceive(self, obs: Observation) -> None:
        """The mapping half of a cycle: scan into the maps, map traffic, rock candidates."""
        if not self._dead:
            if obs.movers is not None:
                self.navigator.see_movers(obs.movers, obs.now)
            self._perceive(obs)

    def decide(self, obs: Observation) -> Command:
        """The planning half of a cycle: tasks from frontiers, the task node, behaviours."""
        if self._dead:
            return Command()
        self._now = obs.now
        self.blacklist.now = obs.now
        self.blacklist.pose = (obs.x, obs.y, obs.yaw)
        self.path_cost.now = obs.now
        self._xy = (obs.x, obs.y)
        self.navigator.see_tracks(obs.tracks)
        self._indoor_sensors(obs)
        for src in self.sources:
            src.on_decide(self._sources_ctx, obs.now)
        if self._teleop is not None:
            cmd = self._teleoperated(obs)
            if cmd is not None:
                return cmd
        task = self.node.current_task()
        # The task node (sync, conflicts, the planner) runs at NODE_TICK_S; the behaviour
        # below at the caller's rate. An idle robot, or one whose task just ended, asks the
        # node at once so it never waits for work.
        if obs.now >= self._next_node_tick or task is None or task.stage != Stage.LIVE:
            self._next_node_tick = obs.now + NODE_TICK_S
            state = RobotState(obs.x, obs.y, obs.yaw, obs.battery, obs.health, self.config.top_speed)
            decision = self.node.tick(obs.now, state)
            self.last_log = decision.log
            for lc in decision.lost:
                self._event(obs.now, "yield", f"{self.id} yielded {lc.task_id} to {lc.winner}"
                            if hasattr(lc, "winner") else f"{self.id} lost claim {lc.task_id}")
            task = decision.task
        if self._exec is not None and (task is None or task.id != self._exec.task.id):
            self._abort(obs.now, "replanned" if task is not None else "no task")
        if task is not None and self._exec is None:
            behaviour = make_behaviour(self.config.behaviours.get(task.kind, FALLBACK_BEHAVIOUR))
            self._exec = Execution.start(task, behaviour, obs, _TaskContext(self, task))
            self.navigator.use_follower(precise=behaviour.precise_stop)
            self._event(obs.now, "start", f"{self.id} starts {task.kind} {task.id}")
        if self._exec is None:
            return self._stowing(self.navigator.clear_doorway(obs))
        if obs.results and self._exec.task.kind == "rock_analysis":
            self.closeups += [Closeup(obs.now, self._exec.task.id, r.data) for r in obs.results.values()
                              if isinstance(r, ImageResult) and r.data]
        return self._stowing(_derated(self._exec.step(obs), obs.health))

    def _stowing(self, cmd: Command) -> Command:
        """After a fixture task was cut short (given up, replanned) with the arm out, the
        next command stows it: Spot braces its legs and ignores velocity goals while its
        arm is out, so an arm left at the panel held it there ("stuck", seed 3)."""
        if not self._stow_arm:
            return cmd
        self._stow_arm = False
        if cmd.arm is not None:
            return cmd
        return dataclasses.replace(cmd, arm=ArmPose("stowed"))

    def _teleoperated(self, obs: Observation) -> Command | None:
        """The operator drives (levels of autonomy): the robot's task is released and its
        planner paused (the node keeps syncing) until the goal's end time, when the planner
        takes the robot back. None once released."""
        tp, now = self._teleop, obs.now
        if now >= tp["until"]:
            self._teleop = None
            if self._held_planner is not None:
                self.node.planner, self._held_planner = self._held_planner, None
                self._next_node_tick = -math.inf
                self._event(now, "operator", f"{self.id} released by the operator: its planner "
                            "takes it back")
            return None
        if self._held_planner is None and self.node.planner is not None:
            cur = self.node.current_task()
            self._abort(now, "the operator drives")
            if cur is not None and cur.stage == Stage.LIVE and cur.owner == self.id:
                self.node.give_up(cur.id)
            self._held_planner, self.node.planner = self.node.planner, None
            self._event(now, "operator", f"{self.id} driven by the operator: task released, "
                        "planner paused")
        if now >= self._next_node_tick:
            self._next_node_tick = now + NODE_TICK_S
            self.node.tick(now, RobotState(obs.x, obs.y, obs.yaw, obs.battery, obs.health,
                                           self.config.top_speed))
        vx, vy = tp["vx"], tp["vy"]
        speed = math.hypot(vx, vy)
        if speed > self.config.top_speed:
            vx, vy = vx * self.config.top_speed / speed, vy * self.config.top_speed / speed
        if speed > 1e-6:
            heading = obs.yaw + math.atan2(vy, vx)
            d = np.array(TELEOP_GUARD_M)
            pts = np.column_stack([obs.x + d * math.cos(heading), obs.y + d * math.sin(heading)])
            iy, ix = self.own.spec.cell_of(pts)
            ok = self.own.spec.contains_cell(iy, ix)
            if not ok.all() or self.own.obstacle[iy[ok], ix[ok]].any():
                vx = vy = 0.0  # assisted: it will not drive the robot into what it sees
        return self._stowing(Command(vx, vy, max(-self.config.top_yaw_rate,
                                                 min(self.config.top_yaw_rate, tp["wz"]))))

    def _indoor_sensors(self, obs: Observation) -> None:
        """The radio's link reading into the connectivity map and the outbox out while the
        link is up; the dosimeter's counts into the dose track and, when due, its batch."""
        if self.dose_track is not None and obs.dose is not None and not self._ending:
            self.dose_track.add(obs.x, obs.y, int(obs.dose[0]), float(obs.dose[1]))
            batch = self.dose_track.batch(obs.now, self.id)
            if batch is not None:
                self.send_to_mc(RESULT_CHANNEL, batch, obs.now)
        if self.comms is not None and obs.link is not None:
            self.comms.observe(obs.x, obs.y, obs.link)
            self.comms.flush(obs.now, lambda data: self.node.send_app("mc", OUTBOX_CHANNEL, data))

    def send_to_mc(self, channel: str, payload: bytes, now: float, urgent: bool = False) -> None:
        """A message to mission control: at once, or through the outbox (``config.comms``)."""
        if self.comms is None:
            self.node.send_app("mc", channel, payload)
            return
        m = self.comms.put(channel, payload, now, urgent)
        where = "in a dead zone" if m.dead else "with a link"
        self._event(now, "outbox", f"{self.id} queued message {m.seq} on {channel} {where}")

    def end_mission(self, now: float) -> int:
        """The mission's end (indoor missions): no new work; the dose track's last readings
        go out as one more batch, and every message still in the outbox becomes urgent, so
        a robot cut off from mission control goes back to good coverage for it
        (``return_to_comm``, the one kind it still plans). Returns how many messages wait.
        """
        if self.comms is None or self._dead:
            return 0
        if self.dose_track is not None:
            self.dose_track.next_batch = -math.inf
            batch = self.dose_track.batch(now, self.id)
            if batch is not None:
                self.send_to_mc(RESULT_CHANNEL, batch, now)
        self._ending = True
        for m in self.comms.outbox.msgs.values():
            m.urgent = True
        keep = {k: v for k, v in self.node.profile.type_utility.items() if k == "return_to_comm"}
        self.node.profile.type_utility = keep
        ex = self._exec
        if ex is not None and ex.task.kind not in keep:
            tid = ex.task.id
            self._abort(now, "the mission ends")
            self.node.give_up(tid)
        self._next_node_tick = -math.inf
        return len(self.comms.outbox.msgs)

    @property
    def outbox_waiting(self) -> int:
        """Messages in the outbox not yet acknowledged (0 outside indoor missions)."""
        return len(self.comms.outbox.msgs) if self.comms is not None else 0

    @property
    def outbox_seqs(self) -> list[int]:
        """Sequence numbers of the messages not yet acknowledged (empty outside indoor
        missions): some may have reached mission control while the ack is on its way."""
        return sorted(self.comms.outbox.msgs) if self.comms is not None else []

    @property
    def executing_task_id(self) -> str | None:
        """The task the robot is working at (arrived and busy), or None."""
        ex = self._exec
        return ex.task.id if ex is not None and ex.work_t0 is not None else None

    def _abort(self, now: float, why: str) -> None:
        ex = self._exec
        if ex is None:
            return
        if ex.work_t0 is not None:
            self.executions.append((ex.task.id, ex.work_t0, now))
        self._event(now, "abort", f"{self.id} stops {ex.task.kind} {ex.task.id}: {why}")
        # Only the fixture work leaves the arm out mid-task in a way that blocks the body
        # (other kinds keep their own arm handling: ESRIC unchanged).
        self._stow_arm = self._stow_arm or (self.config.arm and ex.task.kind in ("valve", "button"))
        self._exec = None
        self.navigator.reset()

    def finish(self, now: float, ok: bool = True) -> None:
        """The current task's steps are done: complete it (or cancel if pointless)."""
        ex = self._exec
        if ex is None:
            return
        if ex.work_t0 is not None:
            self.executions.append((ex.task.id, ex.work_t0, now))
        if ok:
            self.node.complete_task(ex.task.id)
            self.completed.append((now, ex.task.id, ex.task.kind))
            self._event(now, "done", f"{self.id} completed {ex.task.kind} {ex.task.id}")
        else:
            self.node.cancel_task(ex.task.id)
            self._event(now, "cancel", f"{self.id} closed {ex.task.kind} {ex.task.id}: pointless")
        self._exec = None
        self.navigator.reset()

    def give_up(self, now: float, why: str) -> None:
        """Release the current task and avoid it for a while."""
        ex = self._exec
        if ex is None:
            return
        self.blacklist.add((ex.task.x, ex.task.y), now)
        tid = ex.task.id
        self._abort(now, why)
        self.node.give_up(tid)
        self._event(now, "give_up", f"{self.id} gave up {tid}: {why}")

    def die(self) -> None:
        """The robot is lost: its autonomy stops (its radio is cut by the network)."""
        self._dead = True

    def reboot(self, wipe: bool) -> None:
        """Restart the task node (an empty database when ``wipe``), keeping the own map."""
        self.node.restart(wipe)
        self._exec = None
        self.navigator.follower.clear()

    def counters(self) -> dict[str, int]:
        """The robot's non-volatile counters (see :meth:`TaskNode.counters`)."""
        return self.node.counters()

    def restore_counters(self, nvm: dict[str, int], codec_margin: int = 0, task_margin: int = 0) -> None:
        """Continue the counters of an earlier life (a restarted autonomy process)."""
        self.node.restore_counters(nvm, codec_margin, task_margin)

    def stop_planning(self) -> None:
        """From now on the robot only relays: its node syncs but plans nothing (end of run)."""
        self.node.stop_planning()

    def relay(self, now: float, x: float, y: float) -> None:
        """One sync-only cycle of the task node at ``(x, y)`` (after :meth:`stop_planning`)."""
        self.node.tick(now, RobotState(x, y))

    def request(self, kind: str, target: tuple[float, float, float]) -> Request:
        """A new request: ``image`` of a target, or an instrument (``xrf_rock``,
        ``xrf_ground``) at a point."""
        self._req += 1
        if kind == "image":
            return ImageRequest(self._req, target)
        return InstrumentRequest(self._req, kind, target)

    # ------------------------------------------------------------------ report

    def _news(self, name: str, log: list) -> tuple:
        """The entries of an append-only log not in an earlier report."""
        seen = self._reported.get(name, 0)
        self._reported[name] = len(log)
        return tuple(log[seen:])

    def report(self, request: ReportRequest | None = None) -> AgentReport:
        """What the evaluation may know of this robot's mind (the port's third message).

        Creations, completions, executions, events and science results are those since the
        previous report; the rest is the state now.
        """
        req = request or ReportRequest()
        db = self.node.db
        created = self._news("created", db.created_log)
        completed = self._news("completed", self.completed)
        ground = self._news("ground_samples", self.ground_samples)
        rocks = self._news("analysed_rocks", self.analysed_rocks)
        executions, self.executions = tuple(self.executions), []
        events, self.events = tuple(self.events), []
        observed = merged = None
        shape = tuple(self.own.spec.shape) if (req.maps or req.merged) else None
        if req.maps:
            observed = np.packbits(self.own.observed.ravel())
        if req.merged:
            merged = np.packbits(self.share.merged.observed.ravel())
        layers = cands = None
        if req.layers:
            layers = map_layers(self.own)
        if req.candidates and (ct := self.node.plan_candidates()) is not None:
            tm = ct.terms
            n = len(ct.task_ids)
            cands = Candidates(self._now, ct.task_ids, ct.xy,
                               *(np.broadcast_to(np.asarray(v, float), (n,)).copy()
                                 for v in (tm.type, tm.path, tm.battery, tm.health, tm.total)),
                               ct.bid)
        closeups = ()
        if req.closeups:
            closeups = self._news("closeups", self.closeups)
        terms = self.node.plan_terms()
        path = self.follower.path
        return AgentReport(
            robot=self.id,
            time=self._now,
            alive=not self._dead,
            created=created,
            completed=completed,
            executions=executions,
            events=events,
            ground_samples=ground,
            analysed_rocks=rocks,
            executing=self.executing_task_id,
            plan=tuple(PlanStep(tid, u, o, dict(terms.get(tid, {}))) for tid, u, o in self.last_log),
            path=None if path is None else np.array(path, dtype=np.float64),
            map_bytes_sent=self.map_bytes_sent,
            rejected=dict(self.node.decode_errors),
            explorer=self.config.explorer,
            tasks=tuple(t.copy() for t in db.tasks) if req.tasks else None,
            task_states=tuple(t.copy() for tid in req.task_ids if (t := db.get(tid)) is not None),
            observed=observed,
            observed_shape=shape,
            merged_observed=merged,
            layers=layers,
            candidates=cands,
            closeups=closeups,
        )


# ---------------------------------------------------------------------- the parts' views


class _TaskContext:
    """The robot as one task's behaviour sees it (:class:`~autonomy.behaviours.BehaviourContext`)."""

    def __init__(self, agent: RobotAgent, task: Task) -> None:
        self._agent = agent
        self.task = task
        self.robot_id = agent.id
        self.config = agent.config
        self.blocked = 0

    def navigate(self, obs: Observation, goal: tuple[float, float], tol: float
                 ) -> tuple[Command, NavStatus]:
        return self._agent.navigator.navigate(obs, goal, tol)

    def clear_path(self) -> None:
        self._agent.navigator.reset()

    def face(self, obs: Observation, point: tuple[float, float]) -> tuple[Command, bool]:
        return self._agent.navigator.face(obs, point)

    def request_image(self, target: tuple[float, float, float]) -> Request:
        return self._agent.request("image", target)

    def request_instrument(self, instrument: str, target: tuple[float, float, float]) -> Request:
        return self._agent.request(instrument, target)

    def send_to_mission_control(self, channel: str, payload: bytes, urgent: bool = False) -> None:
        self._agent.send_to_mc(channel, payload, self._agent._now, urgent)

    def event(self, now: float, kind: str, text: str) -> None:
        self._agent._event(now, kind, text)

    def create_task(self, kind: str, pos: tuple[float, float], params: dict | None,
                    now: float, duration: float | None = None) -> Task:
        return self._agent._create(kind, pos, params, now, duration)

    def area_seen(self, xy: tuple[float, float]) -> bool:
        return self._agent._area_seen(xy)

    def record_rock(self, task_id: str, composition: dict) -> None:
        self._agent.analysed_rocks.append((task_id, composition))

    def record_ground_sample(self, xy: tuple[float, float], value: float, now: float) -> bool:
        return self._agent._record_ground_sample(xy, value, now)

    def begin_work(self) -> None:
        self._agent.node.begin_execution(self.task.id)

    def finish(self, now: float, ok: bool = True) -> None:
        self._agent.finish(now, ok)

    def give_up(self, now: float, why: str) -> None:
        self._agent.give_up(now, why)


class _SourceContext:
    """The robot as its task sources see it (:class:`~autonomy.task_sources.TaskSourceContext`)."""

    def __init__(self, agent: RobotAgent) -> None:
        self._agent = agent
        self.robot_id = agent.id
        self.config = agent.config
        self.own_map = agent.own
        self.merged_map = agent.share.merged
        self.arena_mask = agent.arena_mask
        self.frontier_config = agent.frontier_cfg
        #: Indoor missions: the robot's connectivity map and outbox (None otherwise).
        self.comms = agent.comms

    def position(self) -> tuple[float, float]:
        """The robot's position at this decision."""
        return self._agent._xy

    def path_distances(self, start: tuple[float, float], goals: np.ndarray) -> np.ndarray:
        """The planner's path costs from ``start`` to each goal (inf: unreachable)."""
        return self._agent.blacklist.distances(start, goals)

    @property
    def target_generator(self):
        """The robot's exploration target generator now (swappable)."""
        return self._agent.target_generator

    def tasks(self) -> list[Task]:
        return self._agent.node.db.tasks

    def tracked_robots(self) -> np.ndarray:
        tr = self._agent.navigator.movers.tracks
        return np.zeros((0, 4)) if tr is None else tr

    def live_near(self, kind: str, xy: np.ndarray, radius: float, include_done: bool) -> bool:
        return self._agent._live_near(kind, xy, radius, include_done)

    def area_seen(self, xy: tuple[float, float]) -> bool:
        return self._agent._area_seen(xy)

    def create_task(self, kind: str, pos: tuple[float, float], params: dict | None,
                    now: float, duration: float | None = None) -> Task:
        return self._agent._create(kind, pos, params, now, duration)

    def cancel_task(self, task_id: str) -> None:
        self._agent.node.cancel_task(task_id)


def _derated(cmd: Command, health: float) -> Command:
    """The command slowed to the performance the robot's health lets it expect (paper §2.5).

    A weak leg is not asked to carry a full-speed trot: the velocity goal and the yaw rate
    scale alike, so the path's curvature (and what the follower tracks) is unchanged, only
    slower. A healthy robot's command is returned as it is.
    """
    perf = expected_performance(health)
    if perf == 1.0:
        return cmd
    return dataclasses.replace(cmd, vx=cmd.vx * perf, vy=cmd.vy * perf, wz=cmd.wz * perf)
