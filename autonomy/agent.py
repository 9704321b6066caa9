"""One robot's whole autonomy stack: map → tasks → plan → behaviour → velocity goal.

:class:`RobotAgent` sees only what a real robot would: its own pose estimate, battery and
health, its lidar points, the results of its own instruments, and the messages its radio
delivers. Each :meth:`RobotAgent.tick` it

1. inserts the latest scan into its own map, folds it into its merged view, and detects
   rock candidates on its own map (new candidates become ``rock_candidate`` tasks);
2. applies received map tiles, and sends its own changed tiles (bulk class, so task
   traffic goes first on a busy link);
3. every few seconds turns frontiers of the merged map into ``exploration`` tasks (unless
   one is already near) and cancels exploration tasks whose area has been seen;
4. runs its task node (sync, conflicts, leases, the paper's planner);
5. executes the chosen task as a short list of steps — go to, face, arm pose, wait, use an
   instrument, charge — and returns a :class:`Command` for the robot.

No MuJoCo, no Rerun, no wall clock: the same agent can drive a real robot.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from autonomy.agent_sync import NodeConfig, RobotState, TaskNode
from autonomy.baselines import make_planner
from autonomy.codec import Keyring, Priority
from autonomy.follower import FollowerConfig, PathFollower, wrap_angle
from autonomy.frontiers import FrontierConfig, find_targets
from autonomy.mapping import GridMap, GridSpec, MapConfig
from autonomy.mapshare import MapShare
from autonomy.messages import (
    AgentReport,
    ArmPose,
    Command,
    Event,
    GroundSample,
    ImageRequest,
    ImageResult,
    InstrumentRequest,
    Observation,
    PlanStep,
    ReportRequest,
    Request,
    RockComposition,
)
from autonomy.network import Transport
from autonomy.pathplan import GridPathCost, PlanConfig
from autonomy.rocks import RockConfig, RockTracker
from autonomy.science import DepositMapper
from autonomy.tasks import Stage, Task
from autonomy.utility import RobotProfile, Weights

MAP_CHANNEL = "map"
#: Most lateral acceleration (speed × yaw rate) the follower may ask for, m/s². Spot fell
#: turning at 1.5 m/s and ~1 rad/s (1.5 m/s²); with the 2 m look-ahead below, 0.6 let Spot
#: fall turning at 0.68 m/s and 0.6 rad/s (chaos seeds 1, 6, 8: 3 falls in their first
#: 150 s, none at 0.5; 0.4 had one), and 0.4 slowed explorers on every correction.
LATERAL_ACCEL_MAX = 0.5
#: Other robots closer than this ahead are avoided, metres.
AVOID_RANGE = 2.0
#: Trying to move this long without 0.6 m of headway means stuck (s); the issue's floor
#: is "no progress for 30 s replans or gives the task up".
STUCK_AFTER_S = 25.0
#: A stuck robot walks backwards this long at this speed, out of the trap (s, m/s).
ESCAPE_S = 4.0
ESCAPE_SPEED = 0.3
#: The trap's spot stays out of the robot's paths: radius (m) and for how long (s).
TRAP_RADIUS_M = 1.0
TRAP_HOLD_S = 300.0
#: Period of the task node's tick (s). Sync and planning need no more than 2 Hz (the
#: planner itself replans every ``plan_period_s``); path following keeps the caller's rate.
NODE_TICK_S = 0.5
#: Ground cost reported with an obstacle within half a metre of the body: the follower
#: then trots at 1 / this of its top speed past it.
OBSTACLE_NEAR_COST = 2.0
#: Within this of its goal a robot no longer steers away from obstacles: goals next to
#: rocks (the Husky's arm stand-off, about 1 m from a rock's centre) must be reachable, and
#: the follower is slow there anyway.
OBSTACLE_FAN_OFF_WITHIN_M = 1.5
#: A robot held back by another this long plans a detour round it (s).
MOVER_DETOUR_AFTER_S = 3.0
#: Radius kept clear round the other robot on a detour (m): body half-length + margin.
MOVER_KEEP_OUT_M = 1.1
#: How long a detour path is followed before ordinary avoidance resumes (s).
MOVER_DETOUR_S = 12.0
IMAGE_CHANNEL = "image"
RESULT_CHANNEL = "result"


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


class ThrottledGridPathCost(GridPathCost):
    """A :class:`GridPathCost` whose cost map is rebuilt at most every ``refresh_s``.

    The merged map changes with every scan (2 Hz); rebuilding the cost grid and its distance
    fields that often cost more than all the rest of planning, while a few seconds of lag
    change no decision.
    """

    def __init__(self, gmap: GridMap, config: PlanConfig | None = None, refresh_s: float = 4.0) -> None:
        super().__init__(gmap, config)
        self.refresh_s = refresh_s
        self.now = 0.0
        self._last_refresh = -math.inf
        self.epoch = 0

    def refresh(self) -> None:
        """Rebuild the cost map now if it is older than ``refresh_s`` (or invalidated)."""
        self._refresh()

    def invalidate(self) -> None:
        """Rebuild the cost map at the next query (the map shows an obstacle on the path)."""
        self._last_refresh = -math.inf

    def _refresh(self) -> None:
        if self._fine is not None and self.now - self._last_refresh < self.refresh_s:
            return
        before = self._cost_version
        super()._refresh()
        if self._cost_version != before:
            self._last_refresh = self.now
            self.epoch += 1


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


class RobotAgent:
    """A robot's autonomy: mapping, task generation, planning, execution.

    Args:
        config: The robot's configuration.
        transport: Its radio.
        keyring: HMAC keys of the team (None: unsigned frames).
        authorized: Ids allowed to create tasks.
        coordinator: The oracle's coordinator (``planner == "oracle"`` only).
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
        spec = GridSpec.from_bounds(cfg.map_bounds, cfg.cell)
        mcfg = MapConfig(resolution=cfg.cell, mapping_range=cfg.mapping_range, max_slope_deg=22.0)
        self.own = GridMap(spec, mcfg)
        self.share = MapShare(self.id, self.own)
        self.arena_mask = spec.polygon_mask(cfg.arena)
        # Half a metre of clearance from obstacles: a foot on a rock's flank is how a trotting
        # robot trips.
        # Cost map rebuilt every 6 s (obstacles seen on the path force it sooner): each
        # rebuild drops the distance fields the planner reuses.
        self.path_cost = ThrottledGridPathCost(self.share.merged, PlanConfig(inflate_radius=0.45),
                                               refresh_s=6.0)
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
        kw: dict = {"path": self.blacklist}
        if cfg.planner == "paper":
            kw["depth"] = cfg.depth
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
        self.rocks = RockTracker(RockConfig())
        self.follower_precise = PathFollower(
            FollowerConfig(top_speed=cfg.top_speed, top_yaw_rate=cfg.top_yaw_rate)
        )
        # Exploration viewpoints need no precise stop: keep the speed up to the goal so the
        # robot flows from one frontier to the next instead of braking at each. A 2 m
        # look-ahead asks for a quarter of the curvature a 1 m one does for the same
        # heading error (pure pursuit: κ = 2 sin α / L), so the lateral-acceleration cap
        # no longer halves the speed on every small correction of the trot's drift.
        self.follower_fast = PathFollower(
            FollowerConfig(top_speed=cfg.top_speed, top_yaw_rate=cfg.top_yaw_rate,
                           slow_radius=0.2, goal_tolerance=1.0, turn_in_place=np.deg2rad(75),
                           lookahead=2.0)
        )
        self.follower = self.follower_precise
        origin, spacing, threshold = cfg.science
        self.deposit = DepositMapper(origin, spacing, threshold)
        self.frontier_cfg = FrontierConfig(view_radius=max(cfg.mapping_range - 1.5, 2.0))
        self.events: list[Event] = []
        self.executions: list[tuple[str, float, float]] = []  # (task id, t0, t1)
        self.completed: list[tuple[float, str, str]] = []  # (t, task id, kind)
        self.ground_samples: list[tuple[float, float, float]] = []
        self.analysed_rocks: list[tuple[str, dict]] = []
        self.last_log: list[tuple[str, float, float]] = []
        self.map_bytes_sent = 0
        self._exec: _Execution | None = None
        self._next_frontier = 0.0
        self._next_merge = 0.0
        self._next_map_send = 0.0
        self._req = 0
        self._path_goal: tuple[float, float] | None = None
        self._path_t = -math.inf
        self._dead = False
        self._movers: np.ndarray | None = None
        self._held_since: float | None = None
        self._next_node_tick = -math.inf
        self._progress_ref: tuple[float, float, float] | None = None
        self._last_nav = -math.inf
        self._escape_until = -math.inf
        self._traps: list[tuple[float, float, float, float]] = []  # x, y, radius, until
        #: Times the robot found itself stuck and backed out (for logs and tests).
        self.stuck_events = 0
        self._discs: dict[tuple[int, float], np.ndarray] = {}
        self._detour_until = -math.inf
        self._keep_out: np.ndarray | None = None
        #: Detours planned round other robots (for logs and tests).
        self.detours = 0
        self._now = 0.0
        self._created_seen = self._completed_seen = self._ground_seen = self._rocks_seen = 0
        if coordinator is not None:
            # The oracle assigns on each robot's own path costs (straight lines across
            # craters sent robots where they could not go).
            coordinator.join(self.id, self.profile, self.blacklist)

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

    # ------------------------------------------------------------------ perception → tasks

    def _perceive(self, obs: Observation) -> None:
        if obs.scan_points is not None and len(obs.scan_points) and obs.sensor_origin is not None:
            window = self.own.insert(obs.scan_points, obs.sensor_origin)
            if obs.now >= self._next_merge:
                # Folding the own map into the merged view re-derives whole tiles; every 2 s
                # is plenty for planning, and costs a quarter of doing it per scan.
                self._next_merge = obs.now + 2.0
                self.share.refresh_local()
            if window is not None and self.config.detect_rocks:
                for cand in self.rocks.update(self.own, window, obs.now):
                    if not self._live_near("rock_candidate", cand.xy, 1.0, include_done=True):
                        self._create(
                            "rock_candidate", (float(cand.xy[0]), float(cand.xy[1])),
                            {"size": round(float(cand.size), 3), "height": round(float(cand.height), 3)},
                            obs.now, duration=self.config.times.image_s,
                        )
        for src, channel, payload in self.node.app_inbox:
            if channel == MAP_CHANNEL:
                try:
                    self.share.receive(payload)
                except ValueError as exc:
                    self.node.decode_errors["map"] += 1
                    self._event(obs.now, "reject", f"{self.id} rejected a map update from {src}: {exc}")
        self.node.app_inbox.clear()
        if obs.now >= self._next_map_send:
            self._next_map_send = obs.now + 5.0
            blob = self.share.make_update(max_bytes=48_000)
            if blob is not None:
                # Map tiles go to the team's robots only: mission control's link is narrow.
                for peer in self.config.team:
                    if peer != self.id:
                        self.map_bytes_sent += self.node.send_app(peer, MAP_CHANNEL, blob, Priority.BULK)

    def _explore_tasks(self, now: float) -> None:
        if now < self._next_frontier:
            return
        self._next_frontier = now + 4.0
        db = self.node.db
        # Close exploration tasks whose area has been seen: walking there would be wasted.
        min_left = self.frontier_cfg.min_gain * self.frontier_cfg.done_fraction
        for t in list(db.tasks):
            if t.kind == "exploration" and t.stage == Stage.LIVE:
                if self._unknown_near((t.x, t.y), self.frontier_cfg.view_radius) <= min_left:
                    self.node.cancel_task(t.id)
        if not self.config.explorer:
            return
        targets = find_targets(self.share.merged, self.arena_mask, self.frontier_cfg)
        for tg in targets[:40]:
            if not self._live_near("exploration", tg.xy, 3.0, include_done=False):
                self._create("exploration", (float(tg.xy[0]), float(tg.xy[1])),
                             {"gain": tg.gain}, now, duration=0.5)

    # ------------------------------------------------------------------ tick

    def tick(self, obs: Observation) -> Command:
        """One autonomy cycle; returns what the robot should do until the next one."""
        self.perceive(obs)
        return self.decide(obs)

    def perceive(self, obs: Observation) -> None:
        """The mapping half of a cycle: scan into the maps, map traffic, rock candidates."""
        if not self._dead:
            if obs.movers is not None:
                self._movers = obs.movers
            self._perceive(obs)

    def decide(self, obs: Observation) -> Command:
        """The planning half of a cycle: tasks from frontiers, the task node, behaviours."""
        if self._dead:
            return Command()
        self._now = obs.now
        self.blacklist.now = obs.now
        self.blacklist.pose = (obs.x, obs.y, obs.yaw)
        self.path_cost.now = obs.now
        self._explore_tasks(obs.now)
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
            self._exec = _Execution.for_task(self, task, obs)
            self.follower = self.follower_fast if task.kind == "exploration" else self.follower_precise
            self._event(obs.now, "start", f"{self.id} starts {task.kind} {task.id}")
        if self._exec is None:
            return Command()
        return self._exec.step(self, obs)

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
        self._exec = None
        self.follower.clear()
        self._path_goal = None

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
        self.follower.clear()
        self._path_goal = None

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
        self.follower.clear()

    def stop_planning(self) -> None:
        """From now on the robot only relays: its node syncs but plans nothing (end of run)."""
        self.node.stop_planning()

    def relay(self, now: float, x: float, y: float) -> None:
        """One sync-only cycle of the task node at ``(x, y)`` (after :meth:`stop_planning`)."""
        self.node.tick(now, RobotState(x, y))

    # ------------------------------------------------------------------ report

    def report(self, request: ReportRequest | None = None) -> AgentReport:
        """What the evaluation may know of this robot's mind (the port's third message).

        Creations, completions, executions, events and science results are those since the
        previous report; the rest is the state now.
        """
        req = request or ReportRequest()
        db = self.node.db
        log = db.created_log
        created = tuple(log[self._created_seen:])
        self._created_seen = len(log)
        completed = tuple(self.completed[self._completed_seen:])
        self._completed_seen = len(self.completed)
        ground = tuple(self.ground_samples[self._ground_seen:])
        self._ground_seen = len(self.ground_samples)
        rocks = tuple(self.analysed_rocks[self._rocks_seen:])
        self._rocks_seen = len(self.analysed_rocks)
        executions, self.executions = tuple(self.executions), []
        events, self.events = tuple(self.events), []
        observed = shape = None
        if req.maps:
            mask = self.own.observed
            observed, shape = np.packbits(mask.ravel()), tuple(mask.shape)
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
            plan=tuple(PlanStep(tid, u, o) for tid, u, o in self.last_log),
            path=None if path is None else np.array(path, dtype=np.float64),
            map_bytes_sent=self.map_bytes_sent,
            rejected=dict(self.node.decode_errors),
            explorer=self.config.explorer,
            tasks=tuple(t.copy() for t in db.tasks) if req.tasks else None,
            task_states=tuple(t.copy() for tid in req.task_ids if (t := db.get(tid)) is not None),
            observed=observed,
            observed_shape=shape,
        )

    # ------------------------------------------------------------------ motion

    def navigate(self, obs: Observation, goal: tuple[float, float], tol: float) -> tuple[Command, str]:
        """Velocity goal toward ``goal``; status ``arrived``, ``moving`` or ``blocked``."""
        xy = np.array([obs.x, obs.y])
        if obs.now < self._escape_until:
            return Command(vx=-ESCAPE_SPEED), "moving"  # backing out of a trap
        if self._stuck(obs, xy):
            return Command(vx=-ESCAPE_SPEED), "blocked"
        if math.hypot(goal[0] - obs.x, goal[1] - obs.y) <= tol:
            self.follower.clear()
            self._path_goal = None
            return Command(), "arrived"
        stale = self._path_goal != goal or obs.now - self._path_t > 8.0
        if not stale and self.follower.path is not None and self._obstacle_ahead(xy):
            # The path was planned through ground seen since (often unknown then): an
            # obstacle now lies on it, so the cost map is rebuilt and the path replanned.
            self.share.refresh_local()
            self.path_cost.invalidate()
            stale = True
        if stale or self.follower.path is None:
            path = self.path_cost.plan(xy, np.asarray(goal, float), keep_out=self._keep_outs(obs.now))
            self._path_t = obs.now
            if path is None:
                return Command(), "blocked"
            if self._path_goal != goal:
                self.follower.set_path(path, obs.now)
            else:
                # Same goal, fresher map: keep the follower's progress clock running.
                self.follower.update_path(path)
            self._path_goal = goal
        c = self.follower.step(obs.now, xy, obs.yaw, self._ground_cost(xy, obs.yaw))
        if c.status == "blocked":
            return Command(), "blocked"
        if c.status == "reached":
            return Command(), "arrived"
        vx, wz = c.vx, c.wz
        if math.hypot(goal[0] - obs.x, goal[1] - obs.y) > OBSTACLE_FAN_OFF_WITHIN_M:
            vx, wz = self._avoid_obstacles(obs, xy, vx, wz)
        vx, wz, held_by = self._avoid_movers(obs, vx, wz)
        if held_by is None:
            self._held_since = None
        elif self._held_since is None:
            self._held_since = obs.now
        elif obs.now - self._held_since >= MOVER_DETOUR_AFTER_S:
            self._detour(obs, xy, goal, held_by)
        # Slow down in turns: the lateral acceleration v·ω is what rolls a trotting robot
        # over at speed (Spot fell turning at 1.5 m/s), so it is capped.
        if abs(vx * wz) > LATERAL_ACCEL_MAX:
            vx = math.copysign(LATERAL_ACCEL_MAX / abs(wz), vx)
        return Command(vx, c.vy, wz), "moving"

    def _keep_outs(self, now: float) -> np.ndarray | None:
        """Discs the driven path must avoid now: a robot being detoured, recent traps."""
        self._traps = [t for t in self._traps if t[3] > now]
        discs = [t[:3] for t in self._traps]
        if self._keep_out is not None and now < self._detour_until:
            discs.extend(map(tuple, self._keep_out))
        return np.array(discs, dtype=np.float64) if discs else None

    def _stuck(self, obs: Observation, xy: np.ndarray) -> bool:
        """Whether the robot has tried to move for ``STUCK_AFTER_S`` without getting anywhere.

        The follower's blocked clock restarts with every new goal, and a planner that keeps
        switching tasks never lets it run out — while the robot stands trotting in place
        (ANYmal in a 19° crater bowl, 400 s). This check is on the body's own displacement,
        whatever the goal: a trapped robot backs out, keeps that spot out of its paths for
        a while (``TRAP_HOLD_S``) and gives the task up.
        """
        ref = self._progress_ref
        if ref is None or obs.now - self._last_nav > 1.0 or math.hypot(xy[0] - ref[1], xy[1] - ref[2]) > 0.6:
            self._progress_ref = (obs.now, float(xy[0]), float(xy[1]))
            self._last_nav = obs.now
            return False
        self._last_nav = obs.now
        if obs.now - ref[0] < STUCK_AFTER_S:
            return False
        self._progress_ref = None
        self._escape_until = obs.now + ESCAPE_S
        self._traps.append((float(xy[0]), float(xy[1]), TRAP_RADIUS_M, obs.now + TRAP_HOLD_S))
        self.follower.clear()
        self._path_goal = None
        self.stuck_events += 1
        self._event(obs.now, "stuck", f"{self.id} made no headway for {STUCK_AFTER_S:.0f} s at "
                    f"({xy[0]:.1f}, {xy[1]:.1f}): backs out, avoids the spot")
        if self._exec is not None:
            self.give_up(obs.now, "stuck")
        return True

    def _ground_cost(self, xy: np.ndarray, yaw: float) -> float:
        """Traversal cost of the ground under and just ahead of the robot (1 = flat, smooth).

        The follower slows down in proportion: slopes, steps and rough ground are where a
        trotting robot at full speed loses its footing. An obstacle (a rock) beside or just
        ahead of the body counts as rough ground too: passing one at full trot, a swinging
        foot lands on it (Spot fell passing a 0.47 m rock 0.4 m off its path).
        """
        f = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-f[1], f[0]])
        probe = xy + np.array([0.0 * f, 0.4 * f, 0.8 * f])
        c = self.own.sample(self.own.cost, probe)
        c = c[np.isfinite(c)]
        cost = float(c.max()) if len(c) else 1.0
        near = xy + np.array([0.5 * f + 0.45 * left, 0.5 * f - 0.45 * left, 0.9 * f,
                              0.45 * left, -0.45 * left])
        if _obstacle_at(self.own, near).any():
            cost = max(cost, OBSTACLE_NEAR_COST)
        return cost

    def _obstacle_ahead(self, xy: np.ndarray, ahead_m: float = 3.0) -> bool:
        """Whether the next ``ahead_m`` of the path cross an obstacle on the merged map."""
        path = self.follower.path
        if path is None or len(path) < 2:
            return False
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        i0 = int(np.argmin(np.linalg.norm(path - xy, axis=1)))
        ss = np.arange(s[i0], min(s[-1], s[i0] + ahead_m), 0.1)
        if len(ss) == 0:
            return False
        pts = np.column_stack([np.interp(ss, s, path[:, 0]), np.interp(ss, s, path[:, 1])])
        # Skip the first half metre: the robot may be standing in an inflated margin.
        pts = pts[np.linalg.norm(pts - xy, axis=1) > 0.5]
        if len(pts) == 0:
            return False
        offs = [(0.0, 0.0), (0.25, 0.0), (-0.25, 0.0), (0.0, 0.25), (0.0, -0.25)]
        probe = np.concatenate([pts + np.array(o) for o in offs])
        # The own map first: it has this second's scans, the merged view may lag.
        for gmap in (self.own, self.share.merged):
            if _obstacle_at(gmap, probe).any():
                return True
        return False

    def _avoid_obstacles(self, obs: Observation, xy: np.ndarray, vx: float, wz: float
                         ) -> tuple[float, float]:
        """Steer away from a mapped obstacle that came close to the body.

        The path keeps its inflation margin from rocks, but a trotting robot drifts off it
        in turns by a few decimetres (Spot, passing a 0.5 m tall rock 0.64 m off its path,
        drifted onto it and fell). An obstacle inside the probe fan ahead turns the robot
        away from it; one on the path itself is the replanning check's business
        (:meth:`_obstacle_ahead`).
        """
        if vx <= 0:
            return vx, wz
        ang = _OBSTACLE_FAN_ANGLES + obs.yaw
        pts = xy + np.column_stack([np.cos(ang), np.sin(ang)]) * _OBSTACLE_FAN_RANGES[:, None]
        hit = _obstacle_at(self.own, pts)
        if not hit.any():
            return vx, wz
        rel = _OBSTACLE_FAN_ANGLES[hit]
        # Turn away from the side with the obstacle(s); weighted to the nearest bearings.
        push = float(np.sum(-np.sign(rel) * np.cos(rel)))
        # Steer only, never stop: the ground cost already slowed the robot, and a stop with
        # a turn fought the follower's turn back (robots spun in place for minutes).
        wz = float(np.clip(wz + 0.35 * push, -self.config.top_yaw_rate, self.config.top_yaw_rate))
        return vx, wz

    def _avoid_movers(self, obs: Observation, vx: float, wz: float
                      ) -> tuple[float, float, np.ndarray | None]:
        """Local avoidance of other robots seen by the lidar (the map leaves them out).

        Something moving within ``AVOID_RANGE`` ahead slows the robot in proportion to the
        gap and turns it to its right; two robots meeting head-on both keep right and pass.
        On a detour (planned around the robot in the way) only a hard stop remains, so the
        two do not hold each other again.

        Returns:
            (vx, wz, position of the robot holding this one back, or None).
        """
        m = self._movers
        if m is None or len(m) == 0 or vx <= 0:
            return vx, wz, None
        rel = m - np.array([obs.x, obs.y])
        dist = np.hypot(rel[:, 0], rel[:, 1])
        bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - obs.yaw)
        ahead = (dist < AVOID_RANGE) & (np.abs(bearing) < np.radians(55))
        if not ahead.any():
            return vx, wz, None
        k = int(np.flatnonzero(ahead)[np.argmin(dist[ahead])])
        gap = float(dist[k])
        if obs.now < self._detour_until:
            if gap > 0.9:
                return vx, wz, None
            return 0.0, wz, m[k]
        vx = min(vx, max(0.0, 0.5 * (gap - 0.9)))
        wz = max(-self.config.top_yaw_rate, wz - 0.5)  # keep right
        return vx, wz, (m[k] if vx < 0.1 else None)

    def _detour(self, obs: Observation, xy: np.ndarray, goal: tuple[float, float],
                other: np.ndarray) -> None:
        """Plan around a robot that has held this one back for a while.

        Two robots that each wait for the other to pass (one working at a rock in the
        other's way, or both heading through one gap) would otherwise wait for ever: the
        map leaves robots out, so the path runs through the other. The detour keeps a disc
        around it out of this one query; if there is no way around, the blocked-robot
        logic (give-up after no progress) takes over.
        """
        self._held_since = None
        o = np.asarray(other, dtype=np.float64)
        g = np.asarray(goal, dtype=np.float64)
        if math.hypot(*(g - o)) < MOVER_KEEP_OUT_M:
            return  # the goal is where the other robot stands: nothing to go round
        keep = np.array([[o[0], o[1], MOVER_KEEP_OUT_M]])
        # Keep right: a second disc closes the passage on our left of the other robot, so
        # two robots detouring round each other at once pass on opposite sides (each on its
        # right) instead of picking the same gap. Without a way on the right, either side.
        u = (o - xy) / max(float(np.hypot(*(o - xy))), 1e-6)
        keep_right = np.vstack([keep, [*(o + 1.2 * np.array([-u[1], u[0]])), 0.9]])
        self.detours += 1
        path = self.path_cost.plan(xy, g, keep_out=keep_right)
        if path is not None:
            keep = keep_right
        else:
            path = self.path_cost.plan(xy, g, keep_out=keep)
        if path is None:
            return
        self.follower.update_path(path)
        self._path_t = obs.now
        self._keep_out = keep
        self._detour_until = obs.now + MOVER_DETOUR_S
        self._event(obs.now, "detour", f"{self.id} detours round a robot at "
                    f"({other[0]:.1f}, {other[1]:.1f})")

    def face(self, obs: Observation, point: tuple[float, float]) -> tuple[Command, bool]:
        """Turn in place toward ``point``; True once facing it."""
        err = wrap_angle(math.atan2(point[1] - obs.y, point[0] - obs.x) - obs.yaw)
        if abs(err) < 0.15:
            return Command(), True
        wz = float(np.clip(1.5 * err, -self.config.top_yaw_rate, self.config.top_yaw_rate))
        if abs(wz) < 0.3:
            wz = math.copysign(0.3, wz)
        return Command(wz=wz), False

    def request(self, kind: str, target: tuple[float, float, float]) -> Request:
        """A new request: ``image`` of a target, or an instrument (``xrf_rock``,
        ``xrf_ground``) at a point."""
        self._req += 1
        if kind == "image":
            return ImageRequest(self._req, target)
        return InstrumentRequest(self._req, kind, target)


#: The probe fan of :meth:`RobotAgent._avoid_obstacles`: bearings (rad, 0 = ahead) and
#: distances (m) from the base centre; the body's half-length is about 0.5 m.
_OBSTACLE_FAN_ANGLES = np.radians(np.tile([-70.0, -40.0, -15.0, 0.0, 15.0, 40.0, 70.0], 2))
_OBSTACLE_FAN_RANGES = np.repeat([0.5, 0.75], 7)


def _obstacle_at(gmap: GridMap, xy: np.ndarray) -> np.ndarray:
    """Whether each point lies on an observed obstacle cell of ``gmap``.

    Samples the cost layer (inf on obstacles, NaN where unseen) at the points only, instead
    of building the whole-grid ``obstacle`` mask for a handful of probes.
    """
    return np.isposinf(gmap.sample(gmap.cost, xy))


# ---------------------------------------------------------------------- behaviours


@dataclass
class _Step:
    kind: str  # goto, face, arm, wait, image, xrf, charge, explore_check
    goal: tuple[float, float] | None = None
    tol: float = 0.5
    seconds: float = 0.0
    pose: str | None = None
    point: tuple[float, float, float] | None = None


@dataclass
class _Execution:
    """A task being executed as a list of steps."""

    task: Task
    steps: list[_Step]
    i: int = 0
    t_step: float | None = None
    work_t0: float | None = None
    blocked: int = 0
    pending: Request | None = None
    result: object = None

    @staticmethod
    def for_task(agent: RobotAgent, task: Task, obs: Observation) -> _Execution:
        cfg, times = agent.config, agent.config.times
        here = np.array([obs.x, obs.y])
        p = np.array([task.x, task.y])
        d = p - here
        dist = float(np.linalg.norm(d))
        u = d / dist if dist > 1e-6 else np.array([math.cos(obs.yaw), math.sin(obs.yaw)])
        tp = (float(p[0]), float(p[1]))
        if task.kind == "exploration":
            steps = [_Step("goto", tp, tol=1.5)]
        elif task.kind == "rock_candidate":
            # A context image needs the rock in view within a few metres, not a precise stop.
            stand = p - u * min(2.5, max(dist, 1.5))
            steps = [
                _Step("goto", (float(stand[0]), float(stand[1])), tol=1.2),
                _Step("face", tp),
                _Step("wait", seconds=times.image_s),
                _Step("image", point=(tp[0], tp[1], 0.0)),
            ]
        elif task.kind == "rock_analysis":
            r = 0.5 * float(task.params.get("size", 0.4))
            off = max(cfg.arm_reach, r + 0.7)
            stand = p - u * off
            # Grind the rock's near flank, half a radius in from its centre, near its top.
            tool = p - u * 0.5 * r
            steps = [
                _Step("arm", pose="stowed"),
                _Step("goto", (float(stand[0]), float(stand[1])), tol=0.25),
                _Step("face", tp),
                _Step("arm", pose="grind", point=(float(tool[0]), float(tool[1]), float("nan"))),
                _Step("wait", seconds=times.grind_s),
                _Step("arm", pose="closeup", point=(float(tool[0]), float(tool[1]), float("nan"))),
                _Step("wait", seconds=times.closeup_s),
                _Step("image", point=(tp[0], tp[1], 0.0)),
                _Step("arm", pose="grind", point=(float(tool[0]), float(tool[1]), float("nan"))),
                _Step("wait", seconds=times.xrf_s),
                _Step("xrf", point=(tp[0], tp[1], 0.0)),
                _Step("arm", pose="stowed"),
            ]
        elif task.kind == "ground_analysis":
            stand = p - u * cfg.arm_reach
            steps = [
                _Step("arm", pose="stowed"),
                _Step("goto", (float(stand[0]), float(stand[1])), tol=0.3),
                _Step("face", tp),
                _Step("arm", pose="grind", point=(tp[0], tp[1], float("nan"))),
                _Step("wait", seconds=times.ground_s),
                _Step("xrf", point=(tp[0], tp[1], 0.0)),
                _Step("arm", pose="stowed"),
            ]
        elif task.kind == "recharge":
            steps = [_Step("goto", tp, tol=1.5), _Step("charge", seconds=times.recharge_s)]
        else:
            steps = [_Step("goto", tp, tol=0.5), _Step("wait", seconds=task.duration)]
        if not cfg.arm:
            steps = [s for s in steps if s.kind != "arm"]
        return _Execution(task, steps)

    def step(self, agent: RobotAgent, obs: Observation) -> Command:
        now = obs.now
        while self.i < len(self.steps):
            s = self.steps[self.i]
            if self.t_step is None:
                self.t_step = now
            if s.kind == "goto":
                if self.task.kind == "exploration":
                    left = agent._unknown_near((self.task.x, self.task.y), agent.frontier_cfg.view_radius)
                    if left <= agent.frontier_cfg.min_gain * agent.frontier_cfg.done_fraction:
                        agent.finish(now, ok=False)
                        return Command()
                cmd, status = agent.navigate(obs, s.goal, s.tol)
                if status == "moving":
                    return cmd
                if status == "blocked":
                    self.blocked += 1
                    agent.follower.clear()
                    agent._path_goal = None
                    if self.blocked >= 3:
                        agent.give_up(now, "no progress / no path")
                        return Command()
                    return Command()
                self._next(now, agent)
                continue
            if s.kind == "face":
                cmd, ok = agent.face(obs, s.goal)
                if not ok and now - self.t_step < 20.0:
                    return cmd
                self._next(now, agent)
                continue
            if s.kind == "arm":
                cmd = Command(arm=ArmPose(s.pose, s.point))
                if now - self.t_step < 0.6 or (not obs.arm_reached and now - self.t_step < 20.0):
                    return cmd
                self._next(now, agent)
                continue
            if s.kind == "wait":
                if now - self.t_step < s.seconds:
                    return Command()
                self._next(now, agent)
                continue
            if s.kind in ("image", "xrf"):
                if self.pending is None:
                    # The request names the instrument's target: a rock or the ground.
                    kind = s.kind if s.kind == "image" else (
                        "xrf_rock" if self.task.kind == "rock_analysis" else "xrf_ground")
                    self.pending = agent.request(kind, s.point)
                    return Command(requests=[self.pending])
                if self.pending.id not in obs.results:
                    if now - self.t_step > 10.0:  # the instrument never answered
                        self.pending = None
                        self._next(now, agent)
                        continue
                    return Command()
                self.result = obs.results[self.pending.id]
                self._deliver(agent, s.kind, now)
                self.pending = None
                self._next(now, agent)
                continue
            if s.kind == "charge":
                if obs.battery < 0.98 and now - self.t_step < s.seconds:
                    return Command(charging=True)
                self._next(now, agent)
                continue
            self._next(now, agent)
        agent.finish(now, ok=True)
        return Command()

    def _next(self, now: float, agent: RobotAgent) -> None:
        s = self.steps[self.i]
        self.i += 1
        self.t_step = None
        if s.kind == "goto" and self.work_t0 is None:
            # Arrived: from here on the time is work on the task (duplicated if others do it).
            self.work_t0 = now
            agent.node.begin_execution(self.task.id)

    def _deliver(self, agent: RobotAgent, kind: str, now: float) -> None:
        t = self.task
        if kind == "image" and t.kind == "rock_candidate":
            img = self.result.data if isinstance(self.result, ImageResult) else b""
            head = json.dumps({"task": t.id, "x": t.x, "y": t.y,
                               "size": t.params.get("size", 0.0), "by": agent.id}).encode()
            agent.node.send_app("mc", IMAGE_CHANNEL, len(head).to_bytes(2, "big") + head + bytes(img))
            agent._event(now, "image", f"{agent.id} sent a context image of {t.id} ({len(img)} B)")
        elif kind == "xrf" and t.kind == "rock_analysis":
            comp = dict(self.result.composition) if isinstance(self.result, RockComposition) else {}
            agent.analysed_rocks.append((t.id, comp))
            agent.node.send_app("mc", RESULT_CHANNEL, json.dumps(
                {"task": t.id, "kind": "rock", "x": t.x, "y": t.y, "composition": comp}).encode())
            agent._event(now, "xrf", f"{agent.id} analysed rock {t.id}: {comp}")
        elif kind == "xrf" and t.kind == "ground_analysis":
            value = float(self.result.tio2) if isinstance(self.result, GroundSample) else 0.0
            agent.ground_samples.append((t.x, t.y, value))
            new = agent.deposit.add_sample((t.x, t.y), value, inside=None)
            arena = agent.arena_mask
            spec = agent.own.spec
            for q in new:
                iy, ix = spec.cell_of(np.array([q]))
                if agent._live_near("ground_analysis", np.asarray(q), 0.5, include_done=True):
                    continue  # already planned (the rough grid, or another dense sample)
                if spec.contains_cell(iy, ix)[0] and arena[int(iy[0]), int(ix[0])]:
                    agent._create("ground_analysis", q, {"dense": True}, now,
                                  duration=agent.config.times.ground_s)
            agent.node.send_app("mc", RESULT_CHANNEL, json.dumps(
                {"task": t.id, "kind": "ground", "x": t.x, "y": t.y, "TiO2": value}).encode())
            if value >= agent.deposit.threshold:
                agent._event(now, "titanium", f"{agent.id} found TiO2 {value:.3f} at ({t.x:.1f}, {t.y:.1f})")
