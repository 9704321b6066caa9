"""Planner and allocation benchmarks (pure functions returning JSON-able dicts).

* :func:`bench_planner`: wall-clock time of one planning cycle (depth 3, Euclidean path
  provider) at several team/task sizes, and of merging two 10,000-task replicas through
  the real codec (anti-entropy: digest → summary → deltas).
* :func:`bench_allocation`: the ESRIC-like point-robot mission (3 robots, 60 tasks) for
  every planner, with perfect links and with 60 s on / 60 s off blackouts, over seeds.

This is the only module of :mod:`autonomy` that reads the wall clock (for timing).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from autonomy.agent_sync import NodeConfig, RobotState, TaskNode
from autonomy.baselines import make_planner
from autonomy.codec import Codec
from autonomy.network import LinkParams, SimNetwork, periodic_blackouts
from autonomy.planner import EstState, PlanContext
from autonomy.seeding import stream
from autonomy.taskdb import TaskDB
from autonomy.tasks import kind_names
from autonomy.utility import RobotProfile, Weights
from missions.tools.harness import HarnessConfig, RobotSpec, TaskSpec, run

PLANNERS = ("paper", "greedy", "uncoordinated", "nearest", "oracle")

# ---------------------------------------------------------------------------- planner bench

_ALL_KINDS = {"exploration": 10.0, "rock_candidate": 12.0, "rock_analysis": 15.0,
              "ground_analysis": 8.0}


def _random_db(rng: np.random.Generator, n: int, robot: str = "r0", creator: str = "mc",
               extent: float = 200.0) -> TaskDB:
    src = TaskDB(creator)
    kinds = list(_ALL_KINDS)
    for _ in range(n):
        src.create_task(kinds[int(rng.integers(len(kinds)))],
                        (float(rng.uniform(-extent, extent)), float(rng.uniform(-extent, extent))))
    db = TaskDB(robot)
    db.merge_many(src.tasks)
    return db


def _time_cycles(robots: int, tasks: int, depth: int, reps: int, seed: int = 0
                 ) -> tuple[float, float]:
    rng = stream(seed, "planner_bench", "tasks")
    extent = 10.0 * math.sqrt(tasks)
    db = _random_db(rng, tasks, extent=extent)
    prof = RobotProfile("r0", dict(_ALL_KINDS), Weights(), (0.0, 0.0), 1.0, 0.001)
    planner = make_planner("paper", depth=depth)
    ids = db.ids()
    times = []
    for k in range(reps):
        # The other robots' bids: depth bids each, as a node would hold them.
        om = np.full(db.n, -np.inf)
        for _ in range(robots - 1):
            sl = rng.integers(db.n, size=depth)
            om[sl] = np.maximum(om[sl], rng.uniform(-100, 0, size=depth))
        s = EstState(float(rng.uniform(-extent, extent)), float(rng.uniform(-extent, extent)),
                     0.8, 1.0, float(k))
        cur = ids[int(rng.integers(len(ids)))]
        t0 = time.perf_counter()
        planner.plan(PlanContext(db, prof, s, float(k), 0.001, om, cur))
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), float(np.percentile(times, 95))


def _time_sync(n: int, seed: int = 0) -> dict[str, Any]:
    """Two replicas of the same ``n`` tasks that each changed a tenth of them apart.

    ``merge_ms`` times joining the other replica's full decoded state (n tasks) into one
    replica; ``bytes`` is what the nodes' own anti-entropy (digest → summary → deltas,
    no eager push) put on the link until both snapshot hashes agreed.
    """
    rng = stream(seed, "sync_bench", "tasks")
    base = _random_db(rng, n, robot="a")
    ids = base.ids()
    net = SimNetwork(stream(seed, "sync_bench", "network"),
                     LinkParams(latency_s=0.01, bandwidth_Bps=math.inf))
    na = TaskNode("a", RobotProfile("a", {}), None, net.add_node("a"))
    nb = TaskNode("b", RobotProfile("b", {}), None, net.add_node("b"))
    for node in (na, nb):
        node.db.merge_many(base.tasks)
    for i in rng.choice(len(ids), n // 10, replace=False):
        na.db.claim(ids[i], float(rng.uniform(-50, 0)), 0.0, 1e6)
    for i in rng.choice(len(ids), n // 10, replace=False):
        nb.db.complete(ids[i])
    na.db.pop_dirty()
    nb.db.pop_dirty()  # drop the eager pushes: measure the repair path alone
    codec = Codec("b")
    frames = [codec.encode_delta(list(nb.db.tasks)[i: i + 1000]) for i in range(0, n, 1000)]
    decoded = [t for f in frames for t in Codec("a").decode(f).payload]
    probe = TaskDB("a")
    probe.merge_many(na.db.tasks)
    t0 = time.perf_counter()
    probe.merge_many(decoded, owned=True)
    merge_ms = (time.perf_counter() - t0) * 1e3
    full_bytes = sum(len(f) for f in frames)
    t, rounds = 0.0, 0
    t0 = time.perf_counter()
    while na.db.snapshot_hash() != nb.db.snapshot_hash() and rounds < 200:
        net.advance(t)
        for node in (na, nb):
            node.tick(t, RobotState(0.0, 0.0))
        rounds += 1
        t += 0.5
    sync_ms = (time.perf_counter() - t0) * 1e3
    st = net.stats()
    return {"tasks": n, "merge_ms": round(merge_ms, 2), "bytes": int(st["bytes_delivered"]),
            "full_state_bytes": full_bytes, "sync_wall_ms": round(sync_ms, 1),
            "sim_s_to_converge": t, "converged": na.db.snapshot_hash() == nb.db.snapshot_hash(),
            "diverged_tasks": 2 * (n // 10)}


def bench_planner(reps: int = 200) -> dict[str, Any]:
    """Planning-cycle times and replica sync cost.

    Returns:
        ``{"cases": [{"robots", "tasks", "depth", "cycle_ms_median", "cycle_ms_p95"}],
        "sync": {"tasks", "merge_ms", "bytes", ...}}``
    """
    cases = []
    for robots, tasks in ((3, 100), (10, 1000), (30, 5000)):
        med, p95 = _time_cycles(robots, tasks, 3, reps if tasks < 5000 else max(reps // 4, 20))
        cases.append({"robots": robots, "tasks": tasks, "depth": 3,
                      "cycle_ms_median": round(med, 4), "cycle_ms_p95": round(p95, 4)})
    return {"cases": cases, "sync": _time_sync(10_000), "path_provider": "euclidean"}


# ---------------------------------------------------------------------------- allocation

#: ESRIC-like team: Spot fast and legged, ANYmal legged, Husky (+UR10) the only analyser.
ESRIC_TEAM = (
    ("spot", 1.6, {"exploration": 10.0, "rock_candidate": 10.0}),
    ("anymal", 1.0, {"exploration": 10.0, "rock_candidate": 10.0}),
    ("husky", 1.0, {"exploration": 4.0, "rock_analysis": 14.0, "ground_analysis": 14.0}),
)
#: Task mix of the allocation bench: kind → (count, duration s).
ESRIC_MIX = {"exploration": (38, 4.0), "rock_candidate": (14, 8.0),
             "rock_analysis": (4, 12.0), "ground_analysis": (4, 8.0)}
ARENA_M = 50.0


def esric_scenario(seed: int, planner: str = "paper", blackouts: bool = False,
                   planner_kwargs: dict[str, Any] | None = None,
                   node: NodeConfig | None = None) -> HarnessConfig:
    """The allocation-bench mission for one seed.

    Tasks are uniform in a 50 m × 50 m arena around the base at (0, 0), where all robots
    start.
    """
    rng = stream(seed, "allocation_bench")
    tasks = []
    for kind, (count, dur) in ESRIC_MIX.items():
        for _ in range(count):
            x, y = rng.uniform(-ARENA_M / 2, ARENA_M / 2, size=2)
            tasks.append(TaskSpec(kind, float(x), float(y), dur))
    order = rng.permutation(len(tasks))  # creation order must not encode the kind
    tasks = [tasks[i] for i in order]
    robots = [RobotSpec(r, v, dict(caps), (0.0, 0.0)) for r, v, caps in ESRIC_TEAM]
    link = LinkParams(latency_s=0.1, bandwidth_Bps=50_000.0)
    if blackouts:
        link = LinkParams(latency_s=0.1, bandwidth_Bps=50_000.0,
                          blackouts=periodic_blackouts(60.0, 60.0, 4000.0))
    return HarnessConfig(robots, tasks, planner, dict(planner_kwargs or {}), seed=seed,
                         robot_link=link, max_time_s=3000.0, node=node or NodeConfig())


def _one(args: tuple[int, str, bool, dict[str, Any]]) -> tuple[str, bool, int, dict[str, Any]]:
    seed, planner, blackouts, kw = args
    r = run(esric_scenario(seed, planner, blackouts, kw))
    return planner, blackouts, seed, {"makespan_s": r.makespan_s,
                                      "travel_m": sum(r.travel_m.values()),
                                      "duplicated_work_s": r.duplicated_work_s,
                                      "done_by": r.done_by}


def _stats(vals: Sequence[float]) -> dict[str, float]:
    a = np.asarray(vals, dtype=float)
    return {"median": round(float(np.median(a)), 2), "min": round(float(a.min()), 2),
            "max": round(float(a.max()), 2)}


def husky_exclusive_bound(seed: int) -> float:
    """Lower bound of the analyser's exclusive work (s): its task durations plus a
    nearest-neighbour tour from the base, at its speed; reported to show the workload is
    balanced (it must stay well below the makespan)."""
    cfg = esric_scenario(seed)
    mine = [t for t in cfg.tasks if t.kind in ("rock_analysis", "ground_analysis")]
    pos, total = (0.0, 0.0), sum(t.duration or 0.0 for t in mine)
    left = list(mine)
    while left:
        t = min(left, key=lambda t: math.dist(pos, (t.x, t.y)))
        total += math.dist(pos, (t.x, t.y)) / 1.0
        pos = (t.x, t.y)
        left.remove(t)
    return total


def bench_allocation(seeds: Iterable[int] = range(1, 21), depth: int = 4, floor: str = "min_bid",
                     workers: int = 2, planners: Sequence[str] = PLANNERS) -> dict[str, Any]:
    """Makespan, travel and duplicated work of every planner, perfect links vs blackouts.

    Args:
        seeds: Scenario seeds.
        depth: The paper planner's look-ahead depth.
        floor: The paper planner's ``max(U_i)`` floor when nobody bid.
        workers: Processes (1: run in this process).
        planners: Planner names to compare.

    Returns:
        ``{"conditions": {cond: {planner: {"makespan_s": {median,min,max}, "travel_m":
        {median}, "duplicated_work_s": {median}}}}, "ratios": {...}, "depth": int, ...}``
    """
    seeds = list(seeds)
    jobs = []
    for bo in (False, True):
        for p in planners:
            kw = {"depth": depth, "floor": floor} if p == "paper" else {}
            jobs += [(s, p, bo, kw) for s in seeds]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            out = list(ex.map(_one, jobs, chunksize=4))
    else:
        out = [_one(j) for j in jobs]
    res: dict[str, dict[str, dict[str, list[float]]]] = {}
    for p, bo, _seed, m in out:
        c = res.setdefault("blackouts" if bo else "perfect", {}).setdefault(
            p, {"makespan_s": [], "travel_m": [], "duplicated_work_s": []})
        for k in c:
            c[k].append(m[k])
    conds: dict[str, Any] = {}
    for cond, per in res.items():
        conds[cond] = {p: {"makespan_s": _stats(v["makespan_s"]),
                           "travel_m": {"median": round(float(np.median(v["travel_m"])), 1)},
                           "duplicated_work_s": {
                               "median": round(float(np.median(v["duplicated_work_s"])), 1)}}
                       for p, v in per.items()}
    ratios: dict[str, Any] = {}
    for cond, per in conds.items():
        if "paper" not in per:
            continue
        pm = per["paper"]["makespan_s"]["median"]
        pd = per["paper"]["duplicated_work_s"]["median"]
        ratios[cond] = {f"paper/{p}": round(pm / per[p]["makespan_s"]["median"], 3)
                        for p in per if p != "paper"}
        ratios[cond].update({f"dup paper/{p}": round(pd / max(per[p]["duplicated_work_s"]
                                                              ["median"], 1e-9), 3)
                             for p in ("uncoordinated", "greedy") if p in per})
    bounds = [husky_exclusive_bound(s) for s in seeds]
    return {"conditions": conds, "ratios": ratios, "depth": depth, "floor": floor,
            "seeds": seeds,
            "setup": {"robots": [{"id": r, "speed": v, "kinds": sorted(c)}
                                 for r, v, c in ESRIC_TEAM],
                      "mix": {k: {"count": n, "duration_s": d}
                              for k, (n, d) in ESRIC_MIX.items()},
                      "arena_m": ARENA_M, "blackouts": "all links 60 s on / 60 s off",
                      "husky_exclusive_bound_s_median": round(float(np.median(bounds)), 1),
                      "kinds_registered": kind_names()}}
