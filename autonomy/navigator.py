"""Getting a robot to a goal: path planning, path following and the local safety around it.

:class:`Navigator` turns "go to this point" into a velocity goal each cycle. It plans on the
merged map's cost grid (:class:`ThrottledGridPathCost`), follows the path with pure pursuit
(:mod:`autonomy.follower`), and wraps the follower's output in small parts, one job each
(after Nav2's progress and goal checkers):

* :class:`ProgressChecker` — the stuck detector: no headway for ``STUCK_AFTER_S``;
* :class:`Escape` — a stuck robot backs out, and the trap's spot stays out of its paths;
* :class:`GoalChecker` — within tolerance of the goal;
* :class:`ObstacleAhead` — a mapped obstacle on the next metres of the path: replan;
* :class:`GroundCost` — how rough the ground under and ahead of the body is (the follower
  slows in proportion);
* :class:`ObstacleFan` — probe fan steering away from a rock the body drifted close to;
* :class:`MoverAvoidance` — other robots seen by the lidar: slow, keep right, and after a
  while plan a detour round the one holding this robot back;
* :class:`LateralCap` — v·ω ≤ ``LATERAL_ACCEL_MAX`` (what rolls a trotting robot over).

The navigator knows nothing of tasks: it reports a :class:`NavStatus`, and what it noticed
(stuck, detour) goes to the ``on_event`` callback its owner passes in.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

import numpy as np

from autonomy.follower import FollowerConfig, PathFollower, wrap_angle
from autonomy.mapping import GridMap, points_in_boxes
from autonomy.mapshare import MapShare
from autonomy.messages import Command, Observation
from autonomy.pathplan import GridPathCost, PlanConfig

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
#: Comm points and idle robots keep this clear of the doorways' and ramps' slow zones (m):
#: a robot standing in a doorway blocks every robot behind it (ENRICH seed 1's drain: the
#: Husky and ANYmal stood in the entry doorway, where their link came back and their
#: messages left).
DOORWAY_CLEAR_M = 1.0
#: An idle robot that could not get out of a doorway tries again after this long (s).
DOORWAY_RETRY_S = 30.0
#: Ground cost reported with an obstacle within half a metre of the body: the follower
#: then trots at 1 / this of its top speed past it.
OBSTACLE_NEAR_COST = 2.0
#: Within this of its goal a robot no longer steers away from obstacles: goals next to
#: rocks (the Husky's arm stand-off, about 1 m from a rock's centre) must be reachable, and
#: the follower is slow there anyway.
OBSTACLE_FAN_OFF_WITHIN_M = 1.5
#: Lidar returns from other robots are remembered this long (s): one that comes too close
#: for the lidar to see is still there.
MOVER_MEMORY_S = 2.0
#: A robot held back by another this long plans a detour round it (s).
MOVER_DETOUR_AFTER_S = 3.0
#: Radius kept clear round the other robot on a detour (m): body half-length + margin.
MOVER_KEEP_OUT_M = 1.1
#: How long a detour path is followed before ordinary avoidance resumes (s).
MOVER_DETOUR_S = 12.0
#: Tracked robots (``Observation.tracks``): the motion of both is looked ahead this far (s)
#: for the closest approach; at 1.5 + 1 m/s closing that is the tracker's 5 m.
TRACK_HORIZON_S = 2.0
#: Closest centre-to-centre approach allowed with a tracked robot (m): Spot's half-length
#: (0.55) and the Husky's (0.5) nearly touch at 1.05 head-on; side by side 0.6 is enough.
TRACK_CLEAR_M = 1.1
#: On a detour round a robot only this much is kept (m): the detour path already passes it
#: at ``MOVER_KEEP_OUT_M``, and its first metres turn across the other's front.
TRACK_DETOUR_CLEAR_M = 0.8
#: A tracked robot's body as a sphere round its centre (m), as the lidar sees it.
TRACKED_BODY_M = 0.45
#: Forward speeds tried against the tracked robots, as fractions of the one asked for.
TRACK_SPEED_STEPS = (1.0, 0.75, 0.5, 0.3, 0.15, 0.0)
#: A path older than this is replanned on the current map (s).
REPLAN_AFTER_S = 8.0

#: ``on_event(now, kind, text)``: something worth a line in the robot's log.
EventSink = Callable[[float, str, str], None]


class NavStatus(enum.StrEnum):
    """What :meth:`Navigator.navigate` made of this cycle."""

    #: Within tolerance of the goal (or the follower reached the path's end).
    ARRIVED = "arrived"
    #: On the way: follow the command.
    MOVING = "moving"
    #: Backing out of a trap after being stuck: follow the command, the goal waits.
    ESCAPING = "escaping"
    #: No path, or the follower made no progress along it: the caller replans or gives up.
    BLOCKED = "blocked"
    #: No headway for ``STUCK_AFTER_S`` whatever the goal: the robot starts backing out (the
    #: command) and whatever it was going to is better given up.
    STUCK = "stuck"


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


def obstacle_at(gmap: GridMap, xy: np.ndarray) -> np.ndarray:
    """Whether each point lies on an observed obstacle cell of ``gmap``.

    Samples the cost layer (inf on obstacles, NaN where unseen) at the points only, instead
    of building the whole-grid ``obstacle`` mask for a handful of probes.
    """
    return np.isposinf(gmap.sample(gmap.cost, xy))


#: Probes of a step's way (m from the centre, rad off its direction): the body's edge and a
#: stride beyond it, ahead and to either side of the way.
STEP_PROBE_RADII = np.repeat([0.45, 0.65], 3)
STEP_PROBE_SPREAD = np.radians(np.tile([-30.0, 0.0, 30.0], 2))


def doorway_boxes(slow_zones: np.ndarray) -> np.ndarray:
    """Slow-zone rows (xmin, ymin, xmax, ymax, ...) grown by ``DOORWAY_CLEAR_M``: what comm
    points and idle robots keep clear of, rows (xmin, ymin, xmax, ymax)."""
    zones = np.asarray(slow_zones, float).reshape(-1, 5)[:, :4]
    return zones + np.array([-1.0, -1.0, 1.0, 1.0]) * DOORWAY_CLEAR_M


def way_clear(gmap: GridMap, xy: np.ndarray, heading: float) -> bool:
    """Whether a step from ``xy`` toward world bearing ``heading`` (rad) keeps off the
    obstacles of ``gmap``: the turn guard's sidestep and the stuck robot's backing out are
    not path-planned, and ENRICH seed 4 at 411-416 s ANYmal sidestepped and backed away
    from a passing Husky for 5 s, 1.5 m, into the corridor wall, and fell.
    """
    ang = heading + STEP_PROBE_SPREAD
    pts = xy + np.column_stack([np.cos(ang), np.sin(ang)]) * STEP_PROBE_RADII[:, None]
    return not obstacle_at(gmap, pts).any()


# ---------------------------------------------------------------------- the parts


class ProgressChecker:
    """Whether the robot has tried to move for ``STUCK_AFTER_S`` without getting anywhere.

    The follower's blocked clock restarts with every new goal, and a planner that keeps
    switching tasks never lets it run out — while the robot stands trotting in place
    (ANYmal in a 19° crater bowl, 400 s). This check is on the body's own displacement,
    whatever the goal: 0.6 m of headway restarts it, and so does a second without being
    asked to move (an idle or working robot is not stuck).
    """

    def __init__(self) -> None:
        self._ref: tuple[float, float, float] | None = None  # t, x, y of the last headway
        self._last = -math.inf  # when the robot was last asked to move

    def stuck(self, now: float, xy: np.ndarray) -> bool:
        """One cycle of trying to move at ``xy``; True (once) when it counts as stuck."""
        ref = self._ref
        if ref is None or now - self._last > 1.0 or math.hypot(xy[0] - ref[1], xy[1] - ref[2]) > 0.6:
            self._ref = (now, float(xy[0]), float(xy[1]))
            self._last = now
            return False
        self._last = now
        if now - ref[0] < STUCK_AFTER_S:
            return False
        self._ref = None
        return True


class Escape:
    """Backing out of a trap, and keeping the trap's spot out of paths for a while.

    A trapped robot that simply replans walks straight back into the bowl it could not
    climb out of: it walks backwards for ``ESCAPE_S`` first, and a disc of
    ``TRAP_RADIUS_M`` round the spot is kept out of its paths for ``TRAP_HOLD_S``.
    """

    def __init__(self) -> None:
        self.until = -math.inf
        self.traps: list[tuple[float, float, float, float]] = []  # x, y, radius, until

    def active(self, now: float) -> bool:
        """Whether the robot is still backing out."""
        return now < self.until

    def start(self, now: float, xy: np.ndarray) -> None:
        """Begin backing out of a trap at ``xy``."""
        self.until = now + ESCAPE_S
        self.traps.append((float(xy[0]), float(xy[1]), TRAP_RADIUS_M, now + TRAP_HOLD_S))

    @staticmethod
    def command() -> Command:
        return Command(vx=-ESCAPE_SPEED)

    def discs(self, now: float) -> list[tuple[float, float, float]]:
        """The traps still held (x, y, radius), dropping expired ones."""
        self.traps = [t for t in self.traps if t[3] > now]
        return [t[:3] for t in self.traps]


class GoalChecker:
    """A goal is reached within ``tol`` of it (straight line; the path may end in a hook)."""

    @staticmethod
    def reached(obs: Observation, goal: tuple[float, float], tol: float) -> bool:
        return math.hypot(goal[0] - obs.x, goal[1] - obs.y) <= tol


class ObstacleAhead:
    """Whether the next ``ahead_m`` of the path cross an obstacle on the robot's maps.

    The path was planned through ground seen since (often unknown then); an obstacle now
    on it means the cost map is stale and the path must be replanned.
    """

    def __init__(self, maps: tuple[GridMap, ...], ahead_m: float = 3.0) -> None:
        # The own map first: it has this second's scans, the merged view may lag.
        self.maps = maps
        self.ahead_m = ahead_m

    def __call__(self, path: np.ndarray | None, xy: np.ndarray) -> bool:
        if path is None or len(path) < 2:
            return False
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        i0 = int(np.argmin(np.linalg.norm(path - xy, axis=1)))
        ss = np.arange(s[i0], min(s[-1], s[i0] + self.ahead_m), 0.1)
        if len(ss) == 0:
            return False
        pts = np.column_stack([np.interp(ss, s, path[:, 0]), np.interp(ss, s, path[:, 1])])
        # Skip the first half metre: the robot may be standing in an inflated margin.
        pts = pts[np.linalg.norm(pts - xy, axis=1) > 0.5]
        if len(pts) == 0:
            return False
        offs = [(0.0, 0.0), (0.25, 0.0), (-0.25, 0.0), (0.0, 0.25), (0.0, -0.25)]
        probe = np.concatenate([pts + np.array(o) for o in offs])
        for gmap in self.maps:
            if obstacle_at(gmap, probe).any():
                return True
        return False


class GroundCost:
    """Traversal cost of the ground under and just ahead of the robot (1 = flat, smooth).

    The follower slows down in proportion: slopes, steps and rough ground are where a
    trotting robot at full speed loses its footing. An obstacle (a rock) beside or just
    ahead of the body counts as rough ground too: passing one at full trot, a swinging
    foot lands on it (Spot fell passing a 0.47 m rock 0.4 m off its path).
    """

    def __init__(self, gmap: GridMap) -> None:
        self.map = gmap

    def __call__(self, xy: np.ndarray, yaw: float) -> float:
        m = self.map
        f = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-f[1], f[0]])
        probe = xy + np.array([0.0 * f, 0.4 * f, 0.8 * f])
        c = m.sample(m.cost, probe)
        c = c[np.isfinite(c)]
        cost = float(c.max()) if len(c) else 1.0
        near = xy + np.array([0.5 * f + 0.45 * left, 0.5 * f - 0.45 * left, 0.9 * f,
                              0.45 * left, -0.45 * left])
        if obstacle_at(m, near).any():
            cost = max(cost, OBSTACLE_NEAR_COST)
        return cost


class ObstacleFan:
    """Steer away from a mapped obstacle that came close to the body.

    The path keeps its inflation margin from rocks, but a trotting robot drifts off it in
    turns by a few decimetres (Spot, passing a 0.5 m tall rock 0.64 m off its path, drifted
    onto it and fell). An obstacle inside the probe fan ahead turns the robot away from it;
    one on the path itself is :class:`ObstacleAhead`'s business. Off within
    ``OBSTACLE_FAN_OFF_WITHIN_M`` of the goal.
    """

    #: Probe bearings (rad, 0 = ahead) and distances (m) from the base centre; the body's
    #: half-length is about 0.5 m.
    ANGLES = np.radians(np.tile([-70.0, -40.0, -15.0, 0.0, 15.0, 40.0, 70.0], 2))
    RANGES = np.repeat([0.5, 0.75], 7)
    #: Hits within this bearing of straight ahead mean the body is heading into it (rad).
    DEAD_AHEAD = np.radians(20.0)
    #: Speed while turning away from an obstacle dead ahead (m/s).
    DEAD_AHEAD_SPEED = 0.25

    def __init__(self, gmap: GridMap, top_yaw_rate: float) -> None:
        self.map = gmap
        self.top_yaw_rate = top_yaw_rate

    def __call__(self, obs: Observation, xy: np.ndarray, goal: tuple[float, float],
                 vx: float, wz: float) -> tuple[float, float]:
        if vx <= 0:
            return vx, wz
        if math.hypot(goal[0] - obs.x, goal[1] - obs.y) <= OBSTACLE_FAN_OFF_WITHIN_M:
            # Near the goal no steering (goals beside rocks must stay reachable), but never
            # trot into a rock: Spot pressed into a 0.43 m rock at 1.2 m/s, its goal just
            # beyond it, climbed it and flipped (ESRIC seed 1, 135 s). A walk keeps it.
            near = self.ANGLES[:7]
            ang = near[np.abs(near) < self.DEAD_AHEAD] + obs.yaw
            pts = xy + np.column_stack([np.cos(ang), np.sin(ang)]) * self.RANGES[0]
            if obstacle_at(self.map, pts).any():
                vx = min(vx, self.DEAD_AHEAD_SPEED)
            return vx, wz
        ang = self.ANGLES + obs.yaw
        pts = xy + np.column_stack([np.cos(ang), np.sin(ang)]) * self.RANGES[:, None]
        hit = obstacle_at(self.map, pts)
        if not hit.any():
            return vx, wz
        rel = self.ANGLES[hit]
        # Turn away from the side with the obstacle(s); weighted to the nearest bearings.
        push = float(np.sum(-np.sign(rel) * np.cos(rel)))
        if np.any(np.abs(rel) < self.DEAD_AHEAD):
            # An obstacle dead ahead has no side: its hits cancel, and the fan then undid
            # the follower's turn back to its path while the robot trotted on into the rock
            # (Spot, ESRIC seed 3 at 64 s: 0.58 m/s into a 0.38 m rock, and fell). Turn the
            # way the follower already turns (toward its path), else keep right, and slow
            # to a walk so the turn is made before the body gets there.
            side = math.copysign(1.0, wz) if abs(wz) > 0.05 else (math.copysign(1.0, push) if push else -1.0)
            push = side * max(abs(push), 1.0)
            vx = min(vx, self.DEAD_AHEAD_SPEED)
        # Steer only, never stop: the ground cost already slowed the robot, and a stop with
        # a turn fought the follower's turn back (robots spun in place for minutes).
        wz = float(np.clip(wz + 0.35 * push, -self.top_yaw_rate, self.top_yaw_rate))
        return vx, wz


class TurnClearance:
    """No turning in place with a rock beside or behind the body: step away from it first.

    A quadruped turning on the spot sweeps its rear and hind feet round a circle of about
    its half-length; a rock inside that circle ends up under a hind leg or the body (Spot,
    ESRIC seed 1 at 129 s: turned from 4° to -60° beside a 0.43 m rock 0.41 m from its
    centre, stuck on it with 1.2 m/s asked, and flipped). Ahead is the fan's business;
    this looks all round, and while it finds an obstacle cell within the sweep it trades
    the turn for a slow sidestep away (legs can step sideways; wheels ignore ``vy`` and
    only get the forward part).
    """

    #: Probe bearings all round (rad) and radii (m): the sweep of a turning body.
    ANGLES = np.radians(np.tile(np.arange(0.0, 360.0, 30.0), 2))
    RADII = np.repeat([0.45, 0.65], 12)
    #: A turn this fast with this little forward speed counts as turning in place.
    TURN_WZ = 0.3
    TURN_VX = 0.35
    #: Sidestep speed (m/s) and the yaw rate kept meanwhile (rad/s).
    STEP_SPEED = 0.3
    KEEP_WZ = 0.2
    #: Another robot's lidar returns this near the base count as in the sweep (m): the map
    #: leaves robots out, and Spot turning in place beside the parked Husky struck its
    #: wheels with body and shanks and fell (ESRIC greedy seed 2 at 17 s, uncoordinated
    #: seed 3 at 22 s: onto its back, down for good).
    MOVER_RADIUS = 0.75

    def __init__(self, gmap: GridMap) -> None:
        self.map = gmap
        #: Other robots' lidar returns this close to the centre count as in the sweep, m
        #: (0: off). Indoor missions widen it (``indoor.turn_guard_m``).
        self.movers_m = self.MOVER_RADIUS
        #: Whether no turn at all is kept while another robot is in the sweep (indoor
        #: missions): ENRICH seed 1 at 364 s, a Husky stopped against a standing ANYmal in a
        #: doorway turned in place, its corner swept the ANYmal's legs away and it fell.
        self.hold_turn_near_movers = False

    def __call__(self, obs: Observation, xy: np.ndarray, vx: float, vy: float, wz: float,
                 movers: np.ndarray | None = None) -> tuple[float, float, float]:
        if abs(wz) < self.TURN_WZ or abs(vx) > self.TURN_VX:
            return vx, vy, wz
        ang = self.ANGLES + obs.yaw
        dirs = np.column_stack([np.cos(ang), np.sin(ang)])
        hit = obstacle_at(self.map, xy + dirs * self.RADII[:, None])
        near = np.zeros((0, 2))
        if self.movers_m > 0 and movers is not None and len(movers):
            rel = np.asarray(movers, dtype=np.float64)[:, :2] - xy
            dist = np.hypot(rel[:, 0], rel[:, 1])
            close = (dist < self.movers_m) & (dist > 1e-6)
            near = rel[close] / dist[close, None]  # each near return pushes along its bearing
        if not hit.any() and not len(near):
            return vx, vy, wz
        away = -dirs[hit].sum(axis=0) - near.sum(axis=0)
        n = float(np.hypot(*away))
        if n < 1e-6:
            return vx, vy, wz  # boxed in all round: the follower and the stuck check decide
        c, s = math.cos(obs.yaw), math.sin(obs.yaw)
        bx, by = (c * away[0] + s * away[1]) / n, (-s * away[0] + c * away[1]) / n
        keep_wz = 0.0 if len(near) and self.hold_turn_near_movers else self.KEEP_WZ
        keep = float(np.clip(wz, -keep_wz, keep_wz))
        if not way_clear(self.map, xy, math.atan2(away[1], away[0])):
            # Away from one thing is into another (a robot on one side, a wall on the
            # other): stand, turning no faster than kept; the stuck check decides.
            return 0.0, 0.0, keep
        return self.STEP_SPEED * bx, self.STEP_SPEED * by, keep


def _closest_approach(rel: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Closest distance to each other robot over the next ``TRACK_HORIZON_S``.

    Args:
        rel: (N, 2) the other robots' positions relative to this one, m.
        w: (N, 2) this robot's velocity relative to each of them (or one (2,) for all), m/s.
    """
    w = np.broadcast_to(w, rel.shape)
    ww = np.einsum("ij,ij->i", w, w)
    t_c = np.clip(np.einsum("ij,ij->i", rel, w) / np.maximum(ww, 1e-9), 0.0, TRACK_HORIZON_S)
    return np.hypot(*(rel - w * t_c[:, None]).T)


class MoverAvoidance:
    """Local avoidance of other robots seen by the lidar (the map leaves them out).

    Something moving within ``AVOID_RANGE`` ahead slows the robot in proportion to the gap
    and turns it to its right; two robots meeting head-on both keep right and pass. A robot
    held back for ``MOVER_DETOUR_AFTER_S`` asks for a detour (:meth:`detour_discs`): two
    robots that each wait for the other to pass (one working at a rock in the other's way,
    or both heading through one gap) would otherwise wait for ever, since the path runs
    through the other. On a detour only a hard stop remains, so the two do not hold each
    other again. With a tracker (``tracks``) the tracked robots decide instead
    (:meth:`_tracked`); :meth:`avoid` is the one entry point.
    """

    def __init__(self, top_yaw_rate: float) -> None:
        self.top_yaw_rate = top_yaw_rate
        self.movers: np.ndarray | None = None  # (N, 2) lidar returns from moving things
        #: Tracked robots, rows (x, y, vx, vy); None: no tracker, the lidar returns decide.
        self.tracks: np.ndarray | None = None
        self._held_since: float | None = None
        self.detour_until = -math.inf
        self.keep_out: np.ndarray | None = None
        #: Detours planned round other robots (for logs and tests).
        self.detours = 0
        #: Close quarters (indoor missions, with ``TurnClearance.hold_turn_near_movers``):
        #: when no speed keeps clear of a robot ahead of the way, stand instead of taking
        #: the speed that passes farthest. Outdoors (ESRIC) the farthest pass is kept.
        self.stop_when_boxed = False

    def avoid(self, obs: Observation, vx: float, vy: float, wz: float
              ) -> tuple[float, float, float, np.ndarray | None]:
        """(vx, vy, wz, the robot holding this one back or None) for any planar motion:
        on tracked robots, forward, sideways and backwards alike; on lidar returns only
        forward motion is checked."""
        if self.tracks is None:
            vx, wz, held = self._on_returns(obs, vx, wz)
            return vx, vy, wz, held
        return self._tracked(obs, vx, vy, wz)

    def _on_returns(self, obs: Observation, vx: float, wz: float
                    ) -> tuple[float, float, np.ndarray | None]:
        """Avoidance on lidar returns: (vx, wz, the return holding this robot back or None)."""
        m = self.movers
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
        if obs.now < self.detour_until:
            if gap > 0.9:
                return vx, wz, None
            return 0.0, wz, m[k]
        vx = min(vx, max(0.0, 0.5 * (gap - 0.9)))
        wz = max(-self.top_yaw_rate, wz - 0.5)  # keep right
        return vx, wz, (m[k] if vx < 0.1 else None)

    def _tracked(self, obs: Observation, vx: float, vy: float, wz: float
                 ) -> tuple[float, float, float, np.ndarray | None]:
        """Avoidance on tracked robots: the fastest planar velocity (of
        ``TRACK_SPEED_STEPS`` times the one asked for) whose next ``TRACK_HORIZON_S``
        keep every tracked robot ``TRACK_CLEAR_M`` away, or at least no nearer than it is
        now. Sidesteps and backing out are checked too: ENRICH seed 3 at 541–546 s, Spot
        stepping sideways and backing out of a stuck spot walked over the parked Husky
        (0.13 m between their centres) and fell for good.

        Both robots' motion is looked ahead (the other's velocity as tracked), so a robot
        closing at speed is met early and a crossing one is let by; lidar returns at 1 Hz
        saw a robot closing at 2 m/s outside the avoidance range in one scan and too near
        in the next (ENRICH seeds 2 and 5: Spot at 1.3 m/s into the Husky, the Husky at
        1 m/s into a standing ANYmal). When no speed keeps clear (a faster robot from
        behind), the one that passes farthest is taken.
        """
        tr = self.tracks
        forward = vx > 0
        if tr is None or len(tr) == 0 or (vx == 0 and vy == 0):
            return vx, vy, wz, None
        rel = tr[:, :2] - np.array([obs.x, obs.y])
        d_now = np.hypot(rel[:, 0], rel[:, 1])
        speed = math.hypot(vx, vy)
        # Only robots that could come within reach in the horizon matter.
        near = d_now - TRACK_HORIZON_S * (speed + np.hypot(tr[:, 2], tr[:, 3])) < TRACK_CLEAR_M
        if not near.any():
            return vx, vy, wz, None
        tr, rel, d_now = tr[near], rel[near], d_now[near]
        clear = TRACK_DETOUR_CLEAR_M if obs.now < self.detour_until else TRACK_CLEAR_M
        c, sn = math.cos(obs.yaw), math.sin(obs.yaw)
        motion = np.array([vx * c - vy * sn, vx * sn + vy * c])  # asked velocity, world frame
        chosen, blocker, best_margin = TRACK_SPEED_STEPS[-1], None, -math.inf
        for f in TRACK_SPEED_STEPS:
            miss = _closest_approach(rel, f * motion - tr[:, 2:])
            # Nearer than the clearance, a move may only keep the distance if it also
            # would were the other robot to stop: a robot being pushed moves with the
            # pusher, so by its tracked velocity the push keeps the distance. ENRICH
            # seed 3 at 558 s: the Husky drove on at 0.5 m/s into Spot 0.6 m off, whose
            # tracked velocity was its own push, and pressed it into the corridor wall.
            ok = miss >= clear
            if not ok.all():
                ok |= (miss >= d_now - 1e-3) & (_closest_approach(rel, f * motion) >= d_now - 1e-3)
            if ok.all():
                chosen = f
                break
            # The robot that made this speed fail (the one holding this robot back).
            blocker = int(np.flatnonzero(~ok)[np.argmin(miss[~ok])])
            margin = float((miss - np.minimum(clear, d_now)).min())
            if margin > best_margin + 1e-6:  # ties: the faster one
                chosen, best_margin = f, margin
        else:
            # No speed keeps clear. Passing farthest is for a robot closing from behind;
            # one ahead of the way is met standing (ENRICH seed 3 at 248 s: Spot came at
            # the Husky head-on at 0.65 m/s, 0.76 m off; every speed was a collision, full
            # speed "passed farthest", and the Husky drove into Spot and rolled it over).
            if self.stop_when_boxed and float(rel[blocker] @ motion) > 0.0:
                chosen = 0.0
        v, v_side = chosen * vx, chosen * vy
        if blocker is None or not forward:
            return v, v_side, wz, None  # backing or stepping aside: slowed, never held
        if v < 0.1:
            # Stopped: no steering (a turn away makes the follower turn back in place, and
            # the hold behind the other robot, which brings the detour, never lasts).
            return v, v_side, wz, tr[blocker, :2]
        bearing = wrap_angle(math.atan2(rel[blocker, 1], rel[blocker, 0]) - obs.yaw)
        if abs(bearing) < math.radians(55):
            wz = max(-self.top_yaw_rate, wz - 0.5)  # keep right, as on the lidar returns
        return v, v_side, wz, None

    def held(self, now: float, held_by: np.ndarray | None) -> bool:
        """Track being held back; True when it has lasted ``MOVER_DETOUR_AFTER_S``."""
        if held_by is None:
            self._held_since = None
        elif self._held_since is None:
            self._held_since = now
        elif now - self._held_since >= MOVER_DETOUR_AFTER_S:
            return True
        return False

    def detour_discs(self, xy: np.ndarray, goal: tuple[float, float], other: np.ndarray
                     ) -> list[np.ndarray]:
        """Keep-out discs to try, best first, for a detour round ``other`` (none: the goal
        is where the other robot stands, there is nothing to go round).

        The first also closes the passage on our left of the other robot, so two robots
        detouring round each other at once pass on opposite sides (each on its right)
        instead of picking the same gap; without a way on the right, either side.
        """
        self._held_since = None
        o = np.asarray(other, dtype=np.float64)
        g = np.asarray(goal, dtype=np.float64)
        if math.hypot(*(g - o)) < MOVER_KEEP_OUT_M:
            return []
        keep = np.array([[o[0], o[1], MOVER_KEEP_OUT_M]])
        u = (o - xy) / max(float(np.hypot(*(o - xy))), 1e-6)
        keep_right = np.vstack([keep, [*(o + 1.2 * np.array([-u[1], u[0]])), 0.9]])
        self.detours += 1
        return [keep_right, keep]

    def start_detour(self, now: float, keep: np.ndarray) -> None:
        """A detour path round ``keep`` is being followed from ``now``."""
        self.keep_out = keep
        self.detour_until = now + MOVER_DETOUR_S

    def discs(self, now: float) -> list[tuple[float, ...]]:
        """The detour's keep-out discs while the detour lasts."""
        if self.keep_out is not None and now < self.detour_until:
            return list(map(tuple, self.keep_out))
        return []


class LateralCap:
    """Slow down in turns: the lateral acceleration v·ω is what rolls a trotting robot over
    at speed (Spot fell turning at 1.5 m/s), so it is capped at ``LATERAL_ACCEL_MAX``."""

    @staticmethod
    def __call__(vx: float, wz: float) -> float:
        if abs(vx * wz) > LATERAL_ACCEL_MAX:
            vx = math.copysign(LATERAL_ACCEL_MAX / abs(wz), vx)
        return vx


# ---------------------------------------------------------------------- the navigator


class Navigator:
    """One robot's way to its goals: plans, follows, and keeps the body safe on the way.

    Args:
        name: The robot's id (in event texts).
        own: The robot's own map (this second's scans: local safety).
        share: Its map sharing, whose merged view paths are planned on.
        path_cost: The cost grid paths are planned on.
        top_speed: Top speed, m/s.
        top_yaw_rate: Top yaw rate, rad/s.
        on_event: Where stuck and detour events go.
    """

    def __init__(self, name: str, own: GridMap, share: MapShare, path_cost: ThrottledGridPathCost,
                 top_speed: float, top_yaw_rate: float, on_event: EventSink | None = None) -> None:
        self.name = name
        self.own = own
        self.share = share
        self.path_cost = path_cost
        self.top_yaw_rate = top_yaw_rate
        self.on_event: EventSink = on_event or (lambda now, kind, text: None)
        self.follower_precise = PathFollower(FollowerConfig(top_speed=top_speed, top_yaw_rate=top_yaw_rate))
        # Exploration viewpoints need no precise stop: keep the speed up to the goal so the
        # robot flows from one frontier to the next instead of braking at each. A 2 m
        # look-ahead asks for a quarter of the curvature a 1 m one does for the same
        # heading error (pure pursuit: κ = 2 sin α / L), so the lateral-acceleration cap
        # no longer halves the speed on every small correction of the trot's drift.
        self.follower_fast = PathFollower(
            FollowerConfig(top_speed=top_speed, top_yaw_rate=top_yaw_rate,
                           slow_radius=0.2, goal_tolerance=1.0, turn_in_place=np.deg2rad(75),
                           lookahead=2.0)
        )
        self.follower = self.follower_precise
        self.progress = ProgressChecker()
        self.escape = Escape()
        self.goal_check = GoalChecker()
        self.obstacle_ahead = ObstacleAhead((own, share.merged))
        self.ground_cost = GroundCost(own)
        self.fan = ObstacleFan(own, top_yaw_rate)
        self.turn_clearance = TurnClearance(own)
        self.movers = MoverAvoidance(top_yaw_rate)
        self.lateral_cap = LateralCap()
        #: (xmin, ymin, xmax, ymax, speed) rows: within one, or 0.5 m ahead inside one,
        #: the forward speed is capped (door sills, cable ramps; set by the agent).
        self.slow_zones = np.zeros((0, 5))
        #: Close quarters (:meth:`close_quarters`): a turn left in place by the avoidance goes
        #: through the turn guard again.
        self.guard_left_turns = False
        self._doorway_goal: tuple[float, float] | None = None
        self._doorway_retry = -math.inf
        self._path_goal: tuple[float, float] | None = None
        self._path_t = -math.inf
        #: Times the robot found itself stuck and backed out (for logs and tests).
        self.stuck_events = 0

    @property
    def detours(self) -> int:
        """Detours planned round other robots."""
        return self.movers.detours

    def close_quarters(self, guard_m: float) -> None:
        """Indoor missions: the turn guard widened to ``guard_m`` against other robots with
        no turn while one is in the sweep, a robot ahead that no speed keeps clear of met
        standing, and a turn left in place by the avoidance guarded again (§2.1)."""
        self.turn_clearance.movers_m = guard_m
        self.turn_clearance.hold_turn_near_movers = True
        self.movers.stop_when_boxed = True
        self.guard_left_turns = True

    def use_follower(self, precise: bool) -> None:
        """Stop precisely at goals (``precise``) or flow through them (exploration)."""
        self.follower = self.follower_precise if precise else self.follower_fast

    def see_movers(self, movers: np.ndarray, now: float | None = None) -> None:
        """The lidar's latest returns from moving things near the robot, (N, 2).

        Returns seen in the last ``MOVER_MEMORY_S`` count too: a robot that comes within
        the lidar's blind zone drops out of the scan (the Husky, 0.46 m from a turning
        ANYmal, saw it vanish at 0.23 m, drove on under it and ANYmal fell; ESRIC seed 3).
        """
        if now is None:
            self.movers.movers = movers
            return
        self._mover_log = [(t, m) for t, m in getattr(self, "_mover_log", [])
                           if now - t < MOVER_MEMORY_S]
        if movers is not None and len(movers):
            self._mover_log.append((now, movers))
        seen = [m for _t, m in self._mover_log]
        self.movers.movers = np.concatenate(seen) if seen else movers

    def see_tracks(self, tracks: np.ndarray | None) -> None:
        """The tracked robots of this decision, rows (x, y, vx, vy) (None: no tracker).

        They also stand in the turn guard's sweep, by the point of each body nearest this
        robot: the lidar's returns of them are up to a second old.
        """
        self.movers.tracks = None if tracks is None else np.asarray(tracks, dtype=np.float64)

    def reset(self) -> None:
        """Drop the path (the goal ended, or is to be planned afresh)."""
        self.follower.clear()
        self._path_goal = None

    def keep_outs(self, now: float) -> np.ndarray | None:
        """Discs the driven path must avoid now: recent traps, a robot being detoured."""
        discs = self.escape.discs(now)
        discs.extend(self.movers.discs(now))
        return np.array(discs, dtype=np.float64) if discs else None

    def navigate(self, obs: Observation, goal: tuple[float, float], tol: float
                 ) -> tuple[Command, NavStatus]:
        """Velocity goal toward ``goal``, and how it goes (:class:`NavStatus`)."""
        now = obs.now
        xy = np.array([obs.x, obs.y])
        if self.escape.active(now):
            return self._escape_command(obs), NavStatus.ESCAPING
        if self.progress.stuck(now, xy):
            # Back out, keep the spot out of paths for a while, and let the caller give up.
            self.escape.start(now, xy)
            self.reset()
            self.stuck_events += 1
            self.on_event(now, "stuck", f"{self.name} made no headway for {STUCK_AFTER_S:.0f} s at "
                          f"({xy[0]:.1f}, {xy[1]:.1f}): backs out, avoids the spot")
            return self._escape_command(obs), NavStatus.STUCK
        if self.goal_check.reached(obs, goal, tol):
            self.reset()
            return Command(), NavStatus.ARRIVED
        stale = self._path_goal != goal or now - self._path_t > REPLAN_AFTER_S
        if not stale and self.follower.path is not None and self.obstacle_ahead(self.follower.path, xy):
            # An obstacle now lies on the path: the cost map is rebuilt, the path replanned.
            self.share.refresh_local()
            self.path_cost.invalidate()
            stale = True
        if stale or self.follower.path is None:
            path = self.path_cost.plan(xy, np.asarray(goal, float), keep_out=self.keep_outs(now))
            self._path_t = now
            if path is None:
                return Command(), NavStatus.BLOCKED
            if self._path_goal != goal:
                self.follower.set_path(path, now)
            else:
                # Same goal, fresher map: keep the follower's progress clock running.
                self.follower.update_path(path)
            self._path_goal = goal
        c = self.follower.step(now, xy, obs.yaw, self.ground_cost(xy, obs.yaw))
        if c.status == "blocked":
            return Command(), NavStatus.BLOCKED
        if c.status == "reached":
            return Command(), NavStatus.ARRIVED
        vx, wz = self.fan(obs, xy, goal, c.vx, c.wz)
        pts = self._mover_points(xy)
        vx, vy, wz = self.turn_clearance(obs, xy, vx, c.vy, wz, pts)
        vx, vy, wz, held_by = self.movers.avoid(obs, vx, vy, wz)
        # A walking turn whose walking the avoidance took away is a turn in place: guarded
        # too (ENRICH seed 3 at 498-504 s: Spot, held by the Husky 0.6-0.8 m off, kept
        # turning at 0.6 rad/s beside it, its legs met the Husky's corner and it fell).
        # Indoors only (close quarters): outdoors it slowed ESRIC (paper seed 4 582 → 883 s).
        if self.guard_left_turns:
            guarded = self.turn_clearance(obs, xy, vx, vy, wz, pts)
            if guarded != (vx, vy, wz):
                vx, vy, wz, _ = self.movers.avoid(obs, *guarded)
        if self.movers.held(now, held_by):
            self._detour(now, xy, goal, held_by)
        vx = self.lateral_cap(vx, wz)
        if len(self.slow_zones):
            vx = self._slow_zone_cap(obs, xy, vx)
        return Command(vx, vy, wz), NavStatus.MOVING

    def clear_doorway(self, obs: Observation) -> Command:
        """What an idle robot does: nothing, unless it stands within ``DOORWAY_CLEAR_M`` of
        a doorway's (or ramp's) slow zone; then it walks out of it, across the zone's
        narrow axis to the side it stands on. A robot whose messages left as its link came
        back in a doorway stood there, and the next robot's way to mission control's
        coverage ended stuck behind it (ENRICH seed 1's drain, 23 messages left queued).
        """
        if not len(self.slow_zones) or obs.now < self._doorway_retry:
            return Command()
        boxes = doorway_boxes(self.slow_zones)
        xy = np.array([obs.x, obs.y])
        inside = points_in_boxes(xy[None, :], boxes)[0]
        if not inside.any():
            if self._doorway_goal is not None:
                self._doorway_goal = None
                self.reset()
            return Command()
        if self._doorway_goal is None:
            b = boxes[int(np.flatnonzero(inside)[0])]
            cx, cy = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2
            if b[2] - b[0] < b[3] - b[1]:  # a doorway in a wall along y: out along x
                side = 1.0 if obs.x >= cx else -1.0
                goal = (cx + side * ((b[2] - b[0]) / 2 + 0.3), obs.y)
            else:
                side = 1.0 if obs.y >= cy else -1.0
                goal = (obs.x, cy + side * ((b[3] - b[1]) / 2 + 0.3))
            self._doorway_goal = (float(goal[0]), float(goal[1]))
            self.use_follower(precise=True)
        cmd, status = self.navigate(obs, self._doorway_goal, 0.3)
        if status in (NavStatus.BLOCKED, NavStatus.STUCK, NavStatus.ARRIVED):
            # Arrived (a box's corner), or no way out now: stand, and look again later.
            self._doorway_goal = None
            self._doorway_retry = obs.now + (0.0 if status == NavStatus.ARRIVED else DOORWAY_RETRY_S)
        return cmd

    def _escape_command(self, obs: Observation) -> Command:
        """Backing out, but not into a tracked robot or an obstacle behind."""
        c = self.escape.command()
        if not way_clear(self.own, np.array([obs.x, obs.y]), obs.yaw + math.pi):
            return Command()
        vx, vy, wz, _held = self.movers.avoid(obs, c.vx, c.vy, c.wz)
        return Command(vx, vy, wz)

    def _mover_points(self, xy: np.ndarray) -> np.ndarray | None:
        """Other robots as points for the turn guard: the lidar's returns and, tracked, each
        body's point nearest this robot (a sphere of ``TRACKED_BODY_M``)."""
        m, tr = self.movers.movers, self.movers.tracks
        if tr is None or len(tr) == 0:
            return m
        rel = tr[:, :2] - xy
        d = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
        pts = tr[:, :2] - rel / d[:, None] * np.minimum(TRACKED_BODY_M, 0.9 * d)[:, None]
        return pts if m is None or len(m) == 0 else np.vstack([np.asarray(m, float)[:, :2], pts])

    def _slow_zone_cap(self, obs: Observation, xy: np.ndarray, vx: float) -> float:
        """``vx`` capped by the slow zones the robot is in or about to enter."""
        z = self.slow_zones
        ahead = xy + 0.5 * np.array([math.cos(obs.yaw), math.sin(obs.yaw)])
        for inside in points_in_boxes(np.vstack([xy, ahead]), z):
            if inside.any():
                vx = min(vx, float(z[inside, 4].min()))
        return vx

    def _detour(self, now: float, xy: np.ndarray, goal: tuple[float, float], other: np.ndarray) -> None:
        """Plan round a robot that has held this one back; if there is no way round, the
        blocked-robot logic (give-up after no progress) takes over."""
        g = np.asarray(goal, dtype=np.float64)
        path = keep = None
        for keep in self.movers.detour_discs(xy, goal, other):
            path = self.path_cost.plan(xy, g, keep_out=keep)
            if path is not None:
                break
        if path is None:
            return
        self.follower.update_path(path)
        self._path_t = now
        self.movers.start_detour(now, keep)
        self.on_event(now, "detour", f"{self.name} detours round a robot at "
                      f"({other[0]:.1f}, {other[1]:.1f})")

    def face(self, obs: Observation, point: tuple[float, float]) -> tuple[Command, bool]:
        """Turn in place toward ``point``; True once facing it."""
        err = wrap_angle(math.atan2(point[1] - obs.y, point[0] - obs.x) - obs.yaw)
        if abs(err) < 0.15:
            return Command(), True
        wz = float(np.clip(1.5 * err, -self.top_yaw_rate, self.top_yaw_rate))
        if abs(wz) < 0.3:
            wz = math.copysign(0.3, wz)
        return Command(wz=wz), False
