"""The simulator's side of one robot: its sensors, its body's state, its hardware.

A :class:`RobotSim` is what the robot's autonomy cannot see inside: the lidar and the body
cameras (with still-gating), the observation it is handed (:class:`~autonomy.messages.Observation`),
how its commands reach the locomotion controller, the arm and the instruments, its battery
and health estimator, falls and distance walked, and the body faults (death, actuator
damage, battery drop, lidar dropout and noise). It talks to the autonomy only through the
port's messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from autonomy.ground_classifier import NOT_GROUND, GroundClassifier
from autonomy.health import HealthEstimator
from autonomy.messages import (
    ArmPose,
    Command,
    GroundSample,
    ImageRequest,
    ImageResult,
    Observation,
    Result,
    RockComposition,
)
from missions.slips import StanceSlips
from robots.base import Capabilities
from sim.battery import Battery
from sim.camera import ContextCamera, encode_image
from sim.faults import weaken_actuators
from sim.instruments import Instruments
from sim.lidar import KIND_DYNAMIC, Lidar, LidarPattern, LidarScan, Sphere, pose_from_mount
from sim.scene import Scene
from worlds.terrain import World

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
#: Other robots as the lidar sees them: a sphere of this radius round each base (m).
ROBOT_SPHERE_M = 0.45
#: Other robots tracked by the body's obstacle-avoidance perception (the depth cameras'
#: and the lidar's people-and-robot tracker, at decision rate): within this range of the
#: lidar mount and in its line of sight (m). The 1 Hz mapping scans alone let robots that
#: closed at 2 m/s run into each other between two scans (ENRICH seeds 2 and 5).
TRACK_RANGE_M = 5.0
#: The tracker's noise, one sigma: position (m) and velocity (m/s), from the robot's own
#: tracker stream.
TRACK_POS_NOISE_M = 0.03
TRACK_VEL_NOISE_MPS = 0.05
#: The context image looks at the target's ground point raised this much (m): the rock and
#: its surroundings fill the frame.
IMAGE_AIM_ABOVE_GROUND_M = 0.2
#: Health at or above this reads as "healthy" (issue 12: ≥ 0.9 for 95 % of a run).
HEALTHY = 0.9
#: The onboard camera looks at the ground this far ahead (m): the path it is about to walk.
ONBOARD_LOOK_AHEAD_M = 4.0
#: Within this of the base a robot that asks to charge is docked (m).
DOCK_RADIUS_M = 2.5


@dataclass
class SensingCounts:
    """Scans taken and skipped (still sensor, nobody in range), over all robots."""

    taken: int = 0
    skipped: int = 0


class SharedCamera:
    """One offscreen renderer for the whole scene, made on first use (headless OpenGL)."""

    def __init__(self, scene: Scene, on_unavailable) -> None:
        self.scene = scene
        self.camera: ContextCamera | None = None
        self._on_unavailable = on_unavailable

    def render(self, eye: np.ndarray, target: np.ndarray) -> bytes:
        """Encoded bytes of the view from ``eye`` toward ``target`` (empty without OpenGL)."""
        img = self.capture(eye, target)
        return encode_image(img) if img is not None else b""

    def capture(self, eye: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """The RGB view from ``eye`` toward ``target``; None without OpenGL."""
        if self.camera is None:
            self.camera = ContextCamera(self.scene.model)
            if not self.camera.available:
                self._on_unavailable(f"no context images: {self.camera.reason}")
        return self.camera.capture(self.scene.data, eye, target)

    def close(self) -> None:
        """Release the renderer."""
        if self.camera is not None:
            self.camera.close()


class RobotSim:
    """The sim side of one robot.

    Args:
        name: The robot's name (scene prefix and network id).
        kind: Its registered kind.
        scene: The compiled scene.
        world: The world (terrain, rocks) the sensors see.
        lidar: Its mapping lidar pattern.
        battery_start: Initial charge fraction.
        rng: This robot's sensor noise stream (one per robot: adding a robot changes no
            other robot's noise).
        instruments: The instruments' ground truth (shared).
        camera: The scene's renderer (shared).
        mapping_range: Hits beyond this from their scan's origin are not handed over (m).
        base: The base station (x, y), where robots dock.
        classifier: Its simulated terrain classifier (a world with a ground-type map), or
            None: scans carry no ground labels.
    """

    def __init__(self, name: str, kind: str, scene: Scene, world: World, lidar: LidarPattern,
                 battery_start: float, rng: np.random.Generator, instruments: Instruments,
                 camera: SharedCamera, mapping_range: float, base: tuple[float, float],
                 counts: SensingCounts, classifier: GroundClassifier | None = None,
                 tracker_rng: np.random.Generator | None = None) -> None:
        self.name, self.kind = name, kind
        self.scene, self.world = scene, world
        self.handle = scene.robot(name)
        self.caps: Capabilities = self.handle.capabilities
        self.pattern = lidar
        self.lidar = Lidar(world, lidar)
        self.near: Lidar | None = Lidar(world, NEAR_FIELD, step=0.1)
        self.rng = rng
        self.instruments = instruments
        self.camera = camera
        self.mapping_range = mapping_range
        self.base = base
        self.counts = counts
        self.classifier = classifier
        self.tracker_rng = tracker_rng
        #: Other robots tracked at the last :meth:`track`, rows (x, y, vx, vy).
        self.tracks: np.ndarray | None = None
        self.battery = Battery(self.caps, battery_start)
        m = scene.model
        self.actuators = np.array([a for a in range(m.nu) if (mujoco.mj_id2name(
            m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or "").startswith(self.handle.prefix)], int)
        self.health = health_estimator(m, self.actuators, self.handle.base_body)
        self.pending_scans: list[tuple[np.ndarray, np.ndarray]] = []
        self.movers: np.ndarray | None = None
        self.results: dict[int, Result] = {}
        self.arm_cmd: ArmPose | None = None
        self.charging = False
        self.cmd_speed = 0.0
        self.cmd_yaw_rate = 0.0
        self.alive = True
        #: Time alive with health scored, time of it at ``HEALTHY`` or above, the lowest.
        self.health_time_s = 0.0
        self.healthy_s = 0.0
        self.health_min = 1.0
        self.falls = 0
        #: Stance slips (loaded feet sliding: missions/slips.py), read at bookkeeping.
        self.slips = StanceSlips(m, self.handle.prefix, self.handle.base_body)
        self.recoveries = 0
        self.down_s = 0.0  # time spent fallen (a recovered fall is a delay, not a loss)
        self.was_fallen = False
        self._down_since = 0.0
        self.distance = 0.0
        self.last_xy: np.ndarray | None = None
        self.lidar_mode: str | None = None
        self.battery_min = 1.0
        self.last_scan: LidarScan | None = None
        self._scan_pose: dict[str, tuple[float, np.ndarray, np.ndarray, Lidar]] = {}
        #: Indoor missions: the radio's reading of its mission-control link at a position
        #: (``sim.radio.RadioModel``), and the dosimeter (``sim.radiation.Dosimeter``).
        self.radio_probe = None
        self.dosimeter = None

    # ------------------------------------------------------------------ sensing

    def _scan(self, sensor: Lidar, t: float, which: str, others: list[Sphere]) -> LidarScan | None:
        """One scan of ``sensor`` from the lidar mount; other robots are in the scene.

        Returns None (and scans nothing) when the sensor is still and no other robot is
        within its range: the scene it would see is the one it saw (``STILL_MOVE_M``).
        """
        d = self.scene.data
        h = self.handle
        rot = d.xmat[h.base_body].reshape(3, 3)
        mount = self.caps.lidar
        origin, srot = pose_from_mount(d.xpos[h.base_body], rot, mount.pos, mount.pitch)
        last = self._scan_pose.get(which)
        reach = sensor.pattern.max_range + 1.0
        if (last is not None and last[3] is sensor and t - last[0] < STILL_MAX_AGE_S
                and float(np.linalg.norm(origin - last[1])) < STILL_MOVE_M
                and float(np.abs(srot - last[2]).max()) < STILL_TURN
                and all(math.dist(o.center[:2], origin[:2]) > reach for o in others)):
            self.counts.skipped += 1
            self.movers = np.zeros((0, 2))  # nobody within range, so nobody to avoid
            return None
        self._scan_pose[which] = (t, origin.copy(), srot.copy(), sensor)
        self.counts.taken += 1
        scan = sensor.scan(origin, srot, self.rng, t, spheres=others)
        # Other robots' returns stay out of the map: a real stack tracks and filters them.
        # Scans queue up until the robot's next mapping cycle (each keeps its own origin, as
        # the mapping range is measured from where the scan was taken).
        self.pending_scans.append((scan.points_except(KIND_DYNAMIC), scan.origin))
        # Other robots as the latest scan saw them (local avoidance; the map leaves them out).
        movers = scan.hit & (scan.kind == KIND_DYNAMIC)
        self.movers = (scan.origin + scan.directions[movers] * scan.ranges[movers, None])[:, :2]
        return scan

    def sense(self, t: float, others: list[Sphere]) -> None:
        """The mapping lidar's scan (none while dead or during a lidar dropout)."""
        if not self.alive or self.lidar_mode == "lidar_dropout":
            return
        scan = self._scan(self.lidar, t, "lidar", others)
        if scan is not None:
            self.last_scan = scan

    def sense_near(self, t: float, others: list[Sphere]) -> None:
        """The body's depth cameras: the ground right around the feet, where the spinning
        lidar is blind (its lowest beam reaches the ground ~2 m out), at their own rate."""
        if not self.alive or self.near is None or self.lidar_mode is not None:
            return
        self._scan(self.near, t, "near", others)

    def track(self, others: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """Track the other robots within ``TRACK_RANGE_M`` in line of sight of the lidar
        mount (what the decision's observation carries as ``tracks``).

        Args:
            others: Each other robot's base position (3,) and planar velocity (2,).
        """
        if self.tracker_rng is None or not self.alive:
            self.tracks = None
            return
        d = self.scene.data
        h = self.handle
        origin, _rot = pose_from_mount(d.xpos[h.base_body], d.xmat[h.base_body].reshape(3, 3),
                                       self.caps.lidar.pos, self.caps.lidar.pitch)
        near = [(p, v) for p, v in others
                if (p[0] - origin[0]) ** 2 + (p[1] - origin[1]) ** 2 <= TRACK_RANGE_M**2]
        if not near:
            self.tracks = np.zeros((0, 4))
            return
        pos = np.array([p for p, _v in near], dtype=np.float64)
        seen = self.lidar.line_of_sight(origin, pos, short_by=ROBOT_SPHERE_M)
        if not seen.any():
            self.tracks = np.zeros((0, 4))
            return
        rows = np.column_stack([pos[seen, :2], np.array([v for _p, v in near])[seen]])
        rows[:, :2] += self.tracker_rng.normal(0.0, TRACK_POS_NOISE_M, (len(rows), 2))
        rows[:, 2:] += self.tracker_rng.normal(0.0, TRACK_VEL_NOISE_MPS, (len(rows), 2))
        self.tracks = rows

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The base's true position (3,) and planar velocity (2,), world frame."""
        h = self.handle
        v = self.scene.data.qvel[h.qvel_adr:h.qvel_adr + 2]
        return self.scene.data.xpos[h.base_body].copy(), np.array(v, dtype=np.float64)

    def sphere(self) -> Sphere:
        """The robot as other robots' sensors see it."""
        return Sphere(tuple(self.scene.data.xpos[self.handle.base_body]), ROBOT_SPHERE_M)

    # ------------------------------------------------------------------ the port

    def observation(self, t: float, scans: bool) -> Observation:
        """What the robot's sensors tell its autonomy now.

        Args:
            t: Sim time.
            scans: Hand over the scans queued since the last mapping cycle (the mapping
                half); otherwise the instrument results since the last decision.
        """
        d = self.scene.data
        h = self.handle
        pos = d.xpos[h.base_body]
        v = h.body_velocity(d)
        pts, origin = None, None
        if scans and self.pending_scans:
            # Points beyond the mapping range of their own scan's origin are dropped here, so
            # scans taken from different places can be inserted as one batch.
            keep = [p[np.sum((p - o) ** 2, axis=1) <= self.mapping_range**2]
                    for p, o in self.pending_scans]
            pts = np.concatenate(keep) if keep else None
            origin = self.pending_scans[-1][1]
            self.pending_scans = []
        labels = None
        if pts is not None and self.classifier is not None and self.world.ground is not None:
            labels = self._ground_labels(pts)
        arm_ok = True
        arm = getattr(h.controller, "arm", None)
        if arm is not None and self.arm_cmd is not None:
            arm_ok = arm.stowed if self.arm_cmd.pose == "stowed" else arm.reached
        results = {}
        link = dose = None
        if not scans:
            results, self.results = self.results, {}
            if self.radio_probe is not None:
                link = float(self.radio_probe((float(pos[0]), float(pos[1]))))
            if self.dosimeter is not None and self.alive:
                dose = self.dosimeter.read(t, float(pos[0]), float(pos[1]))
        return Observation(now=t, x=float(pos[0]), y=float(pos[1]), yaw=h.yaw(d),
                           speed=float(math.hypot(v[0], v[1])), battery=self.battery.charge,
                           health=self.health.assessed, scan_points=pts, sensor_origin=origin,
                           arm_reached=arm_ok, results=results, movers=self.movers,
                           tracks=None if scans else self.tracks,
                           link=link, dose=dose, ground_labels=labels)

    def _ground_labels(self, pts: np.ndarray) -> np.ndarray:
        """The classifier's type per point; hits above the ground (rocks, robots) are none."""
        gm = self.world.ground
        assert gm is not None and self.classifier is not None
        on_ground = np.abs(pts[:, 2] - self.world.terrain.height_at(pts[:, 0], pts[:, 1])) < 0.05
        truth = np.where(on_ground, gm.type_at(pts[:, 0], pts[:, 1]), NOT_GROUND)
        return self.classifier.classify(truth)

    def apply(self, cmd: Command) -> None:
        """Hand a command to the body: the velocity goal, the arm, the instruments."""
        h = self.handle
        h.controller.set_goal(cmd.vx, cmd.vy, cmd.wz)
        self.cmd_speed = math.hypot(cmd.vx, cmd.vy)
        self.cmd_yaw_rate = cmd.wz
        self.charging = cmd.charging
        arm = getattr(h.controller, "arm", None)
        if arm is not None and cmd.arm is not None and cmd.arm != self.arm_cmd:
            point = cmd.arm.point
            arm.move_named(cmd.arm.pose, None if point is None else self._surface_point(point[0], point[1]))
            self.arm_cmd = cmd.arm
        for req in cmd.requests:
            if isinstance(req, ImageRequest):
                self.results[req.id] = ImageResult(req.id, self._capture(req.target))
            elif req.instrument == "xrf_rock":
                self.results[req.id] = RockComposition(req.id, self.instruments.xrf_rock(req.target[:2]))
            elif req.instrument == "xrf_ground":
                self.results[req.id] = GroundSample(req.id, float(self.instruments.xrf_ground(req.target[:2])))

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

    def _capture(self, target) -> bytes:
        """The context image's frame: from the camera mount toward the target's ground
        point raised ``IMAGE_AIM_ABOVE_GROUND_M`` (the only place it is defined)."""
        d = self.scene.data
        h = self.handle
        eye, _ = pose_from_mount(d.xpos[h.base_body], d.xmat[h.base_body].reshape(3, 3), self.caps.camera.pos)
        tz = self.world.ground_height(target[0], target[1]) + IMAGE_AIM_ABOVE_GROUND_M
        return self.camera.render(eye, np.array([target[0], target[1], tz]))

    def onboard_view(self) -> np.ndarray | None:
        """What its camera sees now: from the mount, ahead along its heading and down to
        the ground ``ONBOARD_LOOK_AHEAD_M`` away (None without OpenGL)."""
        d = self.scene.data
        h = self.handle
        rot = d.xmat[h.base_body].reshape(3, 3)
        eye, _ = pose_from_mount(d.xpos[h.base_body], rot, self.caps.camera.pos)
        fwd = rot[:2, 0] / max(float(np.hypot(*rot[:2, 0])), 1e-9)
        tx, ty = eye[0] + ONBOARD_LOOK_AHEAD_M * fwd[0], eye[1] + ONBOARD_LOOK_AHEAD_M * fwd[1]
        return self.camera.capture(eye, np.array([tx, ty, self.world.ground_height(tx, ty)]))

    # ------------------------------------------------------------------ body state

    def position(self) -> tuple[float, float]:
        """The base's true (x, y)."""
        p = self.scene.data.xpos[self.handle.base_body]
        return (float(p[0]), float(p[1]))

    def bookkeep(self, t: float, dt: float) -> str | None:
        """Distance, falls, health, battery over the last ``dt``; a fall's log line, or None."""
        d, m = self.scene.data, self.scene.model
        h = self.handle
        xy = d.xpos[h.base_body, :2].copy()
        if self.last_xy is not None:
            self.distance += float(np.linalg.norm(xy - self.last_xy))
        self.last_xy = xy
        fallen = bool(h.controller.fallen)
        fell = None
        if fallen and not self.was_fallen:
            self.falls += 1
            fell = f"{self.name} fell at ({xy[0]:.1f}, {xy[1]:.1f})"
        elif self.was_fallen and not fallen:
            self.recoveries += 1
            fell = f"{self.name} got up at ({xy[0]:.1f}, {xy[1]:.1f}) after {self._down_since:.1f} s"
        if fallen:
            self.down_s += dt
            self._down_since = self._down_since + dt if self.was_fallen else dt
        self.was_fallen = fallen
        if self.alive:
            self.slips.update(m, d, fallen)
        # Down for good: the body could not right itself (or cannot try: the Husky).
        lost = fallen and bool(getattr(h.controller, "gave_up", True))
        if not self.alive:
            return fell
        v = h.body_velocity(d)
        speed = float(math.hypot(v[0], v[1]))
        fr = m.actuator_forcerange[self.actuators]
        lim = np.maximum(np.abs(fr).max(axis=1), 1e-6)
        load = np.abs(d.actuator_force[self.actuators]) / lim
        effort = float(np.mean(load))
        # Scored against what the controller tracks (its rate-limited, terrain-capped
        # command), not the planner's wish: a gait that slows by design is not hurt.
        tracked = getattr(h.controller, "command", None)
        cmd = self.cmd_speed if tracked is None else float(math.hypot(tracked[0], tracked[1]))
        self.health.update(dt, cmd, speed, effort, fallen, lost, load, self.cmd_yaw_rate)
        self.health_time_s += dt
        if self.health.health >= HEALTHY:
            self.healthy_s += dt
        self.health_min = min(self.health_min, self.health.health)
        near_base = math.dist(xy, self.base) < DOCK_RADIUS_M
        if self.charging and near_base:
            self.battery.recharge(dt)
        else:
            self.battery.drain(dt, speed, effort)
        self.battery_min = min(self.battery_min, self.battery.charge)
        return fell

    # ------------------------------------------------------------------ body faults

    def kill(self) -> None:
        """The robot is lost: it stops where it is."""
        self.alive = False
        self.handle.controller.set_goal(0.0, 0.0, 0.0)

    def damage(self, severity: float) -> list[int]:
        """Weaken the actuators its kind declares for damage (``Capabilities.damage_actuators``)."""
        ids: list[int] = []
        for part in self.caps.damage_actuators:
            ids += weaken_actuators(self.scene.model, self.handle.prefix, part, severity)
        return ids

    def set_lidar_mode(self, mode: str | None) -> None:
        """``lidar_dropout``, ``lidar_noise`` or None (healthy): a new lidar of that kind."""
        self.lidar_mode = mode
        pattern = self.pattern
        if mode == "lidar_noise":
            pattern = replace(pattern, range_noise=pattern.range_noise * 30 + 0.05)
        self.lidar = Lidar(self.world, pattern)


def health_estimator(model: mujoco.MjModel, actuators: np.ndarray, base: int) -> HealthEstimator:
    """The health estimator of the robot with these actuators and this base body: its limbs
    from the body tree, the drive wheels among them from their servos."""
    limbs = _limbs(model, actuators, base)
    return HealthEstimator(groups=limbs, drive=_drive_limbs(model, actuators, limbs))


def _limbs(model: mujoco.MjModel, actuators: np.ndarray, base: int) -> np.ndarray:
    """Per actuator, the index of its limb: the base's child body its joint hangs from
    (a leg, a wheel, the arm), so the health estimator can tell one limb's strain."""
    roots: dict[int, int] = {}
    out = []
    for a in actuators:
        b = int(model.jnt_bodyid[model.actuator_trnid[a, 0]])
        while int(model.body_parentid[b]) not in (base, 0) and b != base:
            b = int(model.body_parentid[b])
        out.append(roots.setdefault(b, len(roots)))
    return np.array(out, int)


def _drive_limbs(model: mujoco.MjModel, actuators: np.ndarray, limbs: np.ndarray) -> np.ndarray:
    """Per limb, whether it is a drive wheel: all its actuators are velocity servos (bias
    ``−kv·q̇`` and no position term), as the Husky's wheels; legs and arms hold positions."""
    bias = model.actuator_biasprm[actuators]
    velocity = (bias[:, 1] == 0.0) & (bias[:, 2] < 0.0)
    n = int(limbs.max()) + 1 if len(limbs) else 0
    return np.array([bool(velocity[limbs == j].all()) for j in range(n)], bool)
