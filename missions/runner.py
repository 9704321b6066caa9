"""The mission runner: wires a scenario's parts into one run on sim time.

:class:`Mission` builds (through :mod:`missions.build`, the only place scenario fields
become runtime configs) the world and the scene, one :class:`~missions.robot_sim.RobotSim`
(the simulator's side of the robot) and one :class:`~autonomy.agent.RobotAgent` (its
autonomy) per robot, mission control with its task sources (:mod:`missions.control`), the
simulated network, faults, the invariant checker, the evaluation terms
(:mod:`missions.evaluation`) and the recording panels (:mod:`missions.recording`) — then
registers periodic jobs on the sim-time :class:`~sim.runner.Runner`, as ``sim/drive.py``
does for one robot:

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
recording  0.5 s   fast panels; every 5 s the slow ones
========== ======= =========================================================

The mission talks to each agent only through the port (:mod:`autonomy.messages`):
observations in, commands out, reports on request. Every draw of randomness comes from one
named stream of the scenario seed.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autonomy.agent import RobotAgent, empty_map
from autonomy.baselines import OracleCoordinator, planner_info
from autonomy.ground_classifier import GroundClassifier
from autonomy.messages import Command, ReportRequest
from autonomy.network import MC, SimNetwork
from autonomy.planner import EstState
from autonomy.seeding import stream
from autonomy.tasks import Stage
from missions import build
from missions.control import MissionControl, make_mc_source, mc_source_names
from missions.effort import EffortTracker
from missions.evaluation import CoverageTracker, RunRecord, evaluate, unseeable_cells
from missions.invariants import InvariantChecker
from missions.ledger import AgentLedger
from missions.operators import OperatorActions, OperatorDesk
from missions.recording import RecordingContext, panels
from missions.robot_sim import (  # noqa: F401  (re-exported: tests and docs name them here)
    NEAR_FIELD,
    STILL_MAX_AGE_S,
    STILL_MOVE_M,
    STILL_TURN,
    RobotSim,
    SensingCounts,
    SharedCamera,
)
from missions.scenario import Scenario, ScenarioError, SwapSpec, caution_params, check_swap_time
from robots.quadruped.caution import Caution
from robots.registry import capabilities as robot_capabilities
from sim.faults import FaultInjector
from sim.instruments import Instruments
from sim.recorder import Recorder, mission_blueprint
from sim.runner import PhysicsDiverged, Runner
from sim.scene import Placement, Scene, build_scene

# Re-exported for callers of the earlier single-module runner.
build_world = build.build_world
blackout_windows = build.blackout_windows

log = logging.getLogger(__name__)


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
        transport: Where the robots' autonomy runs: ``inprocess``, or ``zenoh`` (one
            process per robot, :mod:`missions.remote`).
        spawn: Also stream the recording to a spawned Rerun viewer while it runs.
        serve_web: Also serve it live to Rerun's web viewer (for a headless machine).
        connect: Also stream it live to the Rerun viewer or server at this gRPC address.
    """

    planner: str | None = None
    duration_s: float | None = None
    stop_at_coverage: float | None = None
    record: bool = True
    out_dir: Path | None = None
    progress: bool = False
    explore_only: bool = False
    transport: str = "inprocess"
    spawn: bool = False
    serve_web: bool = False
    connect: str | None = None


@dataclass
class _Robot:
    """One robot of the run: its sim side, its autonomy, what its reports said."""

    name: str
    sim: RobotSim
    agent: RobotAgent
    ledger: AgentLedger

    @property
    def alive(self) -> bool:
        # A remote agent whose process is gone is a silent robot until it rejoins.
        return self.sim.alive and getattr(self.agent, "answering", True)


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
        if not math.isfinite(self.duration):
            raise ScenarioError(f"duration: expected a finite number of seconds, got {self.duration}")
        self.stop_at = opt.stop_at_coverage if opt.stop_at_coverage is not None else scn.stop_at_coverage
        self.world = world = build.build_world(scn)
        self.arena = np.asarray(scn.arena, float) if scn.arena else world.arena_polygon()
        self.base = tuple(scn.base) if scn.base else world.base
        self._check_geometry()
        self.scene: Scene = build_scene(
            world, [Placement(r.name, r.kind, r.start.x, r.start.y, r.start.yaw) for r in scn.team],
            gravity=scn.world.gravity_mps2,
        )
        self.runner = Runner(self.scene)
        self.events: list[tuple[float, str, str]] = []
        self.spec = build.map_spec(world, scn.mapping.cell_m)
        caps = [robot_capabilities(r.kind) for r in scn.team]
        lidar_m = max(c.stand_height + c.lidar.pos[2] for c in caps)  # the team's highest lidar
        self.coverage = CoverageTracker(self.spec, self.arena,
                                        unseeable_cells(world, self.spec, lidar_m))
        self.science = build.science_config(scn, self.arena)
        self._build_network()
        self.instruments = Instruments(world, stream(scn.seed, "instruments"), scn.science.xrf_noise)
        self.camera = SharedCamera(self.scene, lambda text: self._log(self.runner.time, "camera", text))
        self.sensing = SensingCounts()
        self._build_robots()
        # Where each robot's time goes (read-only: fed what the loop already has).
        # "Near top speed" is near the speed the autonomy allows itself (the kind's top
        # speed less its margin): against the kind's own top, Spot at its commanded maximum
        # (0.85 of it) counted as "slowed".
        self.effort = EffortTracker({r.name: r.sim.caps.speed_margin * r.sim.caps.top_speed
                                     for r in self.robots})
        self._build_mission_control()
        self._build_intruders()
        self.checker = InvariantChecker(set(self.keys_ids), workers={r.name for r in scn.team})
        self.faults = FaultInjector(scn.faults, self.net, stream(scn.seed, "faults"), {
            "kill": self._kill, "damage": self._damage, "battery": self._battery_fault,
            "lidar": self._lidar_fault, "reboot": self._reboot, "log": self._log_fault,
        })
        self._heals_seen: set[float] = set()
        self._mc_created_seen = 0
        self._obs: dict = {}
        self.diverged: dict | None = None
        #: Indoor missions: each live robot's unacknowledged outbox messages at the end.
        self.outbox_left: dict[str, list[int]] | None = None
        self.quiesce_s: float | None = None
        self.rec: Recorder | None = None
        self.recording: RecordingContext | None = None
        if opt.record and opt.out_dir is not None:
            self.rec = Recorder(
                Path(opt.out_dir) / "recording.rrd.partial",
                recording_id=f"{scn.name}-{self.planner}-seed{scn.seed}",
                blueprint=mission_blueprint([r.name for r in self.robots]),
                spawn=opt.spawn, serve_web=opt.serve_web, connect=opt.connect,
            )
            if self.rec.live_url:
                log.warning("recording live at %s", self.rec.live_url)
            self.recording = RecordingContext(
                self.rec, self.scene, world, [r.sim for r in self.robots], self.ledgers,
                self.coverage, self.mc, self.science, self.events,
                pull=lambda req: {r.name: self._pull(r, req) for r in self.robots},
                end_s=self.duration,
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
        if planner_info(self.planner).centralized:
            # The centralized reference has perfect, instant communication.
            robot_link = mc_link = build.PERFECT_LINK
            self.blackouts: list[tuple[float, float]] = []
        else:
            self.blackouts = build.blackout_windows(scn, self.duration)
            robot_link = build.link_params(scn.comms.robots, self.blackouts)
            mc_link = build.link_params(scn.comms.mission_control, self.blackouts)
        self.radio, self.radiation = build.indoor_parts(self.world)
        if self.radio is not None and not planner_info(self.planner).centralized:
            # Walls stop the radio: the network's dead-zone hook and fading loss.
            robot_link.available, robot_link.loss_at = self.radio.robot_link_up, self.radio.fade_loss
            mc_link.available, mc_link.loss_at = self.radio.mc_link_up, self.radio.fade_loss
        self.net = SimNetwork(stream(scn.seed, "network"), robot_link, mc_link, self.base)
        self.keys_ids = [r.name for r in scn.team] + [MC]
        self.keyring = build.keyring(scn, self.keys_ids)

    def _build_robots(self) -> None:
        scn = self.scn
        self.coordinator = OracleCoordinator({}) if planner_info(self.planner).centralized else None
        self.robots: list[_Robot] = []
        self.ledgers: dict[str, AgentLedger] = {}
        self.configs = {}
        make_agent = self._agent_factory()
        for entry, handle in zip(scn.team, self.scene.robots, strict=True):
            acfg = build.agent_config(scn, entry, handle.capabilities, planner=self.planner,
                                      world=self.world, arena=self.arena, base=self.base,
                                      explore_only=self.opt.explore_only)
            self.configs[entry.name] = acfg
            transport = self.net.add_node(entry.name, (entry.start.x, entry.start.y))
            agent = make_agent(entry.name, acfg, transport)
            # A world with ground types: each robot classifies what it scans (its own stream).
            classifier = None if self.world.ground is None else GroundClassifier(
                stream(scn.seed, "ground_classifier", entry.name), entry.ground_confusion)
            sim = RobotSim(entry.name, entry.kind, self.scene, self.world,
                           build.lidar_pattern(entry.lidar), entry.battery_start,
                           stream(scn.seed, "lidar", entry.name), self.instruments, self.camera,
                           scn.mapping.range_m, self.base, self.sensing, classifier,
                           stream(scn.seed, "tracker", entry.name))
            if self.radio is not None:
                sim.radio_probe = lambda p, b=self.base: self.radio.mc_quality(p, b)
            if self.radiation is not None:
                from sim.radiation import Dosimeter

                sim.dosimeter = Dosimeter(self.radiation, stream(scn.seed, "dosimeter", entry.name),
                                          acfg.radiation.sensitivity if acfg.radiation else 3.0)
            ledger = self.ledgers[entry.name] = AgentLedger(entry.name, explorer=acfg.explorer)
            self.robots.append(_Robot(entry.name, sim, agent, ledger))
            if entry.caution:
                self._set_caution(self.robots[-1], True)

    def _agent_factory(self):
        """``(name, config, transport) -> agent``: a RobotAgent here, or the proxy of one in
        its own process (``RunOptions.transport == "zenoh"``, :mod:`missions.remote`)."""
        self.fleet = None
        if self.opt.transport == "zenoh":
            from missions.remote import Fleet

            self.fleet = Fleet(self)
            return self.fleet.agent
        if self.opt.transport != "inprocess":
            raise ScenarioError(f"transport: expected inprocess or zenoh, got {self.opt.transport!r}")
        return lambda _name, acfg, tr: RobotAgent(acfg, tr, self.keyring, set(self.keys_ids),
                                                  self.coordinator)

    def _build_mission_control(self) -> None:
        scn = self.scn
        tr = self.net.add_node(MC, self.base)
        desk = OperatorDesk(scn.operators.count, scn.operators.review_time_s, scn.operators.error_rate,
                            self.instruments.is_science_rock, stream(scn.seed, "operators"))
        wanted = not self.opt.explore_only and any(
            "ground_analysis" in c.type_values for c in self.configs.values())
        names = [s for s in scn.mission.task_sources if s in mc_source_names()]
        self.mc = MissionControl(
            tr, self.base, [r.name for r in scn.team], self.keyring, set(self.keys_ids), desk,
            self.arena, scn.science.ground_grid_m, scn.task_times.ground_analysis_s,
            scn.task_times.xrf_measure_s, [make_mc_source(n) for n in names],
            ground_grid_wanted=wanted, log=self._log,
            team_map=empty_map(next(iter(self.configs.values()))) if (up := scn.comms.map_uplink) else None,
            map_digest_period_s=up.digest_period_s if up else 60.0,
            world=self.world,
            team_kinds={r.name: r.kind for r in scn.team},
            actions=OperatorActions(scn.operators.actions) if scn.operators.actions else None,
        )
        if self.mc.actions is not None:
            self.mc.actions.resolve = self._fixture_task
        self.desk = desk

    def _fixture_task(self, name: str) -> str | None:
        """The task of the fixture ``name`` (``panel/valve/v``), for operator actions."""
        from missions.indoor_control import FixtureDesk, source_of

        desk = source_of(self.mc, FixtureDesk)
        return desk.tasks.get(name) if desk is not None else None

    def _build_intruders(self) -> None:
        from missions.tools.intruder import Intruder

        self.intruders = []
        for i in range(self.scn.security.intruders):
            nid = f"intruder{i}"
            tr = self.net.add_node(nid, self.base)
            self.intruders.append(Intruder(nid, tr, stream(self.scn.seed, nid), rate_hz=2.0,
                                           team=[r.name for r in self.scn.team] + [MC]))

    def _log(self, t: float, kind: str, text: str) -> None:
        self.events.append((t, kind, text))

    # ------------------------------------------------------------------ the port

    def _pull(self, r: _Robot, request: ReportRequest | None = None):
        """Ask one agent for a report and fold it into its ledger."""
        return r.ledger.fold(r.agent.report(request))

    def _pull_all(self, request: ReportRequest, alive_only: bool = True) -> None:
        for r in self.robots:
            if r.alive or not alive_only:
                self._pull(r, request)

    def _replicas(self, pull: bool = True) -> dict[str, list]:
        """Every live replica and mission control's (from fresh reports unless the caller
        has just pulled them)."""
        if pull:
            self._pull_all(ReportRequest(tasks=True))
        reps = {r.name: list(r.ledger.tasks) for r in self.robots if r.alive}
        reps[MC] = list(self.mc.db.tasks)
        return reps

    def log_event(self, t: float, kind: str, text: str) -> None:
        """A line in the mission log (for the parts around the mission, e.g. remote agents)."""
        self._log(t, kind, text)

    def autonomy_lost(self, name: str) -> None:
        """A robot's autonomy fell silent (its process is gone): its claims must move on, as
        for a killed robot, but the body stands where it is and its replica is gone."""
        t = self.runner.time
        robot = self._robot(name)
        robot.sim.apply(Command())  # the body stands still
        # Its claims as the team knows them (fresh replicas of the others) and as its last
        # report said; the checker then times their takeover, as for a killed robot.
        live = {k: v for k, v in self._replicas().items() if k != name}
        own = {tk.id: tk for tk in robot.ledger.tasks}
        for tasks in live.values():
            for tk in tasks:
                if tk.stage == Stage.LIVE and tk.owner == name:
                    own.setdefault(tk.id, tk)
        self.checker.record_death(t, name, list(own.values()), live=live)
        self.checker.forget(name, wiped=True)

    # ------------------------------------------------------------------ faults

    def _robot(self, name: str | None) -> _Robot:
        for r in self.robots:
            if r.name == name:
                return r
        raise ScenarioError(f"faults: no robot {name!r} in the team")

    def _kill(self, name: str) -> None:
        r = self._robot(name)
        r.sim.kill()
        r.agent.die()
        self.net.down.add(name)
        own = list(self._pull(r, ReportRequest(tasks=True)).tasks or ())
        self.checker.record_death(self.runner.time, name, own,
                                  live={k: v for k, v in self._replicas().items() if k != name})
        self.checker.forget(name)

    def _damage(self, name: str, severity: float) -> None:
        ids = self._robot(name).sim.damage(severity)
        self._log_fault(f"{name}: {len(ids)} actuators weakened by {severity:.0%}")

    def _battery_fault(self, name: str, fraction: float) -> None:
        self._robot(name).sim.battery.drop(fraction)

    def _lidar_fault(self, name: str, mode: str | None) -> None:
        self._robot(name).sim.set_lidar_mode(mode)

    def _reboot(self, name: str, wipe: bool) -> None:
        self.checker.forget(name, wiped=wipe)
        self._robot(name).agent.reboot(wipe)

    def _log_fault(self, text: str) -> None:
        self._log(self.runner.time, "fault", text)

    # ------------------------------------------------------------------ jobs

    def _register_jobs(self) -> None:
        run = self.runner
        n = len(self.robots)
        for i, r in enumerate(self.robots):
            period = 1.0 / r.sim.lidar.pattern.rate_hz
            run.every("sensing", period, lambda t, r=r: r.sim.sense(t, self._others(r)),
                      phase=period * i / n)
            if r.sim.near is not None:
                near = 1.0 / r.sim.near.pattern.rate_hz
                run.every("sensing", near, lambda t, r=r: r.sim.sense_near(t, self._others(r)),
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
        for i, sw in enumerate(self.scn.mission.swaps):
            # One job per swap, due once at its time; a run without swaps has none, and a
            # run with one is the same run until then (the job draws nothing).
            try:
                check_swap_time(i, sw.at_s, self.duration)
            except ValueError as e:
                raise ScenarioError(str(e)) from None
            run.every("planning", self.duration + 1.0, lambda t, sw=sw: self._swap(t, sw),
                      phase=sw.at_s)
        if self.recording is not None:
            names = list(self.scn.mission.recording)
            fast, slow = panels(names, "fast"), panels(names, "slow")
            ctx = self.recording
            # Budget: ~4 KB/s of recording, so a 4 h mission stays near 60 MB.
            run.every("recording", 0.5, lambda t: [p(ctx, t) for p in fast])
            run.every("recording", 5.0, lambda t: [p(ctx, t) for p in slow], phase=1.0)

    def _swap(self, t: float, sw: SwapSpec) -> None:
        """A scheduled swap: the named part of one robot (or every live one) changes now."""
        for r in self.robots:
            if (sw.robot is None or r.name == sw.robot) and r.alive:
                if sw.part == "caution":
                    self._set_caution(r, sw.to == "on", t)
                else:
                    r.agent.swap(sw.part, sw.to, t)
        self._log(t, "swap", f"{sw.robot or 'every robot'}: {sw.part} -> {sw.to}")

    def _set_caution(self, r: _Robot, on: bool, t: float | None = None) -> None:
        """The cautious slowdown of one robot's low-level control on (its kind's ``CAUTION``,
        fresh state) or off; kinds without one are left as they are."""
        params = caution_params(r.sim.kind)
        ctrl = r.sim.handle.controller
        if params is None or not hasattr(ctrl, "caution"):
            return
        was = ctrl.caution is not None
        ctrl.caution = Caution(params) if on else None
        if t is not None:
            self._log(t, "swap", f"{r.name} swapped caution {'on' if was else 'off'} -> "
                      f"{'on' if on else 'off'}")

    def _others(self, r: _Robot) -> list:
        """The other robots, as this one's sensors see them."""
        return [o.sim.sphere() for o in self.robots if o is not r]

    def _map_all(self, t: float) -> None:
        for r in self.robots:
            if r.alive:
                r.agent.perceive(r.sim.observation(t, scans=True))

    def _plan_all(self, t: float) -> None:
        if self.coordinator is not None:
            self._oracle_update()
        # The physics does not step inside this loop: every robot's state, read once, is what
        # each other robot's tracker sees this tick.
        states = [o.sim.state() for o in self.robots]
        for i, r in enumerate(self.robots):
            if not r.alive:
                self.effort.stop(t, r.name, r.sim.distance)
                continue
            r.sim.track(states[:i] + states[i + 1:])
            obs = self._obs[r.name] = r.sim.observation(t, scans=False)
            cmd = r.agent.decide(obs)
            r.sim.apply(cmd)
            self._pull(r)
            events = r.ledger.take_events()
            for ev in events:
                self._log(ev.time, ev.kind, ev.text)
            self.effort.tick(t, r.name, r.sim.distance, cmd, r.ledger.executing, events)

    def _oracle_update(self) -> None:
        """The centralized reference: true states and every live task, assigned at once."""
        states, tasks, executing = {}, {}, {}
        self._pull_all(ReportRequest(tasks=True))
        for r in self.robots:
            obs = self._obs.get(r.name)
            if not r.alive or obs is None:
                continue
            states[r.name] = EstState(obs.x, obs.y, obs.battery, obs.health, obs.now)
            executing[r.name] = r.ledger.executing
            for tk in r.ledger.tasks:
                if tk.stage == Stage.LIVE:
                    tasks[tk.id] = (tk.id, tk.kind, tk.x, tk.y)
        for tk in self.mc.db.tasks:
            if tk.stage == Stage.LIVE:
                tasks.setdefault(tk.id, (tk.id, tk.kind, tk.x, tk.y))
        self.coordinator.update(states, sorted(tasks.values()), executing)

    def _network(self, t: float) -> None:
        for r in self.robots:
            self.net.set_position(r.name, r.sim.position())
        for intruder in self.intruders:
            intruder.tick(t)
        self.net.advance(t)
        if self.checker.dead_claims:
            # Only the dead robots' claimed tasks, not whole replicas, ten times a second.
            want = tuple(self.checker.dead_claims)
            states = {r.name: list(self._pull(r, ReportRequest(task_ids=want)).task_states)
                      for r in self.robots if r.alive}
            states[MC] = [tk for tid in want if (tk := self.mc.db.get(tid))]
            self.checker.record_dead_claims(t, states)

    def _bookkeep(self, t: float) -> None:
        for r in self.robots:
            fell = r.sim.bookkeep(t, 0.1)
            if fell is not None:
                self._log(t, "fall", fell)

    def _mission_control(self, t: float) -> None:
        self.faults.tick(t)
        self.mc.tick(t)

    def _metrics_bookkeeping(self) -> None:
        """Hand the agents' latest creations, executions and completions to the checker."""
        for r in self.robots:
            led = r.ledger
            # Creations come from each writer's own log (its planner creates recharge tasks
            # too), never from what a replica holds: a forged task must show as unexpected.
            for tid in led.pending_created:
                self.checker.record_created(tid, r.name)
            for tid, t0, t1 in led.pending_executions:
                self.checker.record_execution(r.name, tid, t0, t1)
            for t_done, tid, _kind in led.pending_completed:
                self.checker.record_completion(tid, r.name, t_done)
            led.pending_created, led.pending_executions, led.pending_completed = [], [], []
        for tid in self.mc.db.created_log[self._mc_created_seen:]:
            self.checker.record_created(tid, MC)
        self._mc_created_seen = len(self.mc.db.created_log)

    def _metrics(self, t: float) -> None:
        # One report each: every robot's map digest (the dead ones' too: what they saw still
        # counts) and the live ones' replicas for the checker's snapshot below.
        for r in self.robots:
            self._pull(r, ReportRequest(tasks=r.alive, maps=True))
        cov = self.coverage.update(t, [r.ledger.observed for r in self.robots],
                                   [r.ledger.explorer for r in self.robots])
        self._metrics_bookkeeping()
        self.checker.record_snapshot(t, self._replicas(pull=False))
        for t_end in self.faults.link_heal_times + [e for _, e in self.blackouts]:
            if t_end <= t and t_end not in self._heals_seen:
                self._heals_seen.add(t_end)
                self.checker.record_heal(t_end)
        if self.stop_at is not None and cov >= self.stop_at:
            self.runner.stop()

    # ------------------------------------------------------------------ run

    def run(self) -> dict:
        """Run the mission to its end (or to the coverage stop) and return the summary."""
        if self.fleet is None:
            return self._run()
        try:  # the agents' processes end on every way out (errors, Ctrl-C) too
            self.fleet.start()
            summary = self._run()
            summary["transport"] = self.fleet.summary()
            return summary
        finally:
            self.fleet.close()

    def _run(self) -> dict:
        if self.rec is not None:
            self.rec.log_world(self.world)
            self.rec.log_robot_geometry(self.scene)
        wall0 = time.perf_counter()

        def progress(t: float) -> None:
            if not self.opt.progress or int(t) % 10:
                return
            cov = self.coverage.curve[-1][1]
            rtf = t / max(time.perf_counter() - wall0, 1e-9)
            print(f"\r  sim {t:7.0f}/{self.duration:.0f} s  coverage {100 * cov:5.1f} %  RTF {rtf:5.1f}",
                  end="", file=sys.stderr, flush=True)

        try:
            try:
                wall = self.runner.run(self.duration, progress)
            except PhysicsDiverged as exc:
                # The run ends where physics blew up; what happened until then is reported,
                # and the summary says why it stopped (the CLI exits non-zero).
                wall = time.perf_counter() - wall0
                self._diverged(exc)
            if self.opt.progress:
                print(file=sys.stderr)
            if self.diverged is None:
                try:
                    self._drain()
                except PhysicsDiverged as exc:
                    self._diverged(exc)
            t_end = self.runner.time
            self._metrics(t_end)
            self.quiesce_s = self._quiesce(t_end)
            summary = self.summary(t_end, wall)
            if self.rec is not None:
                # The panels' last call writes every snapshot once more (the onboard camera
                # renders, so the renderer is released only after it).
                for p in panels(list(self.scn.mission.recording), "slow"):
                    p(self.recording, t_end)
                self.rec.close(t_end)
            return summary
        finally:
            self.camera.close()

    def _diverged(self, exc: PhysicsDiverged) -> None:
        """Note where and why physics blew up (the summary carries it)."""
        self.diverged = {"t_s": round(exc.time, 2), "robot": exc.robot, "dof": exc.dof, "what": exc.what}
        self._log(exc.time, "fault", str(exc))
        log.error("%s", exc)

    def _drain(self, slice_s: float = 5.0) -> None:
        """Indoor missions' end: the robots stop work and bring what waits in their outboxes
        to mission control (back to good coverage, in physics), for up to
        ``indoor.drain_s``; the log says how long it took and what was left."""
        ind = self.scn.indoor
        if ind is None or self.fleet is not None:
            return
        t0 = self.runner.time
        if ind.drain_s <= 0:
            self.outbox_left = {r.name: r.agent.outbox_seqs for r in self.robots if r.alive}
            self._log(t0, "drain", "mission end, no drain: still queued " + ", ".join(
                f"{r.name} {r.agent.outbox_waiting}" for r in self.robots if r.alive))
            return
        waiting = {r.name: r.agent.end_mission(t0) for r in self.robots if r.alive}
        self._log(t0, "drain", "mission end: outboxes hold " + ", ".join(
            f"{k} {v}" for k, v in waiting.items()) + f"; the robots bring them back "
            f"(up to {ind.drain_s:g} s)")
        while self.runner.time < t0 + ind.drain_s - 1e-9:
            if all(r.agent.outbox_waiting == 0 for r in self.robots if r.alive):
                break
            self.runner.run(min(slice_s, t0 + ind.drain_s - self.runner.time))
        left = {r.name: r.agent.outbox_waiting for r in self.robots if r.alive}
        self.outbox_left = {r.name: r.agent.outbox_seqs for r in self.robots if r.alive}
        self._log(self.runner.time, "drain", f"drain ended after {self.runner.time - t0:.1f} s; "
                  "still queued " + ", ".join(f"{k} {v}" for k, v in left.items()))

    def _quiesce(self, t_end: float, max_s: float = 120.0, step: float = 0.5) -> float | None:
        """The final heal, then anti-entropy until every live replica is equal.

        Jepsen-style: at the end every link comes up (blackouts, partitions and storms end),
        the robots stop planning and moving, and their nodes keep syncing (as relays). The
        checker reads the replicas each step; the time until they are all equal is the
        convergence time reported. Robots stand still, so no physics is stepped.
        """
        # Walls too (indoor): the final heal measures convergence, not coverage.
        self.net.robot_link = dataclasses.replace(self.net.robot_link, blackouts=(), loss=0.0,
                                                  available=None, loss_at=None)
        self.net.mc_link = dataclasses.replace(self.net.mc_link, blackouts=(), loss=0.0,
                                               available=None, loss_at=None)
        self.net.refresh_links()
        self.net.link_filter = None
        self.checker.record_heal(t_end)
        for r in self.robots:
            r.agent.stop_planning()
        self._pull_all(ReportRequest(), alive_only=False)
        self._metrics_bookkeeping()
        t = t_end
        while t < t_end + max_s:
            t += step
            for r in self.robots:
                if r.alive:
                    x, y = r.sim.last_xy if r.sim.last_xy is not None else (0.0, 0.0)
                    r.agent.relay(t, float(x), float(y))
            self.mc.relay(t)
            self.net.advance(t)
            self.checker.record_snapshot(t, self._replicas())
            if self.checker.converged_at is not None:
                return round(t - t_end, 2)
        return None

    def summary(self, t_end: float, wall: float) -> dict:
        """The run's figures: the scenario's evaluation terms and how the run went."""
        scn = self.scn
        # Fresh reports of every robot (rejected-frame counters moved during the quiesce).
        self._pull_all(ReportRequest(tasks=True), alive_only=False)
        self.effort.finish(t_end, {r.name: r.sim.distance for r in self.robots})
        record = RunRecord(
            t_end=t_end, mapping_range=scn.mapping.range_m, arena=self.arena,
            sims=[r.sim for r in self.robots], ledgers=self.ledgers, coverage=self.coverage,
            mc=self.mc, checker=self.checker, net=self.net, world=self.world,
            science=self.science, titanium_threshold=scn.science.titanium_threshold,
            blackouts=self.blackouts, intruders=self.intruders, quiesce_s=self.quiesce_s,
            effort=self.effort,
            events=self.events,
            first_fault_s=min((f["at_s"] for f in self.faults.history), default=None),
            outbox_left=self.outbox_left,
        )
        terms = evaluate(record, list(scn.mission.evaluation))
        return {
            "mission": scn.name,
            "seed": scn.seed,
            "planner": self.planner,
            "depth": scn.planner.depth,
            "sim_s": round(t_end, 2),
            "wall_s": round(wall, 2),
            "real_time_factor": round(t_end / wall, 2) if wall > 0 else None,
            **terms,
            "faults": self.faults.history,
            # Every part of the loop named, also those that did not run (recording off).
            "timing": {**dict.fromkeys(("physics", "control", "sensing", "mapping", "planning",
                                        "recording"), 0.0), **self.runner.timers.fractions()},
            "events": len(self.events),
            # Scans of still sensors with nobody in range are skipped (STILL_MOVE_M).
            "sensing": {"scans": self.sensing.taken, "scans_skipped_still": self.sensing.skipped},
            # Set when the run stopped because the physics state blew up (else None).
            "physics_diverged": self.diverged,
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
