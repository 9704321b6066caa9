"""The coordination bench (issue 16 item 4): instances, true lower bounds, the sign test,
and the harness's duplicated walk."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from missions.tools.benchmarks import (
    COORD_ROLES,
    _sign_test,
    coord_scenario,
    esric_scenario,
    exact_makespan,
    husky_exclusive_bound,
    lower_bound,
    lp_bound,
    open_tour_s,
    reach_bound,
    rooted_mst_m,
)
from missions.tools.harness import HarnessConfig, RobotSpec, TaskSpec, run


def _nn_tour(start, pts, speed):
    pos, left, total = start, list(pts), 0.0
    while left:
        p = min(left, key=lambda q: math.dist(pos, q))
        total += math.dist(pos, p)
        pos = p
        left.remove(p)
    return total / speed


def test_open_tour_is_the_exact_shortest_and_never_above_nearest_neighbour():
    rng = np.random.default_rng(7)
    for _ in range(5):
        pts = [tuple(p) for p in rng.uniform(-20, 20, size=(6, 2))]
        brute = min(sum(math.dist(a, b) for a, b in itertools.pairwise(((0.0, 0.0), *perm)))
                    for perm in itertools.permutations(pts))
        assert open_tour_s((0.0, 0.0), pts, 2.0) == pytest.approx(brute / 2.0)
        assert open_tour_s((0.0, 0.0), pts, 2.0) <= _nn_tour((0.0, 0.0), pts, 2.0) + 1e-9


def test_husky_bound_is_below_the_old_nearest_neighbour_figure_and_every_makespan():
    lower = 0
    for seed in range(1, 6):
        cfg = esric_scenario(seed)
        mine = [t for t in cfg.tasks if t.kind in ("rock_analysis", "ground_analysis")]
        nn = _nn_tour(cfg.base, [(t.x, t.y) for t in mine], 1.0) + sum(t.duration for t in mine)
        b = husky_exclusive_bound(seed)
        assert b <= nn
        lower += b < nn - 1e-6
    assert lower >= 1  # the nearest-neighbour tour was not a bound
    for planner in ("paper", "greedy"):
        assert run(esric_scenario(1, planner)).makespan_s >= husky_exclusive_bound(1)


def _brute_makespan(cfg: HarnessConfig) -> float:
    """Every assignment of tasks to capable robots, every order: the optimum (tick-aware)."""
    from missions.tools.benchmarks import _work_s

    best = math.inf
    caps = [[i for i, r in enumerate(cfg.robots) if t.kind in r.type_utility] for t in cfg.tasks]
    for assign in itertools.product(*caps):
        worst = 0.0
        for i, r in enumerate(cfg.robots):
            mine = [t for t, a in zip(cfg.tasks, assign, strict=True) if a == i]
            tour = open_tour_s(r.start, [(t.x, t.y) for t in mine], r.speed)
            worst = max(worst, tour + sum(_work_s(t.duration, cfg.tick_s) for t in mine))
        best = min(best, worst)
    return best


def test_exact_makespan_matches_brute_force_and_bounds_the_relaxations():
    robots = [RobotSpec("a", 1.0, {"exploration": 1.0}, (0.0, 0.0)),
              RobotSpec("b", 2.0, {"exploration": 1.0, "rock_analysis": 1.0}, (10.0, 5.0)),
              RobotSpec("c", 1.0, {"rock_analysis": 1.0}, (-8.0, 3.0))]
    rng = np.random.default_rng(3)
    tasks = [TaskSpec(["exploration", "rock_analysis"][i % 2], *map(float, rng.uniform(-15, 15, 2)),
                      duration=float(rng.choice([4.0, 10.0, 20.0]))) for i in range(6)]
    cfg = HarnessConfig(robots, tasks)
    exact = exact_makespan(cfg)
    assert exact == pytest.approx(_brute_makespan(cfg))
    assert lp_bound(cfg) <= exact + 1e-6
    assert reach_bound(cfg) <= exact + 1e-6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_small_case_bounds_are_consistent_and_below_what_planners_reach(seed):
    cfg = coord_scenario(seed, "small")
    exact, kind = lower_bound(cfg, "small")
    assert kind == "exact"
    assert lp_bound(cfg) <= exact + 1e-6
    for planner in ("greedy", "paper", "paper+makespan"):
        assert run(coord_scenario(seed, "small", planner)).makespan_s >= exact


def test_coordination_instances_need_coordination():
    for seed in range(1, 6):
        base, spread = coord_scenario(seed, "base"), coord_scenario(seed, "spread")
        for cfg in (base, spread):
            assert 5 <= len(cfg.robots) <= 10
            for kind in {t.kind for t in cfg.tasks}:
                able = [r for r in cfg.robots if kind in r.type_utility]
                assert len(able) >= 2, f"seed {seed}: only {len(able)} robot(s) can do {kind}"
        assert all(r.start == (0.0, 0.0) for r in base.robots)
        assert len({r.start for r in spread.robots}) == len(spread.robots)
    assert {r.robot_id.rstrip("0123456789") for r in coord_scenario(1, "base").robots} <= set(
        COORD_ROLES)


def test_the_makespan_extension_beats_greedy_on_the_small_case():
    # The floor on a handful of seeds: the extension finishes sooner than greedy on
    # most instances and its median is lower (the full 20-seed figures: NOTES-alloc2.md).
    seeds = range(1, 9)
    ext = [run(coord_scenario(s, "small", "paper+makespan")).makespan_s for s in seeds]
    greedy = [run(coord_scenario(s, "small", "greedy")).makespan_s for s in seeds]
    assert _sign_test(ext, greedy)["wins"] >= 6
    assert np.median(ext) <= 0.95 * np.median(greedy)


def test_lp_bound_counts_travel_and_capability():
    # One robot, two far tasks: the bound must include driving (the MST through them).
    cfg = HarnessConfig([RobotSpec("a", 1.0, {"exploration": 1.0}, (0.0, 0.0))],
                        [TaskSpec("exploration", 30.0, 0.0, duration=1.0),
                         TaskSpec("exploration", 30.0, 40.0, duration=1.0)])
    assert rooted_mst_m(cfg) == pytest.approx(70.0)
    # 70 m at 1 m/s, and 1 s of work each of which the arrival tick (0.5 s) already covers.
    assert lp_bound(cfg) == pytest.approx(71.0, abs=0.1)
    assert exact_makespan(cfg) == pytest.approx(71.0)
    assert run(cfg).makespan_s >= 71.0


def test_sign_test_counts_wins_losses_ties():
    r = _sign_test([1, 2, 3, 4, 5], [2, 2, 4, 5, 4])
    assert (r["wins"], r["losses"], r["ties"]) == (3, 1, 1)
    assert r["p_value"] == pytest.approx(0.625)


def test_harness_counts_the_walk_toward_a_task_someone_else_did():
    # Blind robots both head for one task; the nearer one completes it while the other is
    # still on its way: that walk is duplicated effort (no work was duplicated).
    cfg = HarnessConfig([RobotSpec("near", 1.0, {"exploration": 1.0}, (10.0, 0.0)),
                         RobotSpec("far", 1.0, {"exploration": 1.0}, (-40.0, 0.0))],
                        [TaskSpec("exploration", 0.0, 0.0, duration=2.0)],
                        planner="uncoordinated", max_time_s=200.0)
    r = run(cfg)
    assert r.completed_at[next(iter(r.completed_at))][0] == "near"
    assert r.duplicated_work_s == 0.0
    assert 10.0 <= r.duplicated_walk_m <= r.travel_m["far"] + 1e-9
    coordinated = run(HarnessConfig(cfg.robots, cfg.tasks, planner="greedy", max_time_s=200.0))
    assert coordinated.duplicated_walk_m < r.duplicated_walk_m
