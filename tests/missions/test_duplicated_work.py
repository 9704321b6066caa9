"""Duplicated effort is measured honestly (issue 16 item 5), and the time budget adds up.

The old measure counted work only of robots that never completed the task: two robots that
both completed a task (the commonest duplicate under a partition) showed 0 s.
"""

from types import SimpleNamespace

import numpy as np

from autonomy.mapping import GridSpec
from autonomy.messages import Command, Event
from missions.effort import EffortTracker, Pursuit, classify, duplicated_effort
from missions.evaluation import CoverageTracker, RunRecord, robots_term, tasks_term
from missions.invariants import InvariantChecker
from missions.ledger import AgentLedger


def test_checker_counts_a_robot_that_also_completes_the_task():
    c = InvariantChecker({"spot", "anymal", "mc"})
    c.record_execution("spot", "mc:1", 10.0, 25.0)
    c.record_execution("anymal", "mc:1", 12.0, 30.0)
    c.record_completion("mc:1", "anymal", 30.0)  # recorded first, but completed second
    c.record_completion("mc:1", "spot", 25.0)
    rep = c.report(40.0)
    assert rep["done_twice"] == 1
    assert rep["duplicated_work_s"] == 18.0  # anymal's work, not 0 as before


def test_duplicated_effort_counts_later_completions_and_wasted_walks():
    completions = [(25.0, "spot", "t1"), (30.0, "anymal", "t1"), (50.0, "husky", "t2")]
    executions = [("spot", "t1", 10.0, 25.0), ("anymal", "t1", 12.0, 30.0),
                  ("husky", "t2", 40.0, 50.0)]
    pursuits = [
        # anymal walked to t1 and completed it after spot: walk duplicated.
        Pursuit("anymal", "t1", 0.0, 30.0, "done", walk_m=9.0, walk_s=12.0),
        # spot headed for t2 and learned of husky's completion after it: duplicated.
        Pursuit("spot", "t2", 30.0, 52.0, "abort", walk_m=20.0, walk_s=22.0),
        # anymal left t2 before husky completed it (its own replan): not caused by a teammate.
        Pursuit("anymal", "t2", 31.0, 35.0, "abort", walk_m=3.0, walk_s=4.0),
        # husky's own walk to the task it completed first: useful.
        Pursuit("husky", "t2", 20.0, 50.0, "done", walk_m=18.0, walk_s=20.0),
    ]
    d = duplicated_effort(completions, executions, pursuits)
    assert d["done_twice"] == 1 and d["extra_completions"] == 1
    assert d["duplicated_work_s"] == 18.0
    assert d["duplicated_walk_m"] == 29.0 and d["duplicated_walk_s"] == 34.0


def _record(completed: dict[str, list[tuple[float, str, str]]], executions, tracker=None):
    spec = GridSpec.from_bounds((0.0, 0.0, 2.0, 2.0), 1.0)
    arena = np.array([(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)])
    checker = InvariantChecker({"spot", "anymal", "mc"})
    for robot, tid, t0, t1 in executions:
        checker.record_execution(robot, tid, t0, t1)
    for robot, items in completed.items():
        for t, tid, _kind in items:
            checker.record_completion(tid, robot, t)
    ledgers = {n: AgentLedger(n, completed=list(v)) for n, v in completed.items()}
    sims = [SimpleNamespace(name=n, alive=True) for n in completed]
    return RunRecord(
        t_end=60.0, mapping_range=5.0, arena=arena, sims=sims, ledgers=ledgers,
        coverage=CoverageTracker(spec, arena), mc=SimpleNamespace(db=SimpleNamespace(tasks=[])),
        checker=checker, net=None, world=None, science=((0.0, 0.0), 1.0, 0.04),
        titanium_threshold=0.04, blackouts=[], effort=tracker)


def test_tasks_term_sees_two_robots_completing_the_same_task():
    rec = _record({"spot": [(25.0, "mc:1", "exploration")],
                   "anymal": [(30.0, "mc:1", "exploration")]},
                  [("spot", "mc:1", 10.0, 25.0), ("anymal", "mc:1", 12.0, 30.0)])
    t = tasks_term(rec)
    assert t["done_twice"] == 1
    assert t["duplicated_work_s"] == 18.0 > 0.0
    assert rec.reliability["duplicated_work_s"] == 18.0  # the checker agrees


def test_classify_by_command_and_state():
    assert classify(Command(1.5), 1.6, working=False, pursuing=True) == "fast"
    assert classify(Command(0.6, 0.2), 1.6, working=False, pursuing=True) == "slowed"
    assert classify(Command(0.0, 0.0, 0.5), 1.6, working=False, pursuing=True) == "turning"
    assert classify(Command(), 1.6, working=False, pursuing=True) == "waiting"
    assert classify(Command(1.5), 1.6, working=True, pursuing=True) == "working"
    assert classify(Command(), 1.6, working=False, pursuing=False) == "replanning"


def test_tracker_time_budget_and_pursuit_walk():
    tr = EffortTracker({"spot": 1.6})
    start = Event(1.0, "spot", "start", "spot starts exploration spot:7")
    tr.tick(0.0, "spot", 0.0, Command(), None)                     # no task: replanning
    tr.tick(1.0, "spot", 0.0, Command(1.6), None, [start])         # walks fast
    tr.tick(3.0, "spot", 3.2, Command(0.0, 0.0, 0.8), None)        # turns in place
    tr.tick(4.0, "spot", 3.2, Command(), "spot:7")                 # works there
    done = Event(9.0, "spot", "done", "spot completed exploration spot:7")
    tr.tick(9.0, "spot", 3.3, Command(), None, [done])
    tr.finish(10.0, {"spot": 3.3})
    b = tr.time_budget("spot")
    assert b["replanning"] == 2.0 and b["fast"] == 2.0 and b["turning"] == 1.0
    assert b["working"] == 5.0
    assert sum(b[k] for k in ("fast", "slowed", "turning", "working", "waiting", "replanning")) == 10.0
    (p,) = tr.pursuits
    assert (p.task_id, p.t_start, p.t_end, p.end) == ("spot:7", 1.0, 9.0, "done")
    assert p.walk_m == 3.2 and p.walk_s == 3.0


def test_robots_term_reports_time_and_area_per_metre():
    tr = EffortTracker({"spot": 1.6, "anymal": 1.0})
    rec = _record({"spot": [], "anymal": []}, [], tr)
    rec.sims[0].distance, rec.sims[1].distance = 4.0, 0.0
    for s in rec.sims:
        s.kind, s.battery_min, s.falls, s.recoveries, s.down_s = "x", 1.0, 0, 0, 0.0
        s.battery, s.health = SimpleNamespace(charge=1.0), SimpleNamespace(health=1.0)
        s.health_min, s.healthy_s, s.health_time_s = 1.0, 0.0, 0.0
        s.slips, s.handle = SimpleNamespace(count=0), SimpleNamespace(controller=None)
    rec.coverage.first_seen[:, :] = 0  # spot saw all 4 cells of 1 m² first
    tr.tick(0.0, "spot", 0.0, Command(), None)
    tr.finish(2.0, {"spot": 4.0, "anymal": 0.0})
    r = robots_term(rec)
    assert r["spot"]["new_area_m2"] == 4.0 and r["spot"]["new_m2_per_m"] == 1.0
    assert r["anymal"]["new_m2_per_m"] is None
    assert r["spot"]["time_s"]["replanning"] == 2.0
    assert r["spot"]["healthy_fraction"] is None  # never scored (it never moved)
