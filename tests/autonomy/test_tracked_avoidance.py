"""Avoidance of tracked robots: two robots at speed, each seeing the other at decision rate.

Two point robots integrate their agents' velocity goals at 4 Hz (the decision rate), on a
flat, fully observed square. Each observation carries the other robot as the tracker
reports it (position and velocity, ``Observation.tracks``); no lidar returns of it, so
only the tracker can keep them apart. The reference is the same scene without tracks: the
lidar's 1 Hz returns are what let robots closing at 2 m/s run into each other.
"""

from __future__ import annotations

import math

import numpy as np

from autonomy.agent import AgentConfig, Observation, RobotAgent
from autonomy.navigator import TRACK_CLEAR_M, NavStatus
from autonomy.network import LinkParams, SimNetwork
from autonomy.utility import Weights


def _agent(name: str, start: tuple[float, float], top_speed: float) -> RobotAgent:
    arena = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)])
    cfg = AgentConfig(name, top_speed=top_speed, top_yaw_rate=1.0,
                      type_values={"exploration": 30.0}, weights=Weights(), base=(1.0, 1.0),
                      arena=arena, map_bounds=(0, 0, 20, 20), explorer=False, detect_rocks=False)
    net = SimNetwork(LinkParams(), np.random.default_rng(0))
    return RobotAgent(cfg, net.add_node(name, start))


def _flat_scan() -> np.ndarray:
    g = np.arange(0.1, 20.0, 0.1)
    xx, yy = np.meshgrid(g, g)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


def _meet(starts: list[tuple[float, float, float]], goals: list[tuple[float, float]],
          speeds: list[float], tracked: bool, seconds: float = 40.0
          ) -> tuple[list[bool], float]:
    """Drive robots to their goals; (arrived per robot, closest centre-to-centre approach)."""
    agents = [_agent(f"r{i}", s[:2], v) for i, (s, v) in enumerate(zip(starts, speeds, strict=True))]
    state = [list(s) for s in starts]
    vel = [np.zeros(2) for _ in starts]
    arrived = [False] * len(agents)
    pts, dt = _flat_scan(), 0.25
    closest = math.inf
    for k in range(int(seconds / dt)):
        now = k * dt
        for i, a in enumerate(agents):
            x, y, yaw = state[i]
            others = [j for j in range(len(agents)) if j != i]
            tracks = np.array([[state[j][0], state[j][1], *vel[j]] for j in others])
            obs = Observation(now, x, y, yaw, scan_points=pts if k == 0 else None,
                              sensor_origin=np.array([x, y, 0.5]) if k == 0 else None,
                              tracks=tracks if tracked else None)
            a.perceive(obs)
            if k == 0:
                a.share.refresh_local()
            a.path_cost.now = now
            a.navigator.see_tracks(obs.tracks)
            if arrived[i]:
                vel[i] = np.zeros(2)
                continue
            cmd, status = a.navigator.navigate(obs, goals[i], 0.3)
            if status == NavStatus.ARRIVED:
                arrived[i] = True
                vel[i] = np.zeros(2)
                continue
            yaw += cmd.wz * dt
            v = np.array([cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw),
                          cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)])
            state[i] = [x + v[0] * dt, y + v[1] * dt, yaw]
            vel[i] = v
        for i in range(len(agents)):
            for j in range(i + 1, len(agents)):
                closest = min(closest, math.dist(state[i][:2], state[j][:2]))
        if all(arrived):
            break
    return arrived, closest


def test_two_robots_meeting_head_on_at_speed_keep_apart_and_both_arrive() -> None:
    starts = [(2.0, 10.0, 0.0), (18.0, 10.0, math.pi)]
    goals = [(17.0, 10.0), (3.0, 10.0)]
    arrived, closest = _meet(starts, goals, [1.5, 1.0], tracked=True)
    assert all(arrived)
    assert closest >= TRACK_CLEAR_M - 0.25  # never nearer than the clearance, less a step's drift
    _arrived, without = _meet(starts, goals, [1.5, 1.0], tracked=False)
    assert without < 0.5  # the reference: with neither tracks nor lidar returns they collide


def test_a_robot_crossing_at_speed_is_let_by() -> None:
    # One robot runs north across the other's eastward line; they would meet at (10, 10).
    starts = [(4.0, 10.0, 0.0), (10.0, 4.0, math.pi / 2)]
    goals = [(17.0, 10.0), (10.0, 17.0)]
    arrived, closest = _meet(starts, goals, [1.5, 1.5], tracked=True)
    assert all(arrived)
    assert closest >= TRACK_CLEAR_M - 0.25
    _arrived, without = _meet(starts, goals, [1.5, 1.5], tracked=False)
    assert without < 0.5


def test_a_robot_standing_at_a_goal_stops_the_other_short_of_it() -> None:
    # The second robot stands still (its goal is where it stands); the first is sent to a
    # point 0.3 m from it (the Husky's stand-off under a standing Spot, ESRIC greedy seed 2).
    starts = [(2.0, 10.0, 0.0), (12.0, 10.0, 0.0)]
    goals = [(11.7, 10.0), (12.0, 10.0)]
    arrived, closest = _meet(starts, goals, [1.0, 1.0], tracked=True, seconds=20.0)
    assert not arrived[0]
    assert closest >= TRACK_CLEAR_M - 0.25


def test_backing_out_and_stepping_aside_stop_short_of_a_tracked_robot() -> None:
    # ENRICH seed 3 at 541-546 s: Spot, backing out of a stuck spot and stepping aside,
    # walked over the parked Husky and fell. Robot at the origin heading +x.
    from autonomy.navigator import MoverAvoidance

    m = MoverAvoidance(top_yaw_rate=1.0)
    obs = Observation(0.0, 0.0, 0.0, 0.0)
    m.tracks = np.array([[-1.0, 0.0, 0.0, 0.0]])  # parked behind
    vx, vy, _wz, held = m.avoid(obs, -0.3, 0.0, 0.0)
    assert vx == 0.0 and held is None  # no backing into it, and backing never holds
    assert m.avoid(obs, 0.5, 0.0, 0.0)[0] == 0.5  # forward, away from it: untouched
    m.tracks = np.array([[0.0, 1.0, 0.0, 0.0]])  # standing on the left
    assert m.avoid(obs, 0.0, 0.3, 0.0)[1] == 0.0  # no sidestep into it
    assert m.avoid(obs, 0.0, -0.3, 0.0)[1] == -0.3  # away from it: untouched
    # Without a tracker (lidar returns only) backing is not checked, as before.
    m.tracks = None
    assert m.avoid(obs, -0.3, 0.0, 0.0)[0] == -0.3


def test_a_robot_being_pushed_is_not_pushed_on() -> None:
    # ENRICH seed 3 at 558 s: the Husky drove on into Spot 0.6 m ahead, whose tracked
    # velocity was the push itself (the same as the Husky's), and pressed it into a wall.
    from autonomy.navigator import MoverAvoidance

    m = MoverAvoidance(top_yaw_rate=1.0)
    obs = Observation(0.0, 0.0, 0.0, 0.0)
    m.tracks = np.array([[0.6, 0.0, 0.5, 0.0]])  # just ahead, moving on as fast as we ask
    vx, _vy, _wz, held = m.avoid(obs, 0.5, 0.0, 0.0)
    assert vx == 0.0 and held is not None  # stopped, and held by it (a detour follows)
    # Farther than the clearance a leader moving on is followed at full speed.
    m.tracks = np.array([[TRACK_CLEAR_M + 0.3, 0.0, 0.5, 0.0]])
    assert m.avoid(obs, 0.5, 0.0, 0.0)[0] == 0.5
    # Near, but moving off to the side of one that walks away: passing on is allowed.
    m.tracks = np.array([[0.0, 0.8, 0.0, 0.5]])
    assert m.avoid(obs, 0.5, 0.0, 0.0)[0] == 0.5


def test_backing_out_stops_short_of_a_wall_behind() -> None:
    # The escape's backing is not path-planned: it is checked on the robot's own map.
    a = _agent("r0", (10.0, 10.0), 1.0)
    nav = a.navigator
    g = nav.own
    xs = g.spec.origin[0] + (np.arange(g.spec.shape[1]) + 0.5) * g.spec.resolution
    g.cost[:] = 1.0
    obs = Observation(0.0, 10.0, 10.0, 0.0)  # facing +x
    assert nav._escape_command(obs).vx < 0  # open ground behind: backs out
    g.cost[:, xs < 9.5] = np.inf  # a wall 0.5 m behind
    assert nav._escape_command(obs).vx == 0.0


def test_a_walking_turn_stopped_by_a_tracked_robot_is_guarded_as_a_turn_in_place() -> None:
    # ENRICH seed 3 at 498-504 s: Spot, held by the Husky 0.6-0.8 m ahead, kept turning at
    # 0.6 rad/s beside it (the avoidance took the walking away, the turn stayed), its legs
    # met the Husky's corner and it fell.
    from autonomy.navigator import TurnClearance

    a = _agent("r0", (10.0, 10.0), 1.5)
    a.perceive(Observation(0.0, 10.0, 10.0, 0.0, scan_points=_flat_scan(),
                           sensor_origin=np.array([10.0, 10.0, 0.5])))
    a.share.refresh_local()
    nav, obs = a.navigator, Observation(0.0, 10.0, 10.0, 0.0)
    nav.close_quarters(1.0)  # indoors (what indoor.turn_guard_m sets)
    free, _ = nav.navigate(obs, (13.0, 11.0), 0.3)
    assert free.vx > 0.35 and abs(free.wz) >= 0.9  # a walking turn: not the guard's business
    nav.reset()
    nav.see_tracks(np.array([[10.75, 10.0, 0.0, 0.0]]))  # a robot standing just ahead
    held, _ = nav.navigate(obs, (13.0, 11.0), 0.3)
    assert abs(held.wz) <= TurnClearance.KEEP_WZ  # no fast turn beside it
    assert held.vx <= 0.0  # and no walking into it
    # Outdoors the second pass is off (it slowed ESRIC): the turn goes on, the walk does not.
    nav.reset()
    nav.guard_left_turns = False
    outdoors, _ = nav.navigate(obs, (13.0, 11.0), 0.3)
    assert outdoors.vx == 0.0 and abs(outdoors.wz) >= 0.9


def test_a_robot_coming_head_on_too_near_to_keep_clear_is_met_standing() -> None:
    # ENRICH seed 3 at 248 s: Spot came at the Husky at 0.65 m/s, 0.76 m off; every speed was
    # a collision and full speed "passed farthest": the Husky drove into Spot and rolled it.
    from autonomy.navigator import MoverAvoidance

    m = MoverAvoidance(top_yaw_rate=1.0)
    obs = Observation(0.0, 0.0, 0.0, 0.0)
    m.tracks = np.array([[0.72, 0.26, -0.65, -0.18]])
    assert m.avoid(obs, 0.56, 0.0, 0.0)[0] > 0.0  # outdoors: the farthest pass, as before
    m.stop_when_boxed = True  # indoors (close quarters)
    vx, _vy, _wz, held = m.avoid(obs, 0.56, 0.0, 0.0)
    assert vx == 0.0 and held is not None
    # One closing from behind faster than this robot walks: it goes on, as before.
    m.tracks = np.array([[-0.8, 0.0, 1.5, 0.0]])
    assert m.avoid(obs, 0.5, 0.0, 0.0)[0] > 0.0
