"""The invariant checker catches planted losses, strangers, regressions and double owners."""

from autonomy.tasks import Stage, Task
from missions.invariants import InvariantChecker


def T(tid, stage=Stage.LIVE, owner="", version=1, epoch=0):
    creator = tid.split(":")[0]
    return Task(tid, "exploration", 0.0, 0.0, creator, stage=stage, owner=owner, version=version, epoch=epoch)


def checker():
    c = InvariantChecker({"spot", "anymal", "mc"})
    for tid in ("spot:1", "spot:2", "mc:1"):
        c.record_created(tid, tid.split(":")[0])
    return c


def test_clean_history_passes():
    c = checker()
    reps = {r: [T("spot:1"), T("spot:2", owner="anymal"), T("mc:1", Stage.DONE, "spot", 3)] for r in ("spot", "anymal")}
    c.record_snapshot(10.0, reps)
    c.record_completion("mc:1", "spot")
    rep = c.report(10.0)
    assert rep["lost"] == rep["unexpected"] == rep["regressed"] == rep["double_owned"] == 0
    assert rep["converge_s"] == 0.0


def test_planted_loss_is_caught():
    c = checker()
    c.record_snapshot(1.0, {"spot": [T("spot:1"), T("spot:2"), T("mc:1")], "anymal": [T("spot:1"), T("mc:1")]})
    assert c.report(1.0)["lost"] == 1


def test_stranger_task_is_caught():
    c = checker()
    c.record_snapshot(1.0, {"spot": [T("spot:1"), T("spot:2"), T("mc:1"), T("intruder:1")]})
    assert c.report(1.0)["unexpected"] == 1


def test_regression_is_caught():
    c = checker()
    c.record_snapshot(1.0, {"spot": [T("spot:1", Stage.DONE, "spot", 5)]})
    c.record_snapshot(2.0, {"spot": [T("spot:1", Stage.LIVE, "", 6)]})
    assert c.report(2.0)["regressed"] == 1


def test_versioned_reopen_is_not_a_regression():
    c = checker()
    c.record_snapshot(1.0, {"spot": [T("spot:1", owner="anymal", version=4)]})
    c.record_snapshot(2.0, {"spot": [T("spot:1", owner="", version=5, epoch=1)]})
    assert c.report(2.0)["regressed"] == 0


def test_double_owner_and_double_completion_are_caught():
    c = checker()
    c.record_snapshot(1.0, {"spot": [T("spot:1", owner="spot")], "anymal": [T("spot:1", owner="anymal")]})
    c.record_completion("spot:2", "spot")
    c.record_completion("spot:2", "anymal")
    rep = c.report(1.0)
    assert rep["double_owned"] == 1
    assert rep["done_twice"] == 1
    assert rep["converge_s"] is None


def test_duplicated_work_and_convergence_after_heal():
    c = checker()
    c.record_execution("anymal", "spot:1", 10.0, 25.0)
    c.record_execution("spot", "spot:1", 12.0, 30.0)
    c.record_completion("spot:1", "spot")
    c.record_heal(40.0)
    c.record_snapshot(45.0, {"spot": [T("spot:1", version=2)], "anymal": [T("spot:1", version=1)]})
    c.record_snapshot(52.0, {"spot": [T("spot:1", version=2)], "anymal": [T("spot:1", version=2)]})
    rep = c.report(60.0)
    assert rep["duplicated_work_s"] == 15.0
    assert rep["converge_s"] == 12.0


def test_dead_robot_claims_reallocation_time():
    c = checker()
    c.record_death(100.0, "anymal", [T("spot:1", owner="anymal")])
    c.record_snapshot(110.0, {"spot": [T("spot:1", owner="anymal")]})
    c.record_snapshot(131.0, {"spot": [T("spot:1", owner="spot", version=3, epoch=1)]})
    assert c.report(131.0)["realloc_s"] == 31.0


def test_dead_claims_read_between_snapshots_give_the_takeover_time():
    # The light per-tick read sees the takeover at 130.4 s, not at the next 5 s snapshot.
    c = checker()
    c.record_death(100.0, "anymal", [T("spot:1", owner="anymal"), T("spot:2", owner="spot")])
    assert set(c.dead_claims) == {"spot:1"}  # only the dead robot's own claims
    c.record_dead_claims(120.0, {"spot": [T("spot:1", owner="anymal")]})
    assert c.dead_claims
    c.record_dead_claims(130.4, {"spot": [T("spot:1", owner="spot", version=3, epoch=1),
                                          T("spot:2", owner="spot")]})
    assert not c.dead_claims
    rep = c.report(135.0)
    assert abs(rep["realloc_s"] - 30.4) < 1e-9 and rep["realloc_pending"] == 0


def test_tasks_that_died_with_their_writer_are_not_lost_but_counted():
    # spot created spot:1 (synced) and spot:2 (never sent) and died: spot:2 is in no live
    # replica and cannot be, so it is "unsynced at loss", not lost; a task some live replica
    # holds and another lacks is lost.
    c = checker()
    for tid in ("spot:1", "spot:2", "anymal:1"):
        c.record_created(tid, tid.split(":")[0])
    c.record_snapshot(10.0, {"spot": [T("spot:1"), T("spot:2"), T("mc:1")],
                             "anymal": [T("spot:1"), T("anymal:1"), T("mc:1")],
                             "husky": [T("spot:1"), T("mc:1")]})
    c.record_death(12.0, "spot", [T("spot:1"), T("spot:2")])
    c.forget("spot")
    rep = c.report(20.0)
    assert rep["unsynced_at_loss"] == 1
    assert rep["lost"] == 1  # anymal:1 never reached husky


def test_reallocation_is_judged_on_worker_replicas_only():
    c = checker()
    c.workers = {"spot", "husky"}
    c.record_death(100.0, "anymal", [T("spot:1", owner="anymal")])
    c.record_dead_claims(131.0, {"spot": [T("spot:1", owner="husky", version=3, epoch=1)],
                                 "husky": [T("spot:1", owner="husky", version=3, epoch=1)],
                                 "mc": [T("spot:1", owner="anymal")]})  # behind its narrow link
    assert c.report(131.0)["realloc_s"] == 31.0


def test_takeover_time_is_the_first_worker_claim_and_all_agree_is_reported_too():
    c = checker()
    c.workers = {"spot", "husky"}
    c.record_death(100.0, "anymal", [T("spot:1", owner="anymal")],
                   live={"spot": [T("spot:1", owner="anymal")], "husky": [T("spot:1", owner="anymal")]})
    # husky takes it over at 131 s; spot, isolated, learns at 170 s.
    c.record_dead_claims(131.0, {"spot": [T("spot:1", owner="anymal")],
                                 "husky": [T("spot:1", owner="husky", version=3, epoch=1)]})
    c.record_dead_claims(170.0, {"spot": [T("spot:1", owner="husky", version=3, epoch=1)],
                                 "husky": [T("spot:1", owner="husky", version=3, epoch=1)]})
    rep = c.report(180.0)
    assert rep["realloc_s"] == 31.0 and rep["realloc_all_s"] == 70.0
    assert rep["claims_unsynced_at_loss"] == 0


def test_a_claim_the_team_never_heard_of_is_not_a_pending_reallocation():
    c = checker()
    c.workers = {"spot"}
    c.record_death(100.0, "anymal", [T("spot:1", owner="anymal")], live={"spot": [T("spot:1")]})
    rep = c.report(500.0)
    assert rep["claims_unsynced_at_loss"] == 1 and rep["realloc_pending"] == 0
    assert rep["realloc_s"] is None
