"""Connectivity mapping, the outbox and return-to-comm: a trip back to good coverage is
chosen only when a message waits and the link is down, and nothing is lost meanwhile."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autonomy.agent import AgentConfig, Observation, RobotAgent
from autonomy.codec import Codec, MsgType
from autonomy.connectivity import (
    ACK_CHANNEL,
    OUTBOX_CHANNEL,
    Comms,
    CommsConfig,
    ConnectivityMap,
    Outbox,
    unwrap,
)
from autonomy.network import LinkParams, SimNetwork
from autonomy.utility import Weights

ARENA = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)])


def test_the_map_keeps_the_mean_reading_per_cell_and_finds_the_nearest_good_one() -> None:
    m = ConnectivityMap((0, 0, 20, 20), 1.0)
    m.record(2.2, 10.4, 0.8)
    m.record(2.7, 10.9, 0.6)
    m.record(15.5, 10.5, 0.0)
    m.record(12.5, 3.5, 0.9)
    assert m.quality_at(2.5, 10.5) == 0.7
    assert math.isnan(m.quality_at(8.0, 8.0))
    assert m.nearest_good(14.0, 10.0, 0.3) == (12.5, 3.5)  # straight line
    # By path cost: the wall between here and (12.5, 3.5) makes it the farther one.
    far = lambda s, g: np.where(g[:, 1] < 5, np.inf, np.hypot(g[:, 0] - s[0], g[:, 1] - s[1]))  # noqa: E731
    # The comm point is where in the cell the link was good (quality-weighted readings).
    assert m.nearest_good(14.0, 10.0, 0.3, far) == pytest.approx(
        ((0.8 * 2.2 + 0.6 * 2.7) / 1.4, (0.8 * 10.4 + 0.6 * 10.9) / 1.4))
    assert m.nearest_good(14.0, 10.0, 0.95) is None


def test_a_cell_across_a_doorway_sends_the_robot_to_its_covered_side() -> None:
    # Cell [7, 8) x [1, 2): readings at x < 7.4 inside the covered room, good; at x > 7.6,
    # in the doorway, none. Its mean is still good; its centre (7.5) is in the doorway.
    m = ConnectivityMap((0, 0, 20, 20), 1.0)
    for x in (7.1, 7.2, 7.3):
        m.record(x, 1.5, 0.9)
    for x in (7.7, 7.9):
        m.record(x, 1.5, 0.0)
    assert m.quality_at(7.5, 1.5) > 0.3
    x, y = m.nearest_good(12.0, 1.5, 0.3)
    assert x == pytest.approx(7.2) and y == pytest.approx(1.5)


def test_the_outbox_resends_until_acknowledged_and_never_drops() -> None:
    box = Outbox()
    a = box.put("result", b"a", 0.0, dead=True)
    b = box.put("result", b"b", 1.0, dead=False)
    assert [m.seq for m in box.due(2.0, 10.0)] == [a.seq, b.seq]
    assert box.due(5.0, 10.0) == []  # sent, not yet due again
    assert [m.seq for m in box.due(12.0, 10.0)] == [a.seq, b.seq]
    assert box.ack([a.seq, a.seq]) == 1
    assert [m.seq for m in box.waiting] == [b.seq]
    box.lost_link()
    assert [m.seq for m in box.due(12.5, 10.0)] == [b.seq]  # at once after an outage


def test_a_trip_is_needed_only_when_a_message_waits_and_the_link_is_down() -> None:
    c = Comms(CommsConfig(max_wait_s=30.0), (0, 0, 20, 20))
    c.observe(5.0, 5.0, 0.0)
    assert not c.needs_trip(100.0)  # link down, nothing waits
    c.put("result", b"x", 100.0)
    assert not c.needs_trip(120.0)  # waits, but not too long yet
    assert c.needs_trip(131.0)  # waits too long, link down
    c.observe(5.0, 5.0, 0.9)
    assert not c.needs_trip(131.0)  # link up: it just sends
    c.observe(5.0, 5.0, 0.0)
    c.put("image", b"y", 132.0, urgent=True)
    assert c.needs_trip(132.0)  # an urgent message at once


# ---------------------------------------------------------------------- the point robot


def _flat_scan() -> np.ndarray:
    g = np.arange(0.1, 20.0, 0.1)
    xx, yy = np.meshgrid(g, g)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


def _agent(net: SimNetwork) -> RobotAgent:
    cfg = AgentConfig("husky", top_speed=1.0, top_yaw_rate=1.0,
                      type_values={"return_to_comm": 60.0}, weights=Weights(), base=(1.0, 1.0),
                      arena=ARENA, map_bounds=(0, 0, 20, 20), explorer=False, detect_rocks=False,
                      task_sources=("return_to_comm",), behaviours={"return_to_comm": "return_to_comm"},
                      comms=CommsConfig(max_wait_s=20.0, good_quality=0.3))
    return RobotAgent(cfg, net.add_node("husky", (2.0, 10.0)))


def _link(x: float) -> float:
    """Coverage only west of x = 5 (mission control's room)."""
    return 0.9 if x < 5.0 else 0.0


def _outbox_frames(raw: list[tuple[str, bytes]]) -> list[tuple[dict, str, bytes]]:
    codec = Codec("mc")
    out = []
    for _src, data in raw:
        m = codec.decode(data)
        if m.type == MsgType.APP and m.payload[0] == OUTBOX_CHANNEL:
            out.append(unwrap(m.payload[1]))
    return out


def test_the_robot_goes_back_to_coverage_only_when_a_message_waits_and_the_link_is_down() -> None:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0, bandwidth_Bps=1e6),
                     LinkParams(latency_s=0.0, bandwidth_Bps=1e6))
    mc = net.add_node("mc", (1.0, 10.0))
    a = _agent(net)
    x, y, yaw, dt = 2.0, 10.0, 0.0, 0.25
    doing: list[str | None] = []
    times: list[float] = []
    arrivals: list[tuple[float, float]] = []  # (time, robot x) of outbox frames at mc

    def tick(now: float, first: bool = False) -> None:
        nonlocal x, y, yaw
        obs = Observation(now, x, y, yaw, scan_points=_flat_scan() if first else None,
                          sensor_origin=np.array([x, y, 0.5]) if first else None, link=_link(x))
        a.perceive(obs)
        if first:
            a.share.refresh_local()
        cmd = a.decide(obs)
        net.advance(now)
        arrivals.extend((now, x) for _ in _outbox_frames(mc.receive()))
        ex = a.execution
        doing.append(ex.task.kind if ex is not None else None)
        times.append(now)
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt

    # In coverage first (its map learns the west side is good), then away east.
    for k in range(8):
        tick(k * dt, first=(k == 0))
    x, t = 15.0, 2.0
    for _ in range(100):  # 25 s without a link and nothing to send: no trip
        tick(t)
        t += dt
    assert set(doing) == {None}
    a.send_to_mc("result", b'{"kind": "test"}', t)
    queued = t
    for _ in range(60):  # 15 s: it waits, not yet too long (max_wait 20 s): no trip
        tick(t)
        t += dt
    assert "return_to_comm" not in doing and x > 14.0 and arrivals == []
    for _ in range(400):
        tick(t)
        t += dt
        if arrivals:
            break
    assert "return_to_comm" in doing
    started = times[doing.index("return_to_comm")]
    assert 20.0 <= started - queued <= 21.0  # chosen once the message waited too long
    # It was sent only once the robot was back in coverage, not from the dead zone.
    assert arrivals and all(xr < 5.0 for _t, xr in arrivals)
    tasks = [tk for tk in a.node.db.tasks if tk.kind == "return_to_comm"]
    assert len(tasks) == 1 and tasks[0].params["robot"] == "husky" and tasks[0].x < 5.0


def test_mission_controls_ack_empties_the_outbox_and_the_trip_ends() -> None:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0, bandwidth_Bps=1e6),
                     LinkParams(latency_s=0.0, bandwidth_Bps=1e6))
    mc = net.add_node("mc", (1.0, 10.0))
    a = _agent(net)
    a.comms.observe(2.0, 10.0, 0.9)
    a.comms.observe(15.0, 10.0, 0.0)
    a.send_to_mc("result", b"r", 0.0)
    assert a.comms.outbox.waiting[0].dead
    a.decide(Observation(0.5, 15.0, 10.0, 0.0, link=0.0))
    net.advance(0.5)
    assert _outbox_frames(mc.receive()) == []  # no link: nothing leaves, nothing is lost
    assert len(a.comms.outbox.waiting) == 1
    a.decide(Observation(1.0, 2.0, 10.0, 0.0, link=0.9))  # back in coverage
    net.advance(1.0)
    (head, inner, body), = _outbox_frames(mc.receive())
    assert (inner, body, head["dead"]) == ("result", b"r", True)
    # Mission control's acknowledgement reaches the robot: nothing waits any more.
    a.node.app_inbox.append(("mc", ACK_CHANNEL, json.dumps([head["seq"]]).encode()))
    a.perceive(Observation(1.5, 2.0, 10.0, 0.0, link=0.9))
    assert a.comms.outbox.waiting == []


def test_the_comm_point_lies_inside_the_covered_room_and_off_others_points() -> None:
    m = ConnectivityMap((0, 0, 20, 20), 1.0)
    for ix in range(8):  # an 8 x 8 m covered room ...
        for iy in range(8):
            m.record(ix + 0.5, iy + 0.5, 1.0)
    for ix in range(8, 14):  # ... and a corridor east of its door with no link
        m.record(ix + 0.5, 1.5, 0.0)
    near_door = m.nearest_good(12.0, 1.5, 0.3)
    assert near_door == (7.5, 1.5)  # the doorway itself: where a waiting robot blocks
    inside = m.nearest_good(12.0, 1.5, 0.3, interior_m=2.0)
    assert inside == (5.5, 2.5)  # 2 m of good cells round it
    other = m.nearest_good(12.0, 1.5, 0.3, interior_m=2.0, avoid=[inside])
    assert other is not None and math.dist(other, inside) >= 1.5


def test_a_robot_short_of_the_link_drives_on_to_the_comm_point_until_it_is_up() -> None:
    # Coverage ends 0.1 m past the comm point (readings at x = 4.5, link only west of
    # x = 4.6): within ARRIVE_M (0.5 m) of the point, coming from the east, the robot is
    # still outside it. It must drive on until its radio reports the link, and send from
    # there — not hold where it stopped, with nothing sent.
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0, bandwidth_Bps=1e6),
                     LinkParams(latency_s=0.0, bandwidth_Bps=1e6))
    mc = net.add_node("mc", (1.0, 10.0))
    a = _agent(net)
    x, y, yaw, dt = 4.5, 10.0, 0.0, 0.25
    arrivals: list[float] = []  # robot x when outbox frames reached mission control

    def link(px: float) -> float:
        return 0.9 if px < 4.6 else 0.0

    def tick(now: float, first: bool = False) -> None:
        nonlocal x, y, yaw
        obs = Observation(now, x, y, yaw, scan_points=_flat_scan() if first else None,
                          sensor_origin=np.array([x, y, 0.5]) if first else None, link=link(x))
        a.perceive(obs)
        if first:
            a.share.refresh_local()
        cmd = a.decide(obs)
        net.advance(now)
        arrivals.extend(x for _ in _outbox_frames(mc.receive()))
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt

    tick(0.0, first=True)  # the map learns the link at the comm point
    x, t = 15.0, 1.0
    a.send_to_mc("result", b'{"kind": "test"}', t)
    for _ in range(400):  # 100 s: the trip starts after max_wait (20 s)
        tick(t)
        t += dt
        if arrivals:
            break
    assert arrivals, f"nothing reached mission control; the robot stopped at x = {x:.2f}"
    assert all(xr < 4.6 for xr in arrivals)


def test_a_strip_of_good_readings_gives_a_comm_point_away_from_the_doorway() -> None:
    # A robot that only drove in along y = 1.5 measured a strip: no cell has good cells
    # all round it. The comm point is then 2 m from the nearest cell measured bad, not
    # the good cell next to the doorway.
    m = ConnectivityMap((0, 0, 20, 20), 1.0)
    for ix in range(14):
        m.record(ix + 0.5, 1.5, 1.0 if ix < 8 else 0.0)
    p = m.nearest_good(12.0, 1.5, 0.3, interior_m=2.0)
    assert p == (6.5, 1.5)  # its cell 2 m from the first bad one (x 8-9)


def test_no_comm_point_in_a_doorway_while_another_place_is_good() -> None:
    m = ConnectivityMap((0, 0, 20, 20), 1.0)
    for ix in range(8):
        for iy in range(4):  # a 4 m strip of coverage, its east end at the doorway (x = 8)
            m.record(ix + 0.5, iy + 0.5, 1.0)
    door = np.array([[6.2, 0.0, 9.8, 4.0]])  # the sill's slow zone, grown by 1 m
    assert m.nearest_good(12.0, 1.5, 0.3) == (7.5, 1.5)
    p = m.nearest_good(12.0, 1.5, 0.3, keep_clear=door)
    assert p is not None and p[0] < 6.2
    # Nothing outside the zone: the zone's own points stay (a trip somewhere beats none).
    assert m.nearest_good(12.0, 1.5, 0.3, keep_clear=np.array([[0.0, 0.0, 9.0, 4.0]])) is not None


def _urgent_in_the_dead_zone():
    """An agent at (15, 10) with no link, an urgent message waiting, its map good west of
    x = 5 and dead along y = 10.5 east of it."""
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0, bandwidth_Bps=1e6),
                     LinkParams(latency_s=0.0, bandwidth_Bps=1e6))
    net.add_node("mc", (1.0, 10.0))
    a = _agent(net)
    for ix in range(5):
        for iy in range(20):
            a.comms.observe(ix + 0.5, iy + 0.5, 0.9)
    for ix in range(5, 20):
        a.comms.observe(ix + 0.5, 10.5, 0.0)
    a.perceive(Observation(0.0, 15.0, 10.0, 0.0, scan_points=_flat_scan(),
                           sensor_origin=np.array([15.0, 10.0, 0.5]), link=0.0))
    a.share.refresh_local()
    a.send_to_mc("result", b"r", 0.0)
    a.comms.outbox.waiting[0].urgent = True
    return a


def test_a_trip_whose_comm_point_another_robot_stands_on_goes_elsewhere() -> None:
    # The drain of ENRICH seed 1: two robots that had delivered stood at the comm points by
    # the entry doorway, and the third, sent to a point 0.75 m from them, was stuck behind
    # them until the drain ended. Seeing a robot stand on its point, it takes another.
    a = _urgent_in_the_dead_zone()
    a.decide(Observation(0.5, 15.0, 10.0, 0.0, link=0.0, tracks=np.zeros((0, 4))))
    trip = [t for t in a.node.db.tasks if t.kind == "return_to_comm" and t.stage.name == "LIVE"]
    assert len(trip) == 1
    first = (trip[0].x, trip[0].y)
    # Another robot now stands 0.5 m from that point, and this one sees it.
    standing = np.array([[first[0] + 0.5, first[1], 0.0, 0.0]])
    a.decide(Observation(1.0, 8.0, 10.0, math.pi, link=0.0, tracks=standing))
    live = [t for t in a.node.db.tasks if t.kind == "return_to_comm" and t.stage.name == "LIVE"]
    assert len(live) == 1 and live[0].id != trip[0].id
    assert math.dist((live[0].x, live[0].y), standing[0, :2]) >= 1.3
    # A robot only walking past the point (1 m/s) takes nothing.
    passing = np.array([[live[0].x + 0.5, live[0].y, 1.0, 0.0]])
    a.decide(Observation(1.5, 8.0, 10.0, math.pi, link=0.0, tracks=passing))
    again = [t for t in a.node.db.tasks if t.kind == "return_to_comm" and t.stage.name == "LIVE"]
    assert [t.id for t in again] == [live[0].id]


def test_a_trip_given_up_on_the_way_is_replaced_at_once() -> None:
    # ENRICH seed 4: robots stuck on their way out of the vault gave their trips up; the
    # given-up point is avoided for 180 s, and the reserved trip, kept LIVE, stopped the
    # robot from making another: Spot stood idle in the dead zone 180 s with 5 messages.
    a = _urgent_in_the_dead_zone()
    a.decide(Observation(0.5, 15.0, 10.0, 0.0, link=0.0))
    a.decide(Observation(0.75, 15.0, 10.0, 0.0, link=0.0))
    assert a.execution is not None and a.execution.task.kind == "return_to_comm"
    first = a.execution.task
    a.give_up(1.0, "stuck")
    assert a.execution is None
    a.decide(Observation(1.25, 14.0, 10.0, 0.0, link=0.0))
    live = [t for t in a.node.db.tasks if t.kind == "return_to_comm" and t.stage.name == "LIVE"]
    assert [t.id for t in live] != [first.id] and len(live) == 1
    assert math.dist((live[0].x, live[0].y), (first.x, first.y)) >= 0.3
    assert live[0].x < 5.0  # still in the covered room
    a.decide(Observation(1.5, 14.0, 10.0, 0.0, link=0.0))
    assert a.execution is not None and a.execution.task.id == live[0].id
