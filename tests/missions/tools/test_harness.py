"""Point-robot harness: determinism, robot loss, damage, recharge, partitions."""

from __future__ import annotations

import math

from autonomy.agent_sync import NodeConfig
from autonomy.network import LinkParams, periodic_blackouts
from autonomy.tasks import Stage
from missions.tools.benchmarks import esric_scenario
from missions.tools.harness import Fault, Harness, HarnessConfig, RobotSpec, TaskSpec, run

EXP = {"exploration": 10.0}


def test_deterministic_given_seed() -> None:
    a = run(esric_scenario(3, "paper", blackouts=True))
    b = run(esric_scenario(3, "paper", blackouts=True))
    assert a.makespan_s == b.makespan_s and a.completed_at == b.completed_at
    assert a.net == b.net and math.isfinite(a.makespan_s)


def test_coordinated_team_beats_uncoordinated_and_never_duplicates() -> None:
    paper = run(esric_scenario(5, "paper"))
    unco = run(esric_scenario(5, "uncoordinated"))
    assert paper.duplicated_work_s == 0.0 < unco.duplicated_work_s
    assert paper.makespan_s < unco.makespan_s
    assert sum(paper.done_by.values()) == 60


def test_dead_robot_task_taken_over_within_lease_plus_period() -> None:
    node = NodeConfig(lease_s=10.0, plan_period_s=1.0)
    cfg = HarnessConfig(
        robots=[RobotSpec("a", 1.0, EXP, (0.0, 0.0)), RobotSpec("b", 1.0, EXP, (-20.0, 0.0))],
        tasks=[TaskSpec("exploration", 2.0, 0.0, duration=60.0)],
        faults=[Fault("a", 20.0, "die")], node=node, max_time_s=300.0)
    h = Harness(cfg)
    took = None
    while h.now < 300 and not h.mission_done():
        h.step()
        cur = h.bots["b"].node.current_task()
        if 5.0 < h.now < 20.0:
            assert cur is None  # a (nearer) holds the claim; b yielded at the first merge
        if took is None and h.now > 20.0 and cur is not None and cur.id == "mc:1":
            took = h.now
    assert h.completed_at["mc:1"][0] == "b"
    assert took is not None and 20.0 < took <= 20.0 + node.lease_s + node.plan_period_s + 0.5


def test_busy_robots_take_over_a_dead_robots_claim_without_dropping_their_own() -> None:
    # b and c are each working a long task when a dies holding the claim of t2: the
    # takeover must give t2 an owner within lease + one planning period even though no
    # planner is idle, hand it to the robot with the higher utility (b, nearer), and leave
    # both busy robots on their own work until it ends.
    node = NodeConfig(lease_s=10.0, plan_period_s=1.0)
    cfg = HarnessConfig(
        robots=[RobotSpec("a", 1.0, EXP, (0.0, 0.0)), RobotSpec("b", 1.0, EXP, (-10.0, 0.0)),
                RobotSpec("c", 1.0, EXP, (-30.0, 0.0))],
        tasks=[TaskSpec("exploration", -10.0, 1.0, duration=120.0),   # b's own
               TaskSpec("exploration", -30.0, 1.0, duration=120.0),   # c's own
               TaskSpec("exploration", 1.0, 0.0, duration=60.0)],     # a's, then orphaned
        faults=[Fault("a", 20.0, "die")], node=node, max_time_s=600.0)
    h = Harness(cfg)
    owned_at = None
    while h.now < 600 and not h.mission_done():
        h.step()
        if h.now > 20.0 and owned_at is None:
            views = [h.bots[r].node.db.get("mc:3") for r in ("b", "c")]
            if all(v is not None and v.owner == "b" for v in views):
                owned_at = h.now
        if 5.0 < h.now < 100.0:
            assert h.bots["b"].node.current_task().id == "mc:1"  # never drops its own task
            assert h.bots["c"].node.current_task().id == "mc:2"
    assert owned_at is not None and owned_at <= 20.0 + node.lease_s + node.plan_period_s + 1.0
    assert h.completed_at["mc:3"][0] == "b"
    assert h.completed_at["mc:1"][1] < h.completed_at["mc:3"][1]  # own task first, then a's
    assert h.bots["b"].node.takeovers == 1


def test_a_silent_robots_own_recharge_task_is_cancelled_not_left_open() -> None:
    # Nobody else can do a's recharge: when a falls silent the others cancel it (a, if
    # alive, would create a new one), so no claim of the dead robot stays pending.
    node = NodeConfig(lease_s=10.0, plan_period_s=1.0)
    cfg = HarnessConfig(
        robots=[RobotSpec("a", 1.0, {"exploration": 10.0, "recharge": 50.0}, (30.0, 0.0)),
                RobotSpec("b", 1.0, {"exploration": 10.0, "recharge": 0.0}, (5.0, 0.0))],
        tasks=[TaskSpec("recharge", 0.0, 0.0, duration=1.0, params={"robot": "a"}),
               TaskSpec("exploration", 5.0, 5.0, duration=200.0)],
        faults=[Fault("a", 5.0, "die")], node=node, max_time_s=120.0)
    h = Harness(cfg)
    while h.now < 40.0:
        h.step()
    assert h.bots["a"].node.db.get("mc:1").owner == "a"  # a had claimed it before dying
    assert h.bots["b"].node.db.get("mc:1").stage == Stage.CANCELLED


def test_health_drop_hands_tasks_to_healthy_robot() -> None:
    cfg = HarnessConfig(
        robots=[RobotSpec("a", 1.0, EXP, (0.0, 0.0)), RobotSpec("b", 1.0, EXP, (0.0, 3.0))],
        tasks=[TaskSpec("exploration", 20.0, 0.0, duration=1.0)],
        faults=[Fault("a", 2.0, "health", 0.0)], max_time_s=200.0)
    r = run(cfg)
    assert r.completed_at["mc:1"][0] == "b"
    healthy = run(HarnessConfig(cfg.robots, cfg.tasks, max_time_s=200.0))
    assert healthy.completed_at["mc:1"][0] == "a"  # without the fault, a (closer) does it


def test_battery_brings_drained_robot_home() -> None:
    spec = RobotSpec("a", 1.0, {"exploration": 10.0, "recharge": 0.0}, (0.0, 0.0),
                     battery_per_m=0.01)
    cfg = HarnessConfig(robots=[spec],
                        tasks=[TaskSpec("exploration", 25.0, 0.0, duration=1.0),
                               TaskSpec("exploration", 30.0, 5.0, duration=1.0),
                               TaskSpec("exploration", -25.0, 0.0, duration=1.0)],
                        max_time_s=1000.0)
    h = Harness(cfg)
    h.record = True
    while h.now < 1000 and not h.mission_done():
        h.step()
    assert h.mission_done()
    batteries = [b for (_t, _r, _x, _y, b, _c) in h.trace]
    assert min(batteries) > 0.0  # never ran flat
    recharges = [tid for tid, (r, _t) in h.completed_at.items()
                 if h.bots["a"].node.db.get(tid).kind == "recharge"]
    assert recharges  # it went home and charged at least once
    t_home = min(t for tid, (_r, t) in h.completed_at.items() if tid in recharges)
    x, y = next((x, y) for (t, _r, x, y, _b, _c) in h.trace if t >= t_home - 0.5)
    assert math.hypot(x, y) < 1e-6


def test_partitions_converge_with_one_owner_and_nothing_lost() -> None:
    cfg = esric_scenario(2, "paper", blackouts=False)
    cfg.robot_link = LinkParams(latency_s=0.2, bandwidth_Bps=20_000, loss=0.3, duplicate=0.2,
                                jitter_s=0.5, blackouts=periodic_blackouts(30, 30, 5000))
    cfg.signed = True
    h = Harness(cfg)
    while h.now < cfg.max_time_s and not h.mission_done():
        h.step()
    assert h.mission_done()
    assert h.heal()
    dbs = [b.node.db for b in h.bots.values()]
    ids = {t.id for t in dbs[0].tasks}
    assert all({t.id for t in db.tasks} == ids for db in dbs)
    for t in h.mission:
        states = [db.get(t.id) for db in dbs]
        assert all(s.stage == Stage.DONE for s in states)
        assert len({s.owner for s in states}) == 1  # done once, by one robot, everywhere
    reasons = set()
    for b in h.bots.values():
        reasons |= set(b.node.decode_errors)
    assert reasons == {"replay"}  # the network's duplicates caught; every signature verified


def test_duplicated_work_is_measured_under_blackouts() -> None:
    unco = run(esric_scenario(4, "uncoordinated", blackouts=True))
    paper = run(esric_scenario(4, "paper", blackouts=True))
    assert unco.duplicated_work_s > paper.duplicated_work_s


class _NothingReachable:
    """A path provider for which every goal is unreachable (walled in on the map)."""

    def distances(self, start_xy, goals_xy):
        import numpy as np

        return np.full(len(np.asarray(goals_xy).reshape(-1, 2)), np.inf)


def test_unreachable_work_does_not_send_a_robot_home_to_charge_again_and_again() -> None:
    # Work is left but out of reach (not the battery's fault): no recharge task. With the
    # battery as the reason (a far task the reserve rules out) a recharge task is created.
    import numpy as np

    from autonomy.agent_sync import RobotState, TaskNode
    from autonomy.network import SimNetwork
    from autonomy.planner import PaperPlanner
    from autonomy.utility import RobotProfile

    def node(path, battery_per_m):
        net = SimNetwork(LinkParams(), np.random.default_rng(0))
        prof = RobotProfile("a", {"exploration": 10.0, "recharge": 0.0}, battery_per_m=battery_per_m)
        n = TaskNode("a", prof, PaperPlanner(path=path), net.add_node("a", (0.0, 0.0)),
                     NodeConfig(plan_period_s=1.0))
        n.create_task("exploration", (40.0, 0.0))
        return n

    walled = node(_NothingReachable(), 1e-3)
    for k in range(10):
        walled.tick(float(k), RobotState(0.0, 0.0, battery=0.9))
    assert not [t for t in walled.db.tasks if t.kind == "recharge"]
    # 40 m there and back needs 0.8 of a battery: feasible full, not at 0.5 (above the
    # ordinary recharge threshold of 0.3).
    drained = node(None, 0.01)
    for k in range(3):
        drained.tick(float(k), RobotState(0.0, 0.0, battery=0.5))
    assert [t for t in drained.db.tasks if t.kind == "recharge"]


def test_a_reopen_learned_from_a_peer_is_taken_over_too() -> None:
    # Robot a claimed a task and fell silent. b expires the lease first and tells c; c's
    # own expiry then finds nothing to expire (the task is already open in its replica).
    # c, busy with its own task, must still take the orphan over as a reservation instead
    # of leaving it to planners that are busy elsewhere (chaos seed 4: 640 s).
    import numpy as np

    from autonomy.agent_sync import RobotState, TaskNode
    from autonomy.baselines import make_planner
    from autonomy.network import SimNetwork
    from autonomy.taskdb import TaskDB
    from autonomy.utility import RobotProfile

    net = SimNetwork(np.random.default_rng(0))
    a_db = TaskDB("a")
    tid = a_db.create_task("exploration", (5.0, 0.0), {}).id
    assert a_db.claim(tid, 10.0, 0.0, 30.0)
    b = TaskNode("b", RobotProfile("b", {"rock_candidate": 10.0}), make_planner("paper"), net.add_node("b"))
    c = TaskNode("c", RobotProfile("c", EXP), make_planner("paper"), net.add_node("c"))
    for node in (b, c):
        node.db.merge_many([a_db.get(tid).copy()])
    own = c.db.create_task("exploration", (1.0, 0.0), {}).id
    c.tick(1.0, RobotState(0.0, 0.0))
    assert c.current_task() is not None and c.current_task().id == own
    b.tick(31.0, RobotState(9.0, 9.0))  # b expires a's lease (it cannot do the task itself)
    assert b.db.get(tid).owner == "" and b.db.get(tid).stage == Stage.LIVE
    c._receive(b.codec.encode_delta([b.db.get(tid)]), 31.0)
    c.tick(31.0, RobotState(0.5, 0.0))
    t = c.db.get(tid)
    assert t.owner == "c" and tid in c._reserved
    assert c.current_task().id == own  # after its current task, not instead of it
