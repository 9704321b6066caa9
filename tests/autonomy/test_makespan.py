"""``paper+makespan`` (issue 16): the paper's planner allocating by a simulated team schedule.

Its defining choice: it leaves a task to a teammate better placed for it and takes the one
where its own advantage is largest, which the paper's planner (no bid from that teammate)
and greedy do not.
"""

from __future__ import annotations

import numpy as np

from autonomy.baselines import make_planner, planner_info, planner_names
from autonomy.makespan import MakespanPlanner, sufferage_schedule, team_estimate
from autonomy.planner import EstState, PaperPlanner, PlanContext
from autonomy.taskdb import TaskDB
from autonomy.utility import RobotProfile

KINDS = {"exploration": 10.0}


def _world(teammate_claims: bool):
    """Robot r0 at the origin; task A 10 m east, B 12 m west; teammate r1 works task C
    21 m east (1 s long), so it is 11 m from A and 33 m from B."""
    mc = TaskDB("mc")
    a = mc.create_task("exploration", (10.0, 0.0), duration=4.0)
    b = mc.create_task("exploration", (-12.0, 0.0), duration=4.0)
    c = mc.create_task("exploration", (21.0, 0.0), duration=1.0)
    r1 = TaskDB("r1")
    r1.merge_many(mc.tasks)
    if teammate_claims:
        assert r1.claim(c.id, 15.0, 0.0, 30.0)
    db = TaskDB("r0")
    db.merge_many(r1.tasks)
    prof = RobotProfile("r0", dict(KINDS), speed=1.0)
    ctx = PlanContext(db, prof, EstState(0.0, 0.0, 1.0, 1.0, 0.0), 0.0, 0.0)
    return ctx, a.id, b.id, c.id


def test_it_is_registered_and_built_by_name():
    assert "paper+makespan" in planner_names()
    assert not planner_info("paper+makespan").centralized
    p = make_planner("paper+makespan", depth=2)
    assert isinstance(p, MakespanPlanner) and p.depth == 2 and p.respects_claims


def test_leaves_the_task_a_teammate_is_better_placed_for():
    ctx, a, b, _c = _world(teammate_claims=True)
    mk = MakespanPlanner(depth=2).plan(ctx)
    # The paper's planner and greedy take the nearest task, A; the teammate reaches A
    # almost as soon (12 s + work against 10 s) but B only after 34 s: this robot takes B.
    assert PaperPlanner(depth=2).plan(ctx).first().task_id == a
    assert make_planner("greedy").plan(ctx).first().task_id == a
    assert mk.first().task_id == b
    assert mk.ids == [b]  # A is the teammate's in the schedule, not part of this plan
    # The step utility is the paper's (claims and bids compare like with like): −12 m + c + h.
    assert abs(mk.first().utility - (10.0 - 12.0 + 10.0)) < 1e-9


def test_alone_it_takes_the_nearest_task_first():
    ctx, a, _b, c = _world(teammate_claims=False)
    assert team_estimate(ctx, None) == []
    # Nobody else is active: nearest first (A), then C, 11 m on (B is 22 m back).
    assert MakespanPlanner(depth=2).plan(ctx).ids == [a, c]


def test_a_roster_gives_the_teammate_speed_and_kinds():
    ctx, _a, _b, _c = _world(teammate_claims=True)
    learnt = team_estimate(ctx, None)
    assert [(m.robot_id, m.speed, m.x) for m in learnt] == [("r1", 1.0, 21.0)]
    told = team_estimate(ctx, {"r1": (2.0, ["exploration", "rock_analysis"])})
    assert told[0].speed == 2.0 and len(told[0].kinds) == 2


def test_sufferage_books_the_scarce_robot_for_the_work_only_it_can_do():
    # Robot 0 can do both tasks, robot 1 only task 1. Robot 0 would finish task 1 first
    # (5 s), but only it can do task 0 (infinite regret), so it is booked for task 0 and
    # task 1 goes to robot 1 (5 s from the same start, against robot 0's 30 + 25 s).
    pos = np.array([[30.0, 0.0], [5.0, 0.0]])
    cap = np.array([[True, True], [False, True]])
    start = np.zeros((2, 2))
    mine = sufferage_schedule(pos, np.zeros(2), cap, start.copy(), np.zeros(2),
                              np.array([1.0, 1.0]))
    assert mine == [0]


def test_it_keeps_an_executing_task_first():
    ctx, a, b, _c = _world(teammate_claims=True)
    ctx.current, ctx.locked = a, True
    ctx.db.claim(a, 8.0, 0.0, 30.0)
    assert MakespanPlanner(depth=2).plan(ctx).first().task_id == a


def test_work_only_it_can_do_keeps_the_missions_priorities():
    # Alone (every task is its alone: equal, infinite regret), a Husky-like robot takes the
    # rock analysis worth 80 30 m away before the ground analysis worth 50 10 m away, as
    # the paper's utility (80 − 30 > 50 − 10) does; by time alone it would go to the nearer.
    mc = TaskDB("mc")
    g = mc.create_task("ground_analysis", (10.0, 0.0), duration=30.0)
    r = mc.create_task("rock_analysis", (-30.0, 0.0), duration=30.0)
    db = TaskDB("r0")
    db.merge_many(mc.tasks)
    prof = RobotProfile("r0", {"ground_analysis": 50.0, "rock_analysis": 80.0}, speed=1.0)
    ctx = PlanContext(db, prof, EstState(0.0, 0.0, 1.0, 1.0, 0.0), 0.0, 0.0)
    assert MakespanPlanner(depth=2).plan(ctx).ids == [r.id, g.id]
    assert PaperPlanner(depth=1).plan(ctx).first().task_id == r.id
