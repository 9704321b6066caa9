"""Planner: filter == exhaustive, optimality vs bids, hysteresis, look-ahead, baselines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.baselines import OracleCoordinator, make_planner, planner_names
from autonomy.planner import EstState, PaperPlanner, PlanContext
from autonomy.taskdb import TaskDB
from autonomy.utility import (
    ConsumptionEstimator,
    EuclideanPathCost,
    RobotProfile,
    Weights,
    battery_pull,
    u_battery,
)

KINDS = {"exploration": 10.0, "rock_candidate": 6.0, "ground_analysis": 14.0}


class DetourPathCost:
    """Path length = Euclidean × a per-goal factor ≥ 1 (deterministic): a stand-in for a
    grid planner whose paths bend around obstacles."""

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def distances(self, start, goals: np.ndarray) -> np.ndarray:
        e = EuclideanPathCost().distances(start, goals)
        f = 1.0 + (np.abs(np.sin(goals[:, 0] * 12.9898 + goals[:, 1] * 78.233 + self.seed))
                   * 1.5)
        return e * f


def _db(rng: np.random.Generator, n: int, robot: str = "r0") -> TaskDB:
    src = TaskDB("mc")
    kinds = list(KINDS) + ["rock_analysis"]
    for _ in range(n):
        src.create_task(kinds[int(rng.integers(len(kinds)))],
                        tuple(np.round(rng.uniform(-30, 30, 2), 1)),
                        duration=float(rng.integers(0, 10)))
    db = TaskDB(robot)
    db.merge_many(src.tasks)
    return db


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6), st.integers(1, 60), st.integers(1, 4), st.booleans(),
       st.sampled_from(["zero", "min_bid"]))
def test_filter_equals_exhaustive(seed, n, depth, battery_model, floor) -> None:
    rng = np.random.default_rng(seed)
    db = _db(rng, n)
    ids = db.ids()
    for i in rng.choice(n, n // 4, replace=False):  # some claimed by others
        other = TaskDB("r9")
        other.merge_many([db.get(ids[i])])
        other.claim(ids[i], float(rng.uniform(-40, 10)), 0.0, 50.0)
        db.merge_many([other.get(ids[i])])
    om = np.where(rng.random(n) < 0.3, rng.uniform(-40, 10, n), -np.inf)
    per_m = 0.004 if battery_model else 0.0
    prof = RobotProfile("r0", KINDS, Weights(1.0, 1.0, 3.0, 10.0), (0.0, 0.0), 1.0,
                        battery_per_m=per_m, battery_per_s_task=0.001 if battery_model else 0)
    s = EstState(*rng.uniform(-30, 30, 2), float(rng.uniform(0.2, 1.0)), 0.8, 0.0)
    cur = ids[int(rng.integers(n))]
    ctx = PlanContext(db, prof, s, 1.0, per_m, om, cur)
    path = DetourPathCost(seed)
    kw = dict(depth=depth, path=path, floor=floor, hysteresis=1.5, contest_margin=5.0)
    fast = PaperPlanner(**kw).plan(ctx)
    slow = PaperPlanner(exhaustive=True, **kw).plan(ctx)
    assert fast.ids == slow.ids
    assert [p.utility for p in fast.steps] == [p.utility for p in slow.steps]
    if n > 20 and slow.steps:
        assert fast.exact_queries < slow.exact_queries


def _ctx(db: TaskDB, prof: RobotProfile, s: EstState, om=None, cur=None, per_m=0.0):
    return PlanContext(db, prof, s, 0.0, per_m, om, cur)


def _line_db(xs: list[float], kinds: list[str] | None = None, robot: str = "r0") -> TaskDB:
    src = TaskDB("mc")
    for i, x in enumerate(xs):
        src.create_task((kinds or ["exploration"] * len(xs))[i], (x, 0.0), duration=0.0)
    db = TaskDB(robot)
    db.merge_many(src.tasks)
    return db


def test_capability_never_evaluated() -> None:
    db = _line_db([1, 2, 3, 50], ["rock_analysis"] * 3 + ["exploration"])
    prof = RobotProfile("spot", {"exploration": 1.0})
    plan = make_planner("paper", depth=4).plan(_ctx(db, prof, EstState(0, 0)))
    assert plan.ids == ["mc:4"]


def test_optimality_leaves_task_to_better_bidder() -> None:
    db = _line_db([5.0, 8.0])
    prof = RobotProfile("r0", {"exploration": 10.0}, Weights(health=0.0))
    om = np.array([4.9, -np.inf])  # another robot is right at task 1 (u=+9.9 for it)
    p = make_planner("paper", depth=1, floor="zero")
    assert p.plan(_ctx(db, prof, EstState(0, 0), om)).ids == ["mc:2"]
    assert make_planner("greedy").plan(_ctx(db, prof, EstState(0, 0), om)).ids == ["mc:1"]
    step = p.plan(_ctx(db, prof, EstState(0, 0), om)).steps[0]
    assert step.utility == pytest.approx(10.0 - 8.0) and step.optimality == step.utility


def test_stale_bids_are_ignored_by_node() -> None:
    from autonomy.agent_sync import NodeConfig, TaskNode
    from autonomy.network import SimNetwork

    net = SimNetwork(np.random.default_rng(0))
    node = TaskNode("r0", RobotProfile("r0", {"exploration": 1.0}), make_planner("paper"),
                    net.add_node("r0"), NodeConfig(bid_max_age_s=5.0))
    t = node.create_task("exploration", (1, 1))
    node.bids["r1"] = (0.0, {t.id: 3.0})
    assert node.others_max(4.0)[0] == 3.0
    assert node.others_max(6.0)[0] == -np.inf


def test_hysteresis_keeps_current_task() -> None:
    db = _line_db([10.0, 9.0])
    prof = RobotProfile("r0", {"exploration": 10.0})
    p = make_planner("paper", depth=1, hysteresis=2.0)
    assert p.plan(_ctx(db, prof, EstState(0, 0))).ids == ["mc:2"]
    assert p.plan(_ctx(db, prof, EstState(0, 0), cur="mc:1")).ids == ["mc:1"]
    db2 = _line_db([10.0, 7.0])
    assert p.plan(_ctx(db2, prof, EstState(0, 0), cur="mc:1")).ids == ["mc:2"]


def test_lookahead_estimates_state() -> None:
    src = TaskDB("mc")
    src.create_task("exploration", (10.0, 0.0), duration=5.0)
    src.create_task("exploration", (10.0, 4.0), duration=5.0)
    db = TaskDB("r0")
    db.merge_many(src.tasks)
    prof = RobotProfile("r0", {"exploration": 10.0}, speed=2.0, battery_per_s_task=0.001)
    plan = make_planner("paper", depth=2).plan(_ctx(db, prof, EstState(0, 0, 1.0), per_m=0.01))
    a, b = plan.steps
    assert (a.after.x, a.after.y) == (10.0, 0.0) and (b.after.x, b.after.y) == (10.0, 4.0)
    assert a.after.battery == pytest.approx(1.0 - 10 * 0.01 - 5 * 0.001)
    assert b.after.battery == pytest.approx(a.after.battery - 4 * 0.01 - 5 * 0.001)
    assert a.after.t == pytest.approx(10 / 2 + 5) and b.after.t == pytest.approx(10 + 4 / 2 + 5)


def test_battery_feature_pulls_to_base() -> None:
    assert battery_pull(1.0) == pytest.approx(0.0, abs=1e-12) and battery_pull(0.0) == 1.0
    assert list(u_battery(0.0, np.array([0.0, 3.0]))) == [0.0, -3.0]
    db = _line_db([-12.0, 10.0])  # base at (0,0); robot at (2,0); task 2 is nearer
    prof = RobotProfile("r0", {"exploration": 10.0}, Weights(battery=2.0))
    p = make_planner("paper", depth=1)
    assert p.plan(_ctx(db, prof, EstState(2, 0, 1.0))).ids == ["mc:2"]
    prof.base = (-12.0, 0.0)
    assert p.plan(_ctx(db, prof, EstState(2, 0, 0.1))).ids == ["mc:1"]


def test_drained_robot_only_recharges() -> None:
    db = _line_db([30.0, 0.0], ["exploration", "recharge"])
    prof = RobotProfile("r0", {"exploration": 10.0, "recharge": 0.0}, base=(0.0, 0.0))
    p = make_planner("paper", depth=2)
    full = p.plan(_ctx(db, prof, EstState(20, 0, 1.0), per_m=0.01))
    low = p.plan(_ctx(db, prof, EstState(20, 0, 0.3), per_m=0.01))
    assert full.ids[0] == "mc:1" and low.ids == ["mc:2", "mc:1"]


def test_contest_only_by_margin() -> None:
    db = _line_db([5.0])
    other = TaskDB("r1")
    other.merge_many(db.tasks)
    other.claim("mc:1", 3.0, 0.0, 100.0)
    db.merge_many(other.tasks)
    prof = RobotProfile("r0", {"exploration": 10.0}, Weights(health=0.0))  # u = 5 here
    assert make_planner("paper", contest_margin=1.0).plan(_ctx(db, prof, EstState(0, 0))).ids
    assert not make_planner("paper", contest_margin=3.0).plan(
        _ctx(db, prof, EstState(0, 0))).ids
    assert not make_planner("greedy").plan(_ctx(db, prof, EstState(0, 0))).ids
    assert make_planner("uncoordinated").plan(_ctx(db, prof, EstState(0, 0))).ids == ["mc:1"]


def test_nearest_and_registry() -> None:
    db = _line_db([10.0, 3.0], ["ground_analysis", "exploration"])
    prof = RobotProfile("r0", {"exploration": 1.0, "ground_analysis": 50.0})
    assert make_planner("nearest").plan(_ctx(db, prof, EstState(0, 0))).ids == ["mc:2"]
    assert make_planner("greedy").plan(_ctx(db, prof, EstState(0, 0))).ids == ["mc:1"]
    with pytest.raises(ValueError, match="greedy.*nearest.*oracle.*paper.*uncoordinated"):
        make_planner("bogus")
    assert planner_names() == ["greedy", "nearest", "oracle", "paper", "paper+makespan",
                             "paper+sweep", "uncoordinated"]


def test_oracle_assignment_maximises_total_utility() -> None:
    profs = {r: RobotProfile(r, {"exploration": 10.0}) for r in ("a", "b")}
    oc = OracleCoordinator(profs)
    # a greedy "a first" would take t1 (nearest to a) and leave b far from t2
    oc.update({"a": EstState(0, 0), "b": EstState(1, 0)},
              [("t1", "exploration", 0.9, 0.0), ("t2", "exploration", -5.0, 0.0)], {})
    assert oc.assigned["a"][0] == "t2" and oc.assigned["b"][0] == "t1"


def test_oracle_uses_each_robots_own_path_costs() -> None:
    # A wall on a's map between it and t2 (its path there is long), none on b's: the
    # straight-line assignment above flips once a's own path costs are used.
    class Walled:
        def distances(self, start_xy, goals_xy):
            g = np.asarray(goals_xy, float).reshape(-1, 2)
            d = np.hypot(g[:, 0] - start_xy[0], g[:, 1] - start_xy[1])
            return np.where(g[:, 0] < 0, d + 50.0, d)

    profs = {r: RobotProfile(r, {"exploration": 100.0}) for r in ("a", "b")}
    oc = OracleCoordinator(profs, paths={"a": Walled()})
    oc.update({"a": EstState(0, 0), "b": EstState(1, 0)},
              [("t1", "exploration", 0.9, 0.0), ("t2", "exploration", -5.0, 0.0)], {})
    assert oc.assigned["a"][0] == "t1" and oc.assigned["b"][0] == "t2"


def test_consumption_is_learned() -> None:
    est = ConsumptionEstimator(initial=0.0)
    b = 1.0
    for i in range(100):
        est.observe((i * 1.0, 0.0), b)
        b -= 0.003
    assert est.per_m == pytest.approx(0.003, rel=0.05) and est.samples > 5
    est.observe((100.0, 0.0), 1.0)  # charging resets the window, not the estimate
    assert est.per_m == pytest.approx(0.003, rel=0.05)
    assert math.isfinite(est.per_m)


def test_a_damaged_robot_expects_to_take_longer() -> None:
    """The look-ahead's time runs at the speed health leaves (0.51 of it at health 0.5)."""
    src = TaskDB("mc")
    src.create_task("exploration", (10.0, 0.0), duration=5.0)
    db = TaskDB("r0")
    db.merge_many(src.tasks)
    prof = RobotProfile("r0", {"exploration": 10.0}, speed=2.0)
    p = make_planner("paper", depth=1)
    healthy = p.plan(_ctx(db, prof, EstState(0, 0, 1.0, 0.9))).steps[0]
    hurt = p.plan(_ctx(db, prof, EstState(0, 0, 1.0, 0.5))).steps[0]
    assert healthy.after.t == pytest.approx(10 / 2 + 5)
    assert hurt.after.t == pytest.approx(10 / (2 * (0.5 / 0.7) ** 2) + 5)
    assert hurt.utility < healthy.utility


def test_a_damaged_robot_does_not_take_the_long_walk() -> None:
    """Paper §2.5: a teammate bids 12 for the near task. Healthy, r0 leaves it that one and
    walks to the far task (o = 8 against 5); at health 0.5 (about half speed) the far walk
    costs it twice the metres (o ≈ −8.5 against ≈ −2.9) and it stays near."""
    db = _line_db([3.0, 12.0])
    prof = RobotProfile("r0", {"exploration": 10.0}, Weights(health=10.0))
    om = np.array([12.0, -np.inf])
    p = make_planner("paper", depth=1, floor="zero")
    assert p.plan(_ctx(db, prof, EstState(0, 0, 1.0, 1.0), om)).ids == ["mc:2"]
    assert p.plan(_ctx(db, prof, EstState(0, 0, 1.0, 0.5), om)).ids == ["mc:1"]
