"""The sweep extension: ``paper+sweep`` values exploration by the area its walk reveals;
``sweep`` targets pass the generators' contract; the paper planner is untouched."""

from __future__ import annotations

import numpy as np

from autonomy.baselines import make_planner, planner_names
from autonomy.mapping import GridMap, GridSpec
from autonomy.planner import EstState, PaperPlanner, PlanContext
from autonomy.sweep import SweepPlanner, note_arena, swept_gain, unknown_blocks
from autonomy.targets import DEFAULT_TARGETS, make_target_generator, target_generator_names
from autonomy.taskdb import TaskDB
from autonomy.utility import EuclideanPathCost, RobotProfile
from missions.tools.conformance import check_planner, check_target_generator


def _map(*unknown: tuple[float, float, float, float]) -> GridMap:
    """30 x 30 m, all observed except the boxes (x0, y0, x1, y1)."""
    g = GridMap(GridSpec.from_bounds((0.0, 0.0, 30.0, 30.0), 0.2))
    g.count[:] = 1
    g.cost[:] = 1.0  # flat, traversable
    r = g.spec.resolution
    for x0, y0, x1, y1 in unknown:
        box = np.s_[round(y0 / r):round(y1 / r), round(x0 / r):round(x1 / r)]
        g.count[box], g.cost[box] = 0, np.nan
    return g


def _db(points: list[tuple[float, float]], kind: str = "exploration") -> TaskDB:
    src = TaskDB("mc")
    for p in points:
        src.create_task(kind, p)
    db = TaskDB("r0")
    db.merge_many(src.tasks)
    return db


def _ctx(db: TaskDB, at=(15.0, 5.0), others=None) -> PlanContext:
    prof = RobotProfile("r0", {"exploration": 30.0, "rock_candidate": 22.0}, base=(15.0, 5.0))
    return PlanContext(db, prof, EstState(at[0], at[1], 1.0, 1.0, 0.0), 0.0, 0.0,
                       others_max=others)


class _PosedPath(EuclideanPathCost):
    """A straight-line path source that also carries the robot's pose (like the agent's)."""

    def __init__(self, pose):
        self.pose = pose


def test_registered_and_conform() -> None:
    assert "paper+sweep" in planner_names() and "sweep" in target_generator_names()
    assert check_planner("paper+sweep")["steps"] >= 1
    assert check_target_generator("sweep")["targets"] >= 1
    assert DEFAULT_TARGETS == "frontier"  # ESRIC's default is not the extension


def test_swept_gain_matches_brute_force() -> None:
    g = _map((0.0, 14.0, 30.0, 30.0))
    centres, area = unknown_blocks(g)
    assert np.isclose(area.sum(), 30 * 16)
    start, goals = np.array([5.0, 10.0]), np.array([[25.0, 10.0], [5.0, 14.0]])
    got = swept_gain(centres, area, start, goals, 5.0)
    for goal, v in zip(goals, got, strict=True):
        # Every unknown 1 m block whose centre is within 5 m of the segment.
        t = np.clip(((centres - start) @ (goal - start)) / ((goal - start) @ (goal - start)), 0, 1)
        d = np.hypot(*(centres - (start + t[:, None] * (goal - start))).T)
        assert v > 0 and np.isclose(v, area[d <= 5.0].sum())


def test_prefers_the_target_whose_path_reveals_more_unknown() -> None:
    # Robot at (15, 5); targets 8 m left and right. Each end point sees the same unknown
    # patch beyond it; a third patch, out of range of the start and of both end points,
    # lies within range of the walk to the right one only.
    g = _map((3.0, 4.0, 4.0, 6.0), (26.0, 4.0, 27.0, 6.0), (18.0, 8.0, 20.0, 10.0))
    db = _db([(7.0, 5.0), (23.0, 5.0)])  # slot 0: left; slot 1: right
    paper = PaperPlanner(depth=1).plan(_ctx(db))
    assert paper.ids == [db.ids()[0]]  # a tie on the paper's utility: lowest slot
    sweep = SweepPlanner(depth=1, gmap=g)
    plan = sweep.plan(_ctx(db))
    assert plan.ids == [db.ids()[1]]
    left, right = (sweep.last_values[i] for i in db.ids())
    assert right > left > 0


def test_teammates_planned_area_is_discounted() -> None:
    g = _map((0.0, 12.0, 30.0, 30.0))
    db = _db([(7.0, 10.0), (23.0, 10.0)])
    alone = SweepPlanner(depth=1, gmap=g)
    alone.plan(_ctx(db))
    # A teammate bids for a third task next to the left one: its area is the teammate's.
    db3 = _db([(7.0, 10.0), (23.0, 10.0), (6.0, 11.0)])
    others = np.array([-np.inf, -np.inf, 40.0])
    team = SweepPlanner(depth=1, gmap=g)
    plan = team.plan(_ctx(db3, others=others))
    ids = db3.ids()
    assert team.last_values[ids[0]] < alone.last_values[db.ids()[0]]
    assert np.isclose(team.last_values[ids[1]], alone.last_values[db.ids()[1]])
    assert plan.ids == [ids[1]]


def test_heading_breaks_a_symmetric_choice() -> None:
    g = _map((0.0, 12.0, 30.0, 30.0))
    db = _db([(7.0, 10.0), (23.0, 10.0)])  # mirror images about the robot at x = 15
    facing_right = SweepPlanner(depth=1, gmap=g, path=_PosedPath((15.0, 5.0, 0.0)))
    assert facing_right.plan(_ctx(db)).ids == [db.ids()[1]]
    facing_left = SweepPlanner(depth=1, gmap=g, path=_PosedPath((15.0, 5.0, np.pi)))
    assert facing_left.plan(_ctx(db)).ids == [db.ids()[0]]


def test_without_unknown_or_map_it_is_the_paper_planner() -> None:
    rng = np.random.default_rng(3)
    pts = [tuple(p) for p in rng.uniform(0, 30, (12, 2))]
    src = TaskDB("mc")
    for i, p in enumerate(pts):
        src.create_task("exploration" if i % 2 else "rock_candidate", p)
    db = TaskDB("r0")
    db.merge_many(src.tasks)
    ref = PaperPlanner(depth=3).plan(_ctx(db))
    for planner in (SweepPlanner(depth=3, gmap=_map()), make_planner("paper+sweep", depth=3)):
        got = planner.plan(_ctx(db))
        assert got.ids == ref.ids
        assert [s.utility for s in got.steps] == [s.utility for s in ref.steps]


def test_sweep_targets_use_the_full_range_and_note_the_arena() -> None:
    from autonomy.frontiers import find_targets
    from autonomy.sweep import arena_of

    g = _map((0.0, 15.0, 30.0, 30.0))
    arena = g.spec.polygon_mask(np.array([[0, 0], [30, 0], [30, 29], [0, 29]], float))
    paper = find_targets(g, arena, None)
    sweep = make_target_generator("sweep")(g, arena, None)
    assert np.array_equal(arena_of(g), arena)  # nothing sealed on this map
    assert 0 < len(sweep) < len(paper)  # longer chunks: fewer stops along the same frontier
    assert max(t.gain for t in sweep) > max(t.gain for t in paper)  # a whole lidar disc
    note_arena(g, arena)  # idempotent
    assert np.array_equal(arena_of(g), arena)  # nothing sealed on this map


def test_sealed_pockets_are_no_gain(monkeypatch) -> None:
    from autonomy import sweep
    from autonomy.sweep import arena_of, sealed_pockets

    # Mapped flat ground with an unknown half (x > 20) and a 3 x 2 m box whose walls were
    # seen (obstacle cells) but not its top: the box's inside is sealed, the half is not;
    # one stray roof hit that looks like ground does not unseal it.
    g = _map((20.0, 0.0, 30.0, 30.0), (10.0, 10.0, 13.0, 12.0))
    r = g.spec.resolution
    ring = np.zeros(g.count.shape, bool)
    ring[round(9.8 / r):round(12.2 / r), round(9.8 / r):round(13.2 / r)] = True
    ring[round(10 / r):round(12 / r), round(10 / r):round(13 / r)] = False
    g.cost[ring] = np.inf
    g.count[round(11 / r), round(11 / r)], g.cost[round(11 / r), round(11 / r)] = 1, 1.0
    arena = np.ones(g.count.shape, bool)
    sealed = sealed_pockets(g, arena)
    assert np.isclose(sealed.sum() * r * r, 6.0 - r * r)
    assert not sealed[:, round(21 / r):].any()
    make_target_generator("sweep")(g, arena, None)
    assert np.array_equal(arena_of(g), arena)  # off by default
    monkeypatch.setattr(sweep, "SEAL_POCKETS", True)
    make_target_generator("sweep")(g, arena, None)
    assert not (arena_of(g) & sealed).any() and arena_of(g)[:, round(21 / r):].all()
