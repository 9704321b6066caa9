"""The one utility function against a slow scalar reference of the paper's formula.

The fast path (vectorized :func:`autonomy.utility.utility`, and its three callers: the
planner, the task node, the oracle) is checked against a plain-Python, one-candidate-at-a-
time reference, bit for bit (signed zeros and infinities included).
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.baselines import OracleCoordinator
from autonomy.health import expected_performance
from autonomy.planner import EstState, PlanContext, _utility, candidates
from autonomy.taskdb import TaskDB
from autonomy.utility import EuclideanPathCost, RobotProfile, UtilityTerms, Weights, utility

KINDS = {"exploration": 10.0, "rock_candidate": 6.0, "ground_analysis": 14.0}


def ref_pull(b: float) -> float:
    """cos(b·π/2)^5 with b clipped to [0, 1] (the battery feature's pull)."""
    return math.cos(min(max(b, 0.0), 1.0) * math.pi / 2.0) ** 5


def ref_utility(w: Weights, c: float, length: float, b: float, base_dist: float,
                h: float) -> float:
    """Slow reference: the paper's u = Σ w_j u_j for one candidate, in Python floats,
    written as the planner, the task node and the oracle each wrote it before; below full
    performance the path is walked at the speed health leaves (``L / perf(h)``)."""
    length = ref_walked(length, h)
    return w.type * c - w.path * length - w.battery * ref_pull(b) * base_dist + w.health * h


def ref_walked(length: float, h: float) -> float:
    """The path length in healthy metres: ``L / perf(h)``, perf = 1 from health 0.7 up, else
    (h / 0.7)² but not under 0.3."""
    perf = 1.0 if h >= 0.7 or h <= 0.0 else max(0.3, (h / 0.7) ** 2)
    return length if perf == 1.0 else length / perf


def _bits(x: float) -> bytes:
    return struct.pack("<d", float(x))


def _same(a: float, b: float) -> bool:
    """Bit-identical (so 0.0 ≠ -0.0); any NaN equals any NaN."""
    return (math.isnan(a) and math.isnan(b)) or _bits(a) == _bits(b)


weights = st.builds(Weights, *[st.floats(0.0, 20.0) for _ in range(4)])
finite = st.floats(-50.0, 50.0)
length = st.one_of(st.floats(0.0, 300.0), st.just(math.inf))


@settings(max_examples=300, deadline=None)
@given(w=weights, b=st.floats(-0.5, 1.5), h=st.floats(0.0, 1.0),
       rows=st.lists(st.tuples(finite, length, st.floats(0.0, 300.0)), min_size=1, max_size=40))
def test_vectorized_equals_scalar_reference(w, b, h, rows) -> None:
    c, plen, bd = (np.array(col, dtype=float) for col in zip(*rows, strict=True))
    with np.errstate(invalid="ignore"):  # 0 weight × inf path = nan, as in the formula
        terms = utility(w, c, plen, b, bd, h)
    assert isinstance(terms, UtilityTerms)
    for i, (ci, li, di) in enumerate(rows):
        assert _same(terms.total[i], ref_utility(w, ci, li, b, di, h)), (i, ci, li, di)
        # The terms are the weighted features; they sum (in order) to the total.
        assert _same(terms.type[i], w.type * ci)
        assert _same(terms.path[i], -(w.path * ref_walked(li, h)))
        assert _same(terms.battery[i], -(w.battery * ref_pull(b) * di))
        assert _same(terms.total[i], terms.type[i] + terms.path[i] + terms.battery[i]
                     + terms.health)
    assert _same(terms.health, w.health * h)


@settings(max_examples=200, deadline=None)
@given(w=weights, c=finite, ln=length, b=st.floats(0.0, 1.0), d=st.floats(0.0, 300.0),
       h=st.floats(0.0, 1.0))
def test_scalar_query_gives_a_float(w, c, ln, b, d, h) -> None:
    total = utility(w, c, ln, b, d, h).total
    assert isinstance(total, float)
    assert _same(total, ref_utility(w, c, ln, b, d, h))


def test_paper_example_terms() -> None:
    t = utility(Weights(1.0, 2.0, 3.0, 10.0), np.array([10.0]), np.array([4.0]), 0.0,
                np.array([5.0]), 0.875)
    assert (t.type[0], t.path[0], t.battery[0], t.health) == (10.0, -8.0, -15.0, 8.75)
    assert t.total[0] == 10.0 - 8.0 - 15.0 + 8.75


def test_a_damaged_robot_walks_its_paths_slower() -> None:
    """Below health 0.7 the path is in healthy metres (L / perf): at health 0.5 the robot
    expects about half its speed, so a 4 m path costs what 8 m cost it healthy."""
    w = Weights(1.0, 2.0, 3.0, 10.0)
    t = utility(w, np.array([10.0]), np.array([4.0]), 1.0, np.array([5.0]), 0.5)
    assert expected_performance(0.5) == pytest.approx((0.5 / 0.7) ** 2)  # 0.51
    assert t.path[0] == pytest.approx(-2.0 * 4.0 / expected_performance(0.5)) and t.health == 5.0
    assert expected_performance(0.7) == expected_performance(1.0) == 1.0
    assert expected_performance(0.05) == 0.3  # never slower than 0.3 of its speed
    assert expected_performance(0.0) == 1.0  # down: the fall stops it, not a weak limb
    # The drop grows with the path: far tasks go to the healthy robots first.
    far = utility(w, 10.0, 40.0, 1.0, 5.0, 0.5).total - utility(w, 10.0, 40.0, 1.0, 5.0, 1.0).total
    near = utility(w, 10.0, 4.0, 1.0, 5.0, 0.5).total - utility(w, 10.0, 4.0, 1.0, 5.0, 1.0).total
    assert far < near < 0


def _random_db(rng: np.random.Generator, n: int) -> TaskDB:
    db = TaskDB("r0")
    kinds = list(KINDS) + ["rock_analysis"]  # the last is not a capability of r0
    for _ in range(n):
        db.create_task(kinds[int(rng.integers(len(kinds)))],
                       tuple(np.round(rng.uniform(-30, 30, 2), 1)),
                       duration=float(rng.integers(0, 10)))
    return db


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.integers(1, 40))
def test_planner_candidates_equal_reference(seed, n) -> None:
    rng = np.random.default_rng(seed)
    db = _random_db(rng, n)
    w = Weights(*rng.uniform(0.0, 5.0, 3), float(rng.uniform(0, 20)))
    prof = RobotProfile("r0", KINDS, w, tuple(rng.uniform(-5, 5, 2)))
    s = EstState(*rng.uniform(-30, 30, 2), float(rng.uniform(0.0, 1.0)), float(rng.random()))
    c = candidates(PlanContext(db, prof, s, 0.0, 0.0), False, False, "zero", None)
    idx = np.arange(len(c.slot))
    plen = EuclideanPathCost().distances((s.x, s.y), c.pos) * rng.uniform(1.0, 2.0, len(idx))
    got = _utility(prof, c, idx, plen, s, 0.0)
    ids = db.ids()
    for i in idx:
        t = db.get(ids[int(c.slot[i])])
        bd = float(np.hypot(t.x - prof.base[0], t.y - prof.base[1]))
        assert _same(got[i], ref_utility(w, KINDS[t.kind], float(plen[i]), s.battery, bd,
                                         s.health))


def test_task_node_utility_equals_reference() -> None:
    from autonomy.agent_sync import TaskNode
    from autonomy.network import SimNetwork

    rng = np.random.default_rng(3)
    net = SimNetwork(rng)
    prof = RobotProfile("r0", KINDS, Weights(1.3, 0.7, 2.9, 10.0), (1.5, -2.0))
    node = TaskNode("r0", prof, None, net.add_node("r0"))
    for _ in range(30):
        s = EstState(*rng.uniform(-30, 30, 2), float(rng.random()), float(rng.random()))
        node._state = s
        kind = str(rng.choice(list(KINDS)))
        t = node.create_task(kind, tuple(rng.uniform(-30, 30, 2)))
        d = float(EuclideanPathCost().distances((s.x, s.y), np.array([[t.x, t.y]]))[0])
        bd = math.hypot(t.x - prof.base[0], t.y - prof.base[1])
        assert _same(node._utility_now(t), ref_utility(prof.weights, KINDS[kind], d,
                                                       s.battery, bd, s.health))
    other = node.create_task("rock_analysis", (1.0, 1.0))
    assert node._utility_now(other) == -math.inf


def test_oracle_matrix_equals_reference() -> None:
    rng = np.random.default_rng(11)
    profs = {r: RobotProfile(r, dict(list(KINDS.items())[: k + 1]),
                             Weights(*rng.uniform(0.5, 3.0, 3), 10.0), tuple(rng.uniform(-3, 3, 2)))
             for k, r in enumerate(["a", "b", "c"])}
    states = {r: EstState(*rng.uniform(-20, 20, 2), float(rng.random()), float(rng.random()))
              for r in profs}
    kinds = list(KINDS) + ["rock_analysis"]
    tasks = [(f"t{i}", kinds[int(rng.integers(len(kinds)))], *map(float, rng.uniform(-20, 20, 2)))
             for i in range(12)]
    oc = OracleCoordinator(profs)
    oc.update(states, tasks, {})
    assert oc.assigned
    by_id = {t[0]: t for t in tasks}
    for r, (tid, u) in oc.assigned.items():
        p, s, (_, kind, x, y) = profs[r], states[r], by_id[tid]
        assert kind in p.type_utility
        d = float(np.hypot(x - s.x, y - s.y))
        bd = float(np.hypot(x - p.base[0], y - p.base[1]))
        assert _same(u, ref_utility(p.weights, p.type_utility[kind], d, s.battery, bd, s.health))
