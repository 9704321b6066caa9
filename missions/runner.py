"""The mission runner: wires a scenario into one run of physics, sensing, autonomy and comms.

:class:`Mission` builds the world and the scene, one :class:`~autonomy.agent.RobotAgent` per
robot, mission control with its operators, the simulated network, the sensors, batteries,
health estimators, faults, the invariant checker and the recorder — then registers periodic
jobs on the sim-time :class:`~sim.runner.Runner`:

========== ======= =========================================================
job        period  what
========== ======= =========================================================
sensing    1/rate  each robot's lidar scan (staggered between robots)
mapping    1 s     each agent's perceive half (map insert, sharing, rocks)
planning   0.25 s  each agent's decide half (tasks, planner, behaviour)
network    0.1 s   positions to the network, deliveries
bookkeep   0.1 s   battery drain / charge, health estimate, falls
mission    1 s     mission control: operators, analysis tasks; faults
metrics    5 s     coverage, invariant snapshots, stop-at-coverage
recording  0.5 s   poses, time series; every 5 s tasks, paths, lidar; 30 s maps
========== ======= =========================================================

Every draw of randomness comes from one named stream of the scenario seed.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from autonomy.agent import (
    IMAGE_CHANNEL,
    RESULT_CHANNEL,
    AgentConfig,
    Observation,
    RobotAgent,
    StepTimes,
)
from autonomy.agent_sync import RobotState, TaskNode
from autonomy.baselines import OracleCoordinator
from autonomy.codec import Keyring
from autonomy.health import HealthEstimator
from autonomy.mapshare import coverage_fraction
from autonomy.messages import GroundSample, ImageRequest, ImageResult, RockComposition
from autonomy.network import MC, LinkParams, SimNetwork
from autonomy.planner import EstState
from autonomy.seeding import stream
from autonomy.tasks import Stage
from autonomy.utility import RobotProfile, Weights
from missions.invariants import InvariantChecker
from missions.metrics import iou, points_in_polygon, polygon_area, sweep_bound_s, time_to_fraction
from missions.operators import Candidate, OperatorDesk, ground_grid
from missions.scenario import LinkSpec, Scenario, ScenarioError
from sim.battery import Battery
from sim.camera import ContextCamera, encode_image
from sim.faults import FaultInjector, weaken_actuators
from sim.instruments import Instruments
from sim.lidar import KIND_DYNAMIC, Lidar, LidarPattern, Sphere, pose_from_mount
from sim.recorder import Recorder, mission_blueprint, robot_color
from sim.runner import PhysicsDiverged, Runner
from sim.scene import Placement, Scene, build_scene
from worlds.generators import LunarConfig, desert, lunar, make_world
from worlds.terrain import World

KIND_COLORS = {
    "exploration": (80, 200, 255),
    "rock_candidate": (255, 170, 40),
    "rock_analysis": (230, 60, 60),
    "ground_analysis": (170, 90, 230),
    "recharge": (60, 220, 90),
}


log = logging.getLogger(__name__)

#: Near-field depth sensing (Spot's and ANYmal's front and side body stereo cameras, the
#: Husky's bumper camera): 8 rows looking 25°–65° down, 3 m range, 5° apart over the front
#: 240° — the ground behind is what the robot just walked over (a full turn cost a third
#: more rays for no decision).
NEAR_FIELD = LidarPattern(channels=8, vfov=(math.radians(-65.0), math.radians(-25.0)),
                          h_samples=48, hfov=math.radians(240.0), max_range=3.0, min_range=0.3,
                          rate_hz=2.0, range_noise=0.005, dropout=0.01)


#: A sensor that moved less than this since its last scan (and turned less than
#: ``STILL_TURN``), with no other robot within its range, would see the same static scene
#: again: the scan is skipped, as mapping front ends gate their input on travel. A Husky
#: grinding a rock, or an explorer idle once the arena is mapped, stands for minutes.
STILL_MOVE_M = 0.03
#: Largest change of any entry of the sensor's rotation matrix (≈ 1°) that counts as still.
STILL_TURN = 0.015
#: A still sensor scans again after this long anyway (s).
STILL_MAX_AGE_S = 10.0


@dataclass
class RunOptions:
    """How to run a scenario.

    Attributes:
        planner: Override of the scenario's planner.
        duration_s: Override of the mission length.
        stop_at_coverage: End the run once coverage reaches this fraction.
        record: Write a Rerun recording.
        out_dir: Where ``summary.json`` and ``recording.rrd`` go (None: nowhere).
        progress: Show a progress line on stderr.
        explore_only: Frontier exploration only (no science, no rock tasks).
    """

    planner: str | None = None
    duration_s: float | None = None
    stop_at_coverage: float | None = None
    record: bool = True
    out_dir: Path | None = None
    progress: bool = False
    explore_only: bool = False


def build_world(scn: Scenario) -> World:
    """Generate (or load) the scenario's world."""
    w = scn.world
    seed = scn.seed if w.seed is None else w.seed
    if w.terrain_file:
        from worlds.io import load_terrain

        grid = load_terrain(w.terrain_file)
        return World("file", seed, grid, base=grid.center)
    if w.generator == "lunar":
        cfg = LunarConfig(
            size=w.size_m, resolution=w.resolution_m, craters=w.craters, rocks=w.rocks,
            science_fraction=w.science_fraction, habitat=w.habitat, deposits=w.deposits,
        )
        return lunar(seed, cfg)
    if w.generator == "desert":
        return desert(seed, size=w.size_m, resolution=w.resolution_m)
    return make_world(w.generator, seed)


def _link(spec: LinkSpec, blackouts: list[tuple[float, float]]) -> LinkParams:
    return LinkParams(
        latency_s=spec.latency_s,
        bandwidth_Bps=spec.bandwidth_bps / 8.0,
        loss=spec.loss,
        duplicate=spec.duplication,
        # Reordering comes from jitter larger than the gap between frames.
        jitter_s=0.5 * spec.reorder,
        range_m=spec.range_m if spec.range_m is not None else math.inf,
        blackouts=tuple(blackouts),
    )


def blackout_windows(scn: Scenario, duration: float) -> list[tuple[float, float]]:
    """The scheduled blackouts plus random ones drawn from the seed (Poisson arrivals)."""
    out = [(b.start_s, b.end_s) for b in scn.comms.blackouts]
    rb = scn.comms.random_blackouts
    if rb.per_hour > 0:
        rng = stream(scn.seed, "blackouts")
        t = 0.0
        while True:
            t += float(rng.exponential(3600.0 / rb.per_hour))
            if t >= duration:
                break
            out.append((t, t + float(rng.exponential(rb.mean_s))))
    return sorted(out)


@dataclass
class _RobotRuntime:
    """Sim-side state of one robot (what the robot's body and hardware hold)."""

    name: str
    kind: str
    agent: RobotAgent
    battery: Battery
    health: HealthEstimator
    lidar: Lidar
    actuators: np.ndarray
    pending_scans: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    near: Lidar | None = None
    movers: np.ndarray | None = None
    results: dict[int, object] = field(default_factory=dict)
    arm_cmd: tuple | None = None
    charging: bool = False
    cmd_speed: float = 0.0
    alive: bool = True
    falls: int = 0
    was_fallen: bool = False
    distance: float = 0.0
    last_xy: np.ndarray | None = None
    lidar_mode: str | None = None
    battery_min: float = 1.0
    done_seen: int = 0
    created_seen: int = 0


class Mission:
    """One run of a scenario.

    Args:
        scenario: The validated scenario.
        options: How to run it.
    """

    def __init__(self, scenario: Scenario, options: RunOptions | None = None) -> None:
        self.scn = scn = scenario
        self.opt = opt = options or RunOptions()
        self.planner = opt.planner or scn.planner.name
        self.duration = opt.duration_s or scn.duration_s
        self.stop_at = opt.stop_at_coverage if opt.stop_at_coverage is not None else scn.stop_at_coverage
        self.world = world = build_world(scn)
        self.arena = np.asarray(scn.arena, float) if scn.arena else world.arena_polygon()
        self.base = tuple(scn.base) if scn.base else world.base
        self._check_geometry()
        self.scene: Scene = build_scene(
            world, [Placement(r.name, r.kind, r.start.x, r.start.y, r.start.yaw) for r in scn.team]
        )
        self.runner = Runner(self.scene)
        self.events: list[tuple[float, str, str]] = []
        self._build_network()
        self._build_agents()
        self._build_mission_control()
        self._build_intruders()
        self.instruments = Instruments(world, stream(scn.seed, "instruments"), scn.science.xrf_noise)
        self.camera: ContextCamera | None = None
        self.checker = InvariantChecker(set(self.keys_ids), workers={r.name for r in scn.team})
        self.faults = FaultInjector(scn.faults, self.net, stream(scn.seed, "faults"), {
            "kill": self._kill, "damage": self._damage, "battery": self._battery_fault,
            "lidar": self._lidar_fault, "reboot": self._reboot, "log": self._log_fault,
        })
        self.lidar_rngs = {r.name: stream(scn.seed, "lidar", r.name) for r in scn.team}
        spec = self.rt[0].agent.own.spec
        self.spec = spec
        self.arena_mask = spec.polygon_mask(self.arena)
        self.first_seen = np.full(spec.shape, -1, np.int8)
        #: Explorer overlap when coverage first reached 99 % (None until then).
        self.overlap_at_t99: float | None = None
        self.coverage_curve: list[tuple[float, float]] = [(0.0, 0.0)]
        self._heals_seen: set[float] = set()
        self._events_logged = 0
        self._mc_created_seen = 0
        self._obs: dict[str, Observation] = {}
        self._last_scan: dict = {}
        self._scan_pose: dict[tuple[str, str], tuple[float, np.ndarray, np.ndarray, Lidar]] = {}
        self.scans_taken = 0
        self.scans_skipped = 0
        self.diverged: dict | None = None
        self.rec: Recorder | None = None
        if opt.record and opt.out_dir is not None:
            self.rec = Recorder(
                Path(opt.out_dir) / "recording.rrd.partial",
                recording_id=f"{scn.name}-{self.planner}-seed{scn.seed}",
                blueprint=mission_blueprint(),
            )
        self._register_jobs()

    # ------------------------------------------------------------------ building

    def _check_geometry(self) -> None:
        g = self.world.terrain
        for i, r in enumerate(self.scn.team):
            if not g.contains(r.start.x, r.start.y, margin=1.0):
                raise ScenarioError(
                    f"team[{i}].start: ({r.start.x}, {r.start.y}) is outside the world "
                    f"(x {g.bounds[0]:.1f}..{g.bounds[2]:.1f}, y {g.bounds[1]:.1f}..{g.bounds[3]:.1f}, "
                    "1 m margin)"
                )
        x0, y0, x1, y1 = g.bounds
        if (self.arena[:, 0].min() < x0 or self.arena[:, 0].max() > x1
                or self.arena[:, 1].min() < y0 or self.arena[:, 1].max() > y1):
            raise ScenarioError("arena: the polygon reaches outside the world's terrain")
        if not g.contains(*self.base):
            raise ScenarioError(f"base: {self.base} is outside the world")

    def _build_network(self) -> None:
        scn = self.scn
        if self.planner == "oracle":
            # The reference has perfect, instant communication.
            perfect = LinkParams(latency_s=0.0, bandwidth_Bps=math.inf)
            robot_link = mc_link = perfect
            self.blackouts: list[tuple[float, float]] = []
        else:
            self.blackouts = blackout_windows(scn, self.duration)
            robot_link = _link(scn.comms.robots, self.blackouts)
            mc_link = _link(scn.comms.mission_control, self.blackouts)
        self.net = SimNetwork(stream(scn.seed, "network"), robot_link, mc_link, self.base)
        keys = scn.security.keyring
        self.keys_ids = [r.name for r in scn.team] + [MC]
        self.keyring: Keyring | None = None
        if keys:
            missing = [k for k in self.keys_ids if k not in keys]
            if missing:
                raise ScenarioError(f"security.keyring: missing keys for {missing}")
            try:
                self.keyring = Keyring({k: bytes.fromhex(v) for k, v in keys.items()})
            except ValueError:
                raise ScenarioError("security.keyring: expected hexadecimal keys") from None

    def _build_agents(self) -> None:
        scn, world = self.scn, self.world
        tt = scn.task_times
        times = StepTimes(tt.rock_candidate_image_s, tt.rock_analysis_grind_s,
                          tt.rock_analysis_closeup_s, tt.xrf_measure_s, tt.ground_analysis_s,
                          tt.recharge_s)
        self.coordinator = None
        self.rt: list[_RobotRuntime] = []
        profiles = {}
        bounds = tuple(float(b) for b in world.terrain.bounds)
        ground_origin = (float(self.arena[:, 0].min() + scn.science.ground_grid_m / 2),
                         float(self.arena[:, 1].min() + scn.science.ground_grid_m / 2))
        for entry, handle in zip(scn.team, self.scene.robots, strict=True):
            cap = handle.capabilities
            tv = dict(entry.type_values) or {k: 10.0 for k in cap.task_kinds}
            tv = {k: v for k, v in tv.items() if k in cap.task_kinds}
            if self.opt.explore_only:
                tv = {k: v for k, v in tv.items() if k in ("exploration", "recharge")}
            explorer = "exploration" in tv and tv["exploration"] >= 0.5 * max(tv.values())
            # Battery per metre at top speed: the datasheet power over the battery energy.
            per_m = (cap.power_idle_w + cap.power_per_mps_w * cap.top_speed) / (
                3600.0 * cap.battery_wh * cap.top_speed)
            acfg = AgentConfig(
                # Autonomy keeps a margin below the controller's limits: turning fast, or
                # trotting at full speed on crater walls, was where the quadrupeds fell.
                robot_id=entry.name, top_speed=(0.85 if cap.legged else 1.0) * cap.top_speed,
                top_yaw_rate=0.6 * cap.top_yaw_rate,
                type_values=tv,
                weights=Weights(entry.weights.type, entry.weights.path, entry.weights.battery,
                                entry.weights.health),
                base=self.base, arena=self.arena, map_bounds=bounds, cell=scn.mapping.cell_m,
                mapping_range=scn.mapping.range_m, planner=self.planner, depth=scn.planner.depth,
                plan_period_s=scn.planner.period_s, lease_s=scn.planner.lease_s,
                explorer=explorer, detect_rocks=not self.opt.explore_only,
                arm=not cap.legged, times=times,
                science=(ground_origin, scn.science.dense_spacing_m, scn.science.titanium_threshold),
                battery_per_m=per_m, team=tuple(r.name for r in scn.team),
            )
            transport = self.net.add_node(entry.name, (entry.start.x, entry.start.y))
            if self.planner == "oracle" and self.coordinator is None:
                self.coordinator = OracleCoordinator({})
            agent = RobotAgent(acfg, transport, self.keyring, set(self.keys_ids), self.coordinator)
            profiles[entry.name] = agent.profile
            lp = entry.lidar
            pattern = LidarPattern(
                channels=lp.channels, vfov=(math.radians(lp.vfov_deg[0]), math.radians(lp.vfov_deg[1])),
                h_samples=lp.horizontal, max_range=lp.range_m, rate_hz=lp.rate_hz,
                range_noise=lp.noise_m, dropout=lp.dropout,
            )
            m = self.scene.model
            acts = np.array([a for a in range(m.nu) if (mujoco.mj_id2name(
                m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or "").startswith(handle.prefix)], int)
            self.rt.append(_RobotRuntime(
                entry.name, entry.kind, agent, Battery(cap, entry.battery_start),
                HealthEstimator(), Lidar(world, pattern), acts,
                near=Lidar(world, NEAR_FIELD, step=0.1),
            ))
        self._lidar_patterns = {r.name: r.lidar.pattern for r in self.rt}

    def _build_mission_control(self) -> None:
        scn = self.scn
        tr = self.net.add_node(MC, self.base)
        from autonomy.agent_sync import NodeConfig

        # Mission control's link is narrow and delayed: digest it no more often than 15 s.
        self.mc = TaskNode(MC, RobotProfile(MC, {}), None, tr,
                           NodeConfig(peer_sync_period_s={r.name: 15.0 for r in scn.team}),
                           keyring=self.keyring, authorized=set(self.keys_ids))
        self.desk = OperatorDesk(
            scn.operators.count, scn.operators.review_time_s, scn.operators.error_rate,
            self._science_truth, stream(scn.seed, "operators"),
        )
        self.grid_points = np.zeros((0, 2))
        self.mc_results: list[dict] = []
        if not self.opt.explore_only and any("ground_analysis" in r.agent.profile.type_utility for r in self.rt):
            pts = ground_grid(self.arena, scn.science.ground_grid_m,
                              lambda p: points_in_polygon(p, self.arena))
            self.grid_points = pts
            for p in pts:
                self.mc.create_task("ground_analysis", (float(p[0]), float(p[1])),
                                    {"grid": True}, scn.task_times.ground_analysis_s)

    def _build_intruders(self) -> None:
        from missions.tools.intruder import Intruder

        self.intruders = []
        for i in range(self.scn.security.intruders):
            nid = f"intruder{i}"
            tr = self.net.add_node(nid, self.base)
            self.intruders.append(Intruder(nid, tr, stream(self.scn.seed, nid), rate_hz=2.0,
                                           team=[r.name for r in self.scn.team] + [MC]))

    def _science_truth(self, xy: tuple[float, float]) -> bool:
        return self.instruments.is_science_rock(xy)

    # ------------------------------------------------------------------ faults

    def _runtime(self, name: str | None) -> _RobotRuntime:
        for r in self.rt:
            if r.name == name:
                return r
        raise ScenarioError(f"faults: no robot {name!r} in the team")

    def _kill(self, name: str) -> None:
        r = self._runtime(name)
        r.alive = False
        r.agent.die()
        self.net.down.add(name)
        h = self.scene.robot(name)
        h.controller.set_goal(0.0, 0.0, 0.0)
        self.checker.record_death(self.runner.time, name, list(r.agent.node.db.tasks),
                                  live={k: v for k, v in self._replicas().items() if k != name})
        self.checker.forget(name)

    def _damage(self, name: str, severity: float) -> None:
        r = self._runtime(name)
        h = self.scene.robot(name)
        part = "LF_" if r.kind in ("spot", "anymal") else "wheel_f"
        ids = weaken_actuators(self.scene.model, h.prefix, part, severity)
        self._log_fault(f"{name}: {len(ids)} actuators weakened by {severity:.0%}")

    def _battery_fault(self, name: str, fraction: float) -> None:
        self._runtime(name).battery.drop(fraction)

    def _lidar_fault(self, name: str, mode: str | None) -> None:
        r = self._runtime(name)
        r.lidar_mode = mode
        base = self._lidar_patterns[name]
        pattern = base
        if mode == "lidar_noise":
            from dataclasses import replace

            pattern = replace(base, range_noise=base.range_noise * 30 + 0.05)
        r.lidar = Lidar(self.world, pattern)

    def _reboot(self, name: str, wipe: bool) -> None:
        r = self._runtime(name)
        self.checker.forget(name, wiped=wipe)
        r.agent.reboot(wipe)

    def _log_fault(self, text: str) -> None:
        self.events.append((self.runner.time, "fault", text))

    # ------------------------------------------------------------------ jobs

    def _register_jobs(self) -> None:
        run = self.runner
        n = len(self.rt)
        for i, r in enumerate(self.rt):
            period = 1.0 / r.lidar.pattern.rate_hz
            run.every("sensing", period, lambda t, r=r: self._sense(r, t), phase=period * i / n)
            if r.near is not None:
                near = 1.0 / r.near.pattern.rate_hz
                run.every("sensing", near, lambda t, r=r: self._sense_near(r, t),
                          phase=near * (i + 0.5) / n)
        # Mapping folds in a second of scans at a time: inserting two scans in one batch
        # costs little more than one.
        run.every("mapping", 1.0, self._map_all, phase=0.25)
        # Behaviours and the path follower run at 4 Hz (the planner inside plans every
        # ``planner.period_s``): at 2 Hz a robot at 1.5 m/s weaved along its path.
        run.every("planning", 0.25, self._plan_all, phase=0.26)
        run.every("network", 0.1, self._network)
        run.every("bookkeeping", 0.1, self._bookkeep)
        run.every("mission_control", 1.0, self._mission_control, phase=0.5)
        run.every("metrics", 5.0, self._metrics, phase=5.0)
        if self.rec is not None:
            # Budget: ~4 KB/s of recording, so a 4 h mission stays near 60 MB.
            run.every("recording", 0.5, self._record_fast)
            run.every("recording", 5.0, self._record_slow, phase=1.0)

    def _scan(self, r: _RobotRuntime, sensor: Lidar, t: float, which: str):
        """One scan of ``sensor`` from ``r``'s lidar mount; other robots are in the scene.

        Returns None (and scans nothing) when the sensor is still and no other robot is
        within its range: the scene it would see is the one it saw (``STILL_MOVE_M``).
        """
        d = self.scene.data
        h = self.scene.robot(r.name)
        rot = d.xmat[h.base_body].reshape(3, 3)
        mount = h.capabilities.lidar
        origin, srot = pose_from_mount(d.xpos[h.base_body], rot, mount.pos, mount.pitch)
        others = [Sphere(tuple(d.xpos[o.base_body]), 0.45) for o in self.scene.robots if o is not h]
        key = (r.name, which)
        last = self._scan_pose.get(key)
        reach = sensor.pattern.max_range + 1.0
        if (last is not None and last[3] is sensor and t - last[0] < STILL_MAX_AGE_S
                and float(np.linalg.norm(origin - last[1])) < STILL_MOVE_M
                and float(np.abs(srot - last[2]).max()) < STILL_TURN
                and all(math.dist(o.center[:2], origin[:2]) > reach for o in others)):
            self.scans_skipped += 1
            r.movers = np.zeros((0, 2))  # nobody within range, so nobody to avoid
            return None
        self._scan_pose[key] = (t, origin.copy(), srot.copy(), sensor)
        self.scans_taken += 1
        scan = sensor.scan(origin, srot, self.lidar_rngs[r.name], t, spheres=others)
        # Other robots' returns stay out of the map: a real stack tracks and filters them.
        # Scans queue up until the robot's next mapping cycle (each keeps its own origin, as
        # the mapping range is measured from where the scan was taken).
        r.pending_scans.append((scan.points_except(KIND_DYNAMIC), scan.origin))
        self._track_movers(r, scan)
        return scan

    def _sense(self, r: _RobotRuntime, t: float) -> None:
        if not r.alive or r.lidar_mode == "lidar_dropout":
            return
        scan = self._scan(r, r.lidar, t, "lidar")
        if scan is not None:
            self._last_scan[r.name] = scan

    def _sense_near(self, r: _RobotRuntime, t: float) -> None:
        """The body's depth cameras: the ground right around the feet, where the spinning
        lidar is blind (its lowest beam reaches the ground ~2 m out), at their own rate."""
        if not r.alive or r.near is None or r.lidar_mode is not None:
            return
        self._scan(r, r.near, t, "near")

    @staticmethod
    def _track_movers(r: _RobotRuntime, scan) -> None:
        # Other robots as the latest scan saw them (local avoidance; the map leaves them out).
        movers = scan.hit & (scan.kind == KIND_DYNAMIC)
        r.movers = (scan.origin + scan.directions[movers] * scan.ranges[movers, None])[:, :2]

    def _observation(self, r: _RobotRuntime, t: float, scans: bool) -> Observation:
        d = self.scene.data
        h = self.scene.robot(r.name)
        pos = d.xpos[h.base_body]
        v = h.body_velocity(d)
        pts, origin = None, None
        if scans and r.pending_scans:
            # Points beyond the mapping range of their own scan's origin are dropped here, so
            # scans taken from different places can be inserted as one batch.
            keep = [p[np.sum((p - o) ** 2, axis=1) <= self.scn.mapping.range_m**2]
                    for p, o in r.pending_scans]
            pts = np.concatenate(keep) if keep else None
            origin = r.pending_scans[-1][1]
            r.pending_scans = []
        arm_ok = True
        arm = getattr(h.controller, "arm", None)
        if arm is not None and r.arm_cmd is not None:
            arm_ok = arm.stowed if r.arm_cmd.pose == "stowed" else arm.reached
        results = {}
        if not scans:
            results, r.results = r.results, {}
        movers = r.movers
        return Observation(t, float(pos[0]), float(pos[1]), h.yaw(d), float(math.hypot(v[0], v[1])),
                           r.battery.charge, r.health.health, pts, origin, arm_ok, results, movers)

    def _map_all(self, t: float) -> None:
        for r in self.rt:
            if not r.alive:
                continue
            r.agent.perceive(self._observation(r, t, scans=True))

    def _plan_all(self, t: float) -> None:
        if self.coordinator is not None:
            self._oracle_update()
        for r in self.rt:
            if not r.alive:
                continue
            obs = self._obs[r.name] = self._observation(r, t, scans=False)
            cmd = r.agent.decide(obs)
            self._apply(r, cmd, t)
            for ev in r.agent.events:
                self.events.append((ev.time, ev.kind, ev.text))
            r.agent.events.clear()

    def _oracle_update(self) -> None:
        states, tasks, executing = {}, {}, {}
        for r in self.rt:
            if not r.alive:
                continue
            obs = self._obs.get(r.name)
            if obs is None:
                continue
            states[r.name] = EstState(obs.x, obs.y, obs.battery, obs.health, obs.now)
            executing[r.name] = r.agent.executing_task_id
            for tk in r.agent.node.db.tasks:
                if tk.stage == Stage.LIVE:
                    tasks[tk.id] = (tk.id, tk.kind, tk.x, tk.y)
        for tk in self.mc.db.tasks:
            if tk.stage == Stage.LIVE:
                tasks.setdefault(tk.id, (tk.id, tk.kind, tk.x, tk.y))
        self.coordinator.update(states, sorted(tasks.values()), executing)

    def _apply(self, r: _RobotRuntime, cmd, t: float) -> None:
        h = self.scene.robot(r.name)
        h.controller.set_goal(cmd.vx, cmd.vy, cmd.wz)
        r.cmd_speed = math.hypot(cmd.vx, cmd.vy)
        r.charging = cmd.charging
        arm = getattr(h.controller, "arm", None)
        if arm is not None and cmd.arm is not None and cmd.arm != r.arm_cmd:
            pose, point = cmd.arm.pose, cmd.arm.point
            gp = None
            if point is not None:
                gp = self._surface_point(point[0], point[1])
            arm.move_named(pose, gp)
            r.arm_cmd = cmd.arm
        for req in cmd.requests:
            if isinstance(req, ImageRequest):
                r.results[req.id] = ImageResult(req.id, self._capture(h, req.target))
            elif req.instrument == "xrf_rock":
                r.results[req.id] = RockComposition(req.id, self.instruments.xrf_rock(req.target[:2]))
            elif req.instrument == "xrf_ground":
                r.results[req.id] = GroundSample(req.id, float(self.instruments.xrf_ground(req.target[:2])))

    def _surface_point(self, x: float, y: float) -> tuple[float, float, float]:
        """The surface under (x, y): a rock's top if one is there, else the ground."""
        z = self.world.ground_height(x, y)
        i = self.instruments.nearest_rock((x, y), within=0.0)
        if i is not None:
            rock = self.world.rocks[i]
            dx, dy = x - rock.center[0], y - rock.center[1]
            rr2 = rock.radius**2 - dx * dx - dy * dy
            if rr2 > 0:
                z = max(z, rock.center[2] + math.sqrt(rr2))
        return (x, y, z)

    def _capture(self, h, target) -> bytes:
        if self.camera is None:
            self.camera = ContextCamera(self.scene.model)
            if not self.camera.available:
                self.events.append((self.runner.time, "camera", f"no context images: {self.camera.reason}"))
        d = self.scene.data
        cam = h.capabilities.camera
        eye, _ = pose_from_mount(d.xpos[h.base_body], d.xmat[h.base_body].reshape(3, 3), cam.pos)
        tz = self.world.ground_height(target[0], target[1]) + 0.2
        img = self.camera.capture(d, eye, np.array([target[0], target[1], tz]))
        return encode_image(img) if img is not None else b""

    def _network(self, t: float) -> None:
        d = self.scene.data
        for r in self.rt:
            h = self.scene.robot(r.name)
            self.net.set_position(r.name, (float(d.xpos[h.base_body, 0]), float(d.xpos[h.base_body, 1])))
        for intruder in self.intruders:
            intruder.tick(t)
        self.net.advance(t)
        if self.checker.dead_claims:
            # Only the dead robots' claimed tasks, not whole replicas, ten times a second.
            want = list(self.checker.dead_claims)
            self.checker.record_dead_claims(t, {rid: [tk for tid in want if (tk := db.get(tid))]
                                                for rid, db in self._replica_dbs().items()})

    def _bookkeep(self, t: float) -> None:
        d, m = self.scene.data, self.scene.model
        dt = 0.1
        for r in self.rt:
            h = self.scene.robot(r.name)
            xy = d.xpos[h.base_body, :2].copy()
            if r.last_xy is not None:
                r.distance += float(np.linalg.norm(xy - r.last_xy))
            r.last_xy = xy
            fallen = bool(h.controller.fallen)
            if fallen and not r.was_fallen:
                r.falls += 1
                self.events.append((t, "fall", f"{r.name} fell at ({xy[0]:.1f}, {xy[1]:.1f})"))
            r.was_fallen = fallen
            if not r.alive:
                continue
            v = h.body_velocity(d)
            speed = float(math.hypot(v[0], v[1]))
            fr = m.actuator_forcerange[r.actuators]
            lim = np.maximum(np.abs(fr).max(axis=1), 1e-6)
            effort = float(np.mean(np.abs(d.actuator_force[r.actuators]) / lim))
            r.health.update(dt, r.cmd_speed, speed, effort, fallen)
            near_base = math.dist(xy, self.base) < 2.5
            if r.charging and near_base:
                r.battery.recharge(dt)
            else:
                r.battery.drain(dt, speed, effort)
            r.battery_min = min(r.battery_min, r.battery.charge)

    def _mission_control(self, t: float) -> None:
        self.faults.tick(t)
        self.mc.tick(t, RobotState(self.base[0], self.base[1]))
        for src, channel, payload in self.mc.app_inbox:
            try:
                if channel == IMAGE_CHANNEL:
                    n = int.from_bytes(payload[:2], "big")
                    head = json.loads(payload[2: 2 + n])
                    cand = Candidate(str(head["task"]), (float(head["x"]), float(head["y"])),
                                     float(head.get("size", 0.0)), src, len(payload) - 2 - n)
                    if self.desk.submit(t, cand):
                        self.events.append((t, "operator", f"mc received a context image of {cand.task_id} from {src}"))
                elif channel == RESULT_CHANNEL:
                    self.mc_results.append(json.loads(payload))
            except (ValueError, KeyError, TypeError) as exc:
                self.mc.decode_errors["app"] += 1
                self.events.append((t, "reject", f"mc rejected a {channel} payload from {src}: {exc}"))
        self.mc.app_inbox.clear()
        for dec in self.desk.poll(t):
            verdict = "analyse" if dec.analyse else "skip"
            self.events.append((t, "operator", f"operator {dec.operator} on {dec.candidate.task_id}: {verdict} "
                                f"(truth: {'science rock' if dec.truth else 'not of interest'})"))
            if dec.analyse:
                c = dec.candidate
                self.mc.create_task("rock_analysis", c.position, {"size": c.size, "candidate": c.task_id},
                                    self.scn.task_times.xrf_measure_s)

    def _explorer_overlap(self) -> float | None:
        """Share of the arena the explorers observed that more than one of them observed.

        The paper credits look-ahead and communicated utilities for robots exploring separate
        areas; this is the figure that shows whether they do (0: no cell seen twice).
        """
        seen = [r.agent.own.observed & self.arena_mask for r in self.rt if r.agent.config.explorer]
        if len(seen) < 2:
            return None
        count = np.sum(seen, axis=0)
        union = int((count >= 1).sum())
        return round(float((count >= 2).sum()) / union, 4) if union else None

    def _replica_dbs(self) -> dict:
        """Every live replica: the robots' and mission control's."""
        dbs = {r.name: r.agent.node.db for r in self.rt if r.alive}
        dbs[MC] = self.mc.db
        return dbs

    def _replicas(self) -> dict[str, list]:
        return {rid: list(db.tasks) for rid, db in self._replica_dbs().items()}

    def _metrics(self, t: float) -> None:
        masks = []
        for i, r in enumerate(self.rt):
            obs = r.agent.own.observed
            masks.append(obs)
            new = obs & (self.first_seen < 0)
            self.first_seen[new] = i
        cov = coverage_fraction(masks, self.arena, self.spec)
        self.coverage_curve.append((round(t, 2), round(float(cov), 5)))
        if self.overlap_at_t99 is None and cov >= 0.99:
            self.overlap_at_t99 = self._explorer_overlap()
        self._metrics_bookkeeping()
        self.checker.record_snapshot(t, self._replicas())
        for t_end in self.faults.link_heal_times + [e for _, e in self.blackouts]:
            if t_end <= t and t_end not in self._heals_seen:
                self._heals_seen.add(t_end)
                self.checker.record_heal(t_end)
        if self.stop_at is not None and cov >= self.stop_at:
            self.runner.stop()

    # ------------------------------------------------------------------ recording

    def _record_fast(self, t: float) -> None:
        rec = self.rec
        d = self.scene.data
        rec.record_poses(t, d)
        for r in self.rt:
            h = self.scene.robot(r.name)
            rec.trail(r.name, d.xpos[h.base_body].copy())
            rec.scalar(f"metrics/battery/{r.name}", t, r.battery.charge)
            rec.scalar(f"metrics/health/{r.name}", t, r.health.health)

    def _record_slow(self, t: float) -> None:
        rec = self.rec
        rec.scalar("metrics/coverage", t, self.coverage_curve[-1][1])
        tasks = list(self.mc.db.tasks)
        seen = {tk.id for tk in tasks}
        for r in self.rt:
            for tk in r.agent.node.db.tasks:
                if tk.id not in seen:
                    tasks.append(tk)
                    seen.add(tk.id)
        if tasks:
            xy = np.array([[tk.x, tk.y] for tk in tasks])
            z = np.asarray(self.world.terrain.height_at(xy[:, 0], xy[:, 1])) + 0.3
            colors = []
            radii = []
            for tk in tasks:
                c = KIND_COLORS.get(tk.kind, (200, 200, 200))
                if tk.stage != Stage.LIVE:
                    c = tuple(int(0.35 * v + 0.65 * 90) for v in c)  # done / closed: greyed
                colors.append(c)
                radii.append(0.12 if tk.stage != Stage.LIVE else (0.25 if tk.owner else 0.18))
            rec.points("world/tasks", t, np.column_stack([xy, z]), colors=colors, radii=radii,
                       labels=[f"{tk.kind} {tk.id} {tk.status}" + (f" ({tk.owner})" if tk.owner else "") for tk in tasks])
        for r in self.rt:
            path = r.agent.follower.path
            if path is not None and len(path) >= 2:
                zp = np.asarray(self.world.terrain.height_at(path[:, 0], path[:, 1])) + 0.15
                rec.lines(f"world/paths/{r.name}", t, [np.column_stack([path, zp])], color=robot_color(r.name))
            scan = self._last_scan.get(r.name)
            if scan is not None:
                pts = scan.points[::6]
                rec.points(f"world/lidar/{r.name}", t, pts, colors=robot_color(r.name), radii=0.02)
            # Utility and selection optimality of each planned step (paper Alg. 1, Fig. 3).
            for k, (_tid, u, o) in enumerate(r.agent.last_log[:3]):
                if math.isfinite(u):
                    rec.scalar(f"utility/{r.name}/step{k}/utility", t, u)
                if math.isfinite(o):
                    rec.scalar(f"utility/{r.name}/step{k}/selection_optimality", t, o)
        if int(t) % 30 < 5:
            merged = self.rt[0].agent.share.merged.observed.astype(float)
            union = np.zeros(self.spec.shape, bool)
            for r in self.rt:
                union |= r.agent.own.observed
            rec.grid("maps/coverage", t, np.where(self.arena_mask, 0.3 + 0.7 * union, 0.0) * (merged >= 0),
                     self.spec.resolution, self.spec.origin)
            husky = next((r for r in self.rt if r.agent.config.arm), None)
            if husky is not None and husky.agent.deposit.samples:
                gx, gy = self.spec.centers()
                xy = np.column_stack([gx.ravel(), gy.ravel()])
                est = husky.agent.deposit.outline(xy).reshape(self.spec.shape)
                rec.grid("maps/titanium", t, est.astype(float), self.spec.resolution, self.spec.origin,
                         colormap="inferno")
        for et, kind, text in self.events[self._events_logged:]:
            level = "WARN" if kind in ("fault", "fall", "reject", "give_up", "camera") else "INFO"
            rec.text(et, text, level=level)
        self._events_logged = len(self.events)

    # ------------------------------------------------------------------ run

    def run(self) -> dict:
        """Run the mission to its end (or to the coverage stop) and return the summary."""
        if self.rec is not None:
            self.rec.log_world(self.world)
            self.rec.log_robot_geometry(self.scene)
        wall0 = time.perf_counter()
        last = [wall0]

        def progress(t: float) -> None:
            if not self.opt.progress or int(t) % 10:
                return
            now = time.perf_counter()
            cov = self.coverage_curve[-1][1]
            rtf = t / max(now - wall0, 1e-9)
            print(f"\r  sim {t:7.0f}/{self.duration:.0f} s  coverage {100 * cov:5.1f} %  RTF {rtf:5.1f}",
                  end="", file=sys.stderr, flush=True)
            last[0] = now

        try:
            wall = self.runner.run(self.duration, progress)
        except PhysicsDiverged as exc:
            # The run ends where physics blew up; what happened until then is reported,
            # and the summary says why it stopped (the CLI exits non-zero).
            wall = time.perf_counter() - wall0
            self.diverged = {"t_s": round(exc.time, 2), "robot": exc.robot, "dof": exc.dof, "what": exc.what}
            self.events.append((exc.time, "fault", str(exc)))
            log.error("%s", exc)
        finally:
            if self.camera is not None:
                self.camera.close()
        if self.opt.progress:
            print(file=sys.stderr)
        t_end = self.runner.time
        self._metrics(t_end)
        self.quiesce_s = self._quiesce(t_end)
        summary = self.summary(t_end, wall)
        if self.rec is not None:
            self._record_slow(t_end)
            self.rec.close(t_end)
        return summary

    def _quiesce(self, t_end: float, max_s: float = 120.0, step: float = 0.5) -> float | None:
        """The final heal, then anti-entropy until every live replica is equal.

        Jepsen-style: at the end every link comes up (blackouts, partitions and storms end),
        the robots stop planning and moving, and their nodes keep syncing (as relays). The
        checker reads the replicas each step; the time until they are all equal is the
        convergence time reported. Robots stand still, so no physics is stepped.
        """
        import dataclasses

        self.net.robot_link = dataclasses.replace(self.net.robot_link, blackouts=(), loss=0.0)
        self.net.mc_link = dataclasses.replace(self.net.mc_link, blackouts=(), loss=0.0)
        self.net.refresh_links()
        self.net.link_filter = None
        self.checker.record_heal(t_end)
        for r in self.rt:
            r.agent.stop_planning()
        self._metrics_bookkeeping()
        t = t_end
        while t < t_end + max_s:
            t += step
            for r in self.rt:
                if r.alive:
                    x, y = r.last_xy if r.last_xy is not None else (0.0, 0.0)
                    r.agent.relay(t, float(x), float(y))
            self.mc.tick(t, RobotState(self.base[0], self.base[1]))
            self.net.advance(t)
            self.checker.record_snapshot(t, self._replicas())
            if self.checker.converged_at is not None:
                return round(t - t_end, 2)
        return None

    def _metrics_bookkeeping(self) -> None:
        """Hand the agents' latest creations, executions and completions to the checker."""
        for r in self.rt:
            # Creations come from each writer's own log (its planner creates recharge tasks
            # too), never from what a replica holds: a forged task must show as unexpected.
            log = r.agent.node.db.created_log
            for tid in log[r.created_seen:]:
                self.checker.record_created(tid, r.name)
            r.created_seen = len(log)
            for tid, t0, t1 in r.agent.executions:
                self.checker.record_execution(r.name, tid, t0, t1)
            r.agent.executions.clear()
            for _t, tid, _kind in r.agent.completed[r.done_seen:]:
                self.checker.record_completion(tid, r.name)
            r.done_seen = len(r.agent.completed)
        for tid in self.mc.db.created_log[self._mc_created_seen:]:
            self.checker.record_created(tid, MC)
        self._mc_created_seen = len(self.mc.db.created_log)

    def summary(self, t_end: float, wall: float) -> dict:
        """The run's figures (see the README for the keys)."""
        scn = self.scn
        curve = self.coverage_curve
        area = polygon_area(self.arena)
        explorers = [r for r in self.rt if r.agent.config.explorer]
        bound = sweep_bound_s(area, [scn.mapping.range_m] * len(explorers),
                              [self.scene.robot(r.name).capabilities.top_speed for r in explorers])
        arena_cells = max(int(self.arena_mask.sum()), 1)
        robots = {}
        for i, r in enumerate(self.rt):
            done = Counter(kind for _t, _id, kind in r.agent.completed)
            robots[r.name] = {
                "kind": r.kind,
                "distance_m": round(r.distance, 2),
                "area_share": round(float(((self.first_seen == i) & self.arena_mask).sum()) / arena_cells, 4),
                "tasks_done": dict(done),
                "battery_min": round(r.battery_min, 4),
                "battery_end": round(r.battery.charge, 4),
                "health_end": round(r.health.health, 3),
                "falls": r.falls,
                "alive": r.alive,
                "map_bytes_sent": r.agent.map_bytes_sent,
            }
        # Task figures from the union of what the replicas hold (all ids, newest state).
        union = {}
        for rep in self._replicas().values():
            for tk in rep:
                cur = union.get(tk.id)
                if cur is None or tk.version > cur.version:
                    union[tk.id] = tk
        by = Counter(tk.kind for tk in union.values())
        done = Counter(tk.kind for tk in union.values() if tk.stage == Stage.DONE)
        open_ = Counter(tk.kind for tk in union.values() if tk.stage == Stage.LIVE)
        closed = Counter(tk.kind for tk in union.values() if tk.stage == Stage.CANCELLED)
        reliability = self.checker.report(t_end)
        bad_ids = {i.node_id for i in self.intruders}
        reliability["final_heal_s"] = round(t_end, 2)
        reliability["converged_after_final_heal_s"] = getattr(self, "quiesce_s", None)
        reliability["intruder_sent"] = sum(sum(i.sent.values()) for i in self.intruders)
        reliability["intruder_accepted"] = sum(
            1 for tk in union.values() if tk.creator in bad_ids or tk.owner in bad_ids)
        husky = next((r for r in self.rt if r.agent.config.arm), None)
        science = self._science(husky)
        stats = self.net.stats()
        rejected = sum(sum(r.agent.node.decode_errors.values()) for r in self.rt) + sum(
            self.mc.decode_errors.values())
        blackout_s = sum(max(0.0, min(e, t_end) - s) for s, e in self.blackouts if s < t_end)
        return {
            "mission": scn.name,
            "seed": scn.seed,
            "planner": self.planner,
            "depth": scn.planner.depth,
            "sim_s": round(t_end, 2),
            "wall_s": round(wall, 2),
            "real_time_factor": round(t_end / wall, 2) if wall > 0 else None,
            "coverage": {
                "area_m2": round(area, 1),
                "final": curve[-1][1],
                "curve": curve,
                "t90_s": time_to_fraction(curve, 0.90),
                "t95_s": time_to_fraction(curve, 0.95),
                "t99_s": time_to_fraction(curve, 0.99),
                "sweep_bound_s": round(bound, 1),
                "t99_over_sweep_bound": (round(time_to_fraction(curve, 0.99) / bound, 2)
                                         if time_to_fraction(curve, 0.99) else None),
                "mapping_range_m": scn.mapping.range_m,
                # At 99 % coverage (at the end if never reached): seen by ≥ 2 explorers.
                "explorer_overlap": (self.overlap_at_t99 if self.overlap_at_t99 is not None
                                     else self._explorer_overlap()),
            },
            "robots": robots,
            "tasks": {
                "created": dict(by),
                "done": dict(done),
                "open": dict(open_),
                "closed_pointless": dict(closed),
                "duplicated_work_s": reliability["duplicated_work_s"],
                "lost": reliability["lost"],
            },
            "science": science,
            "comms": {
                "messages": stats.get("sent", 0),
                "delivered": stats.get("delivered", 0),
                "bytes": stats.get("bytes_sent", 0),
                "dropped": stats.get("lost", 0) + stats.get("unavailable", 0) + stats.get("overflow", 0),
                "duplicated": stats.get("duplicated", 0),
                "blackout_s": round(blackout_s, 1),
                "rejected_messages": rejected,
            },
            "reliability": reliability,
            "faults": self.faults.history,
            # Every part of the loop named, also those that did not run (recording off).
            "timing": {**dict.fromkeys(("physics", "control", "sensing", "mapping", "planning",
                                        "recording"), 0.0), **self.runner.timers.fractions()},
            "events": len(self.events),
            # Scans of still sensors with nobody in range are skipped (STILL_MOVE_M).
            "sensing": {"scans": self.scans_taken, "scans_skipped_still": self.scans_skipped},
            # Set when the run stopped because the physics state blew up (else None).
            "physics_diverged": self.diverged,
        }

    def _science(self, husky: _RobotRuntime | None) -> dict:
        ground = husky.agent.ground_samples if husky else []
        t35 = 35 * 60.0
        grid_ids = {tk.id for tk in self.mc.db.tasks if tk.kind == "ground_analysis" and tk.params.get("grid")}
        grid_done_35 = 0
        if husky:
            for t, tid, kind in husky.agent.completed:
                if kind == "ground_analysis" and tid in grid_ids and t <= t35:
                    grid_done_35 += 1
        deposit_iou = None
        field = self.world.fields.get("TiO2")
        if field is not None and husky is not None:
            gx, gy = self.spec.centers()
            xy = np.column_stack([gx.ravel(), gy.ravel()])
            inside = self.arena_mask.ravel()
            truth = np.asarray(field.value_at(xy[:, 0], xy[:, 1])) >= self.scn.science.titanium_threshold
            est = husky.agent.deposit.outline(xy)
            deposit_iou = round(iou(est[inside], truth[inside]), 3) if truth[inside].any() else None
        rock_tasks = [tk for tk in self.mc.db.tasks if tk.kind == "rock_candidate"]
        found = {tk.id for r in self.rt for tk in r.agent.node.db.tasks if tk.kind == "rock_candidate"}
        confirmed = [dd for dd in self.desk.decisions if dd.analyse]
        analysed = husky.agent.analysed_rocks if husky else []
        true_found = sum(1 for dd in self.desk.decisions if dd.truth)
        return {
            "ground_samples": len(ground),
            "ground_grid_points": len(self.grid_points),
            "ground_grid_fraction_at_35min": round(grid_done_35 / len(self.grid_points), 3) if len(self.grid_points) else None,
            "titanium_positive_samples": husky.agent.deposit.positives if husky else 0,
            "deposit_iou": deposit_iou,
            "rocks_found": len(found) or len(rock_tasks),
            "rocks_reviewed": len(self.desk.decisions),
            "rocks_confirmed": len(confirmed),
            "rocks_truly_science": true_found,
            "rocks_analysed": len(analysed),
            "science_rocks_in_world": sum(1 for rk in self.world.rocks if rk.science),
        }


def run_scenario(scenario: Scenario, options: RunOptions) -> dict:
    """Run a scenario; write ``summary.json`` (and the recording) into ``options.out_dir``.

    Files are written under temporary names and renamed at the end, so an interrupted or
    failed run leaves nothing that looks like a good one.
    """
    mission = Mission(scenario, options)
    summary = mission.run()
    if options.out_dir is not None:
        out = Path(options.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / "summary.json.partial"
        tmp.write_text(json.dumps(summary, indent=1))
        tmp.replace(out / "summary.json")
        if mission.rec is not None:
            (out / "recording.rrd.partial").replace(out / "recording.rrd")
    return summary
