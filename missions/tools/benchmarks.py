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
from pathlib import Path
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

PLANNERS = ("paper", "greedy", "uncoordinated", "nearest", "oracle", "paper+makespan")
#: Planners that take the paper planner's ``depth`` and ``floor`` (the paper and its
#: extensions); the others get no options.
PAPER_LIKE = ("paper", "paper+makespan")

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


def _bench_config(robots: list[RobotSpec], tasks: list[TaskSpec], planner: str,
                  planner_kwargs: dict[str, Any] | None, seed: int, blackouts: bool,
                  node: NodeConfig | None) -> HarnessConfig:
    """The benches' harness: a 50 kB/s, 0.1 s link, with 60 s on / 60 s off blackouts if
    asked, and a 3000 s cap."""
    link = LinkParams(latency_s=0.1, bandwidth_Bps=50_000.0)
    if blackouts:
        link = LinkParams(latency_s=0.1, bandwidth_Bps=50_000.0,
                          blackouts=periodic_blackouts(60.0, 60.0, 4000.0))
    return HarnessConfig(robots, tasks, planner, dict(planner_kwargs or {}), seed=seed,
                         robot_link=link, max_time_s=3000.0, node=node or NodeConfig())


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
    return _bench_config(robots, tasks, planner, planner_kwargs, seed, blackouts, node)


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
            kw = {"depth": depth, "floor": floor} if p in PAPER_LIKE else {}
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


# ---------------------------------------------------------------------------- coordination bench
# Issue 16: instances where coordination matters — 5 to 10 robots, tasks that several robots
# can do, a common base or spread starts — scored against a true lower bound.

#: Robot archetypes of the coordination bench: speed (m/s) and c(kind) (what it can do).
COORD_ROLES = {
    "scout": (1.6, {"exploration": 10.0, "rock_candidate": 10.0}),
    "walker": (1.0, {"exploration": 10.0, "rock_candidate": 10.0, "ground_analysis": 8.0}),
    "analyser": (1.0, {"exploration": 4.0, "rock_analysis": 14.0, "ground_analysis": 14.0}),
}
#: Task kinds of the coordination bench: kind → (share of the tasks, duration s). Each kind
#: can be done by at least two roles except rock analysis (two or more analysers).
COORD_MIX = {"exploration": (0.4, 4.0), "rock_candidate": (0.25, 8.0),
             "ground_analysis": (0.2, 20.0), "rock_analysis": (0.15, 30.0)}
COORD_ARENA_M = 60.0
COORD_TASKS_PER_ROBOT = 4
#: The small case, solved exactly: robots and tasks.
SMALL_ROBOTS, SMALL_TASKS = 5, 9
HARNESS_TICK_S = HarnessConfig.__dataclass_fields__["tick_s"].default
CASES = ("esric", "base", "spread", "small")


def _coord_team(n: int) -> list[tuple[str, float, dict[str, float]]]:
    n_an = max(2, n // 4)
    n_sc = n // 3
    roles = ["analyser"] * n_an + ["scout"] * n_sc + ["walker"] * (n - n_an - n_sc)
    return [(f"{role}{i}", *COORD_ROLES[role]) for i, role in enumerate(roles)]


def coord_scenario(seed: int, case: str = "base", planner: str = "paper",
                   blackouts: bool = False, planner_kwargs: dict[str, Any] | None = None,
                   node: NodeConfig | None = None) -> HarnessConfig:
    """One instance of the coordination bench.

    Args:
        seed: Instance seed (team size, task positions and kinds, starts).
        case: ``base`` (every robot starts at the base, the arena's centre), ``spread``
            (starts uniform in the arena), ``small`` (:data:`SMALL_ROBOTS` robots with
            spread starts and :data:`SMALL_TASKS` tasks, small enough to solve exactly) or
            ``esric`` (the old ESRIC-like instance, :func:`esric_scenario`).
        planner: Planner name.
        blackouts: All links 60 s on / 60 s off.
        planner_kwargs: Extra planner arguments.
        node: Node timing.
    """
    if case == "esric":
        return esric_scenario(seed, planner, blackouts, planner_kwargs, node)
    if case not in CASES:
        raise ValueError(f"case {case!r}: expected one of {list(CASES)}")
    rng = stream(seed, "coord_bench", case)
    half = COORD_ARENA_M / 2
    n = SMALL_ROBOTS if case == "small" else int(rng.integers(5, 11))
    n_tasks = SMALL_TASKS if case == "small" else COORD_TASKS_PER_ROBOT * n
    kinds = list(COORD_MIX)
    share = np.array([COORD_MIX[k][0] for k in kinds])
    drawn = rng.choice(len(kinds), size=n_tasks, p=share / share.sum())
    # Every kind at least once where there is room, so each role has work.
    for i in range(min(len(kinds), n_tasks)):
        drawn[i] = i
    tasks = []
    for ki in rng.permutation(drawn):
        x, y = rng.uniform(-half, half, size=2)
        tasks.append(TaskSpec(kinds[ki], float(x), float(y), COORD_MIX[kinds[ki]][1]))
    team = _coord_team(n)
    starts = [(0.0, 0.0)] * n if case == "base" else [
        (float(x), float(y)) for x, y in rng.uniform(-half, half, size=(n, 2))]
    robots = [RobotSpec(r, v, dict(caps), s) for (r, v, caps), s in zip(team, starts, strict=True)]
    return _bench_config(robots, tasks, planner, planner_kwargs, seed, blackouts, node)


# ---- lower bounds
# Time in the harness is ticks: a robot moves at most ``speed * tick`` per tick, and the tick
# it arrives at a task already counts as work there. So a robot that works its set S of tasks
# in some order needs at least  Σ_legs length / speed  +  Σ_{k∈S} (⌈w_k / tick⌉ − 1)·tick
# seconds; every bound below uses that per-task work term (``_work_s``), so each holds for
# the harness's measured makespan, not only for continuous time.


def _work_s(duration: float, tick: float) -> float:
    return max(math.ceil(duration / tick - 1e-9) - 1, 0) * tick


def open_tour_s(start: tuple[float, float], points: Sequence[tuple[float, float]],
                speed: float) -> float:
    """Exact shortest open path (seconds at ``speed``) from ``start`` through every point
    (Held–Karp dynamic programme; fine up to ~15 points)."""
    n = len(points)
    if n == 0:
        return 0.0
    d0 = [math.dist(start, p) for p in points]
    d = [[math.dist(p, q) for q in points] for p in points]
    full = 1 << n
    best = [[math.inf] * n for _ in range(full)]
    for j in range(n):
        best[1 << j][j] = d0[j]
    for mask in range(1, full):
        row = best[mask]
        for j in range(n):
            cur = row[j]
            if cur == math.inf or not (mask >> j) & 1:
                continue
            for k in range(n):
                if (mask >> k) & 1:
                    continue
                nm = mask | (1 << k)
                v = cur + d[j][k]
                if v < best[nm][k]:
                    best[nm][k] = v
    return min(best[full - 1]) / speed


def husky_exclusive_bound(seed: int) -> float:
    """Lower bound (s) on the old ESRIC-like instance's makespan from the analyser's
    exclusive work: the exact shortest open tour from the base through its tasks (only the
    Husky can do them) at its speed, plus their work (tick-aware, see :func:`_work_s`).

    Until issue 16 this used a nearest-neighbour tour, which is not a bound (the exact tour
    was shorter on 18 of 20 seeds, by up to 38 s).
    """
    cfg = esric_scenario(seed)
    mine = [t for t in cfg.tasks if t.kind in ("rock_analysis", "ground_analysis")]
    speed = next(v for r, v, _c in ESRIC_TEAM if r == "husky")
    return (open_tour_s(cfg.base, [(t.x, t.y) for t in mine], speed)
            + sum(_work_s(t.duration or 0.0, cfg.tick_s) for t in mine))


def _capable(cfg: HarnessConfig) -> list[list[int]]:
    """Per task, the robots (indices) whose ``type_utility`` names its kind."""
    return [[i for i, r in enumerate(cfg.robots) if t.kind in r.type_utility] for t in cfg.tasks]


def reach_bound(cfg: HarnessConfig) -> float:
    """max over tasks of the fastest capable robot's start→task time plus the work: every
    task must be reached by one of the robots that can do it."""
    cap = _capable(cfg)
    return max(min(math.dist(cfg.robots[i].start, (t.x, t.y)) / cfg.robots[i].speed
                   for i in cap[k]) + _work_s(t.duration or 0.0, cfg.tick_s)
               for k, t in enumerate(cfg.tasks))


def rooted_mst_m(cfg: HarnessConfig) -> float:
    """Length (m) of the minimum spanning tree over the tasks and one root standing for all
    the starts (a task's edge to the root is its distance to the nearest start). The
    robots' routes together join every task to some start, so they are at least this long.
    """
    from scipy.sparse.csgraph import minimum_spanning_tree

    pos = np.array([[t.x, t.y] for t in cfg.tasks])
    starts = np.array([r.start for r in cfg.robots], float)
    n = len(pos)
    w = np.zeros((n + 1, n + 1))
    w[1:, 1:] = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    root = np.hypot(pos[:, None, 0] - starts[None, :, 0], pos[:, None, 1] - starts[None, :, 1])
    w[0, 1:] = w[1:, 0] = root.min(axis=1)
    # Zero-length edges (co-located points) must not vanish from the sparse graph.
    return float(minimum_spanning_tree(np.where(w > 0, w, 1e-12) - np.eye(n + 1) * 1e-12).sum())


def lp_bound(cfg: HarnessConfig, iters: int = 30) -> float:
    """An LP relaxation of the instance (makespan scheduling with travel), pruned.

    Variables: x_rk (robot r does task k, only where r can do k), L_r (metres robot r
    drives) and M (the makespan). For every real schedule, with x integral and L_r its
    route's length:

    * ``Σ_r x_rk = 1`` — every task is done;
    * ``Σ_k d_in(r, k) x_rk ≤ L_r`` — each task in a route is entered by one leg from the
      robot's start or another task, at least ``d_in`` (the nearest of those) long;
    * ``L_r / v_r + Σ_k work_k x_rk ≤ M`` — driving and working take the robot's time;
    * ``Σ_r L_r ≥`` :func:`rooted_mst_m` — the routes join every task to a start;
    * x_rk = 0 where r cannot reach k and work it within M (``start→k / v_r + work_k >
      M``, as in Lenstra–Shmoys–Tardos).

    So the smallest M whose fractional relaxation is feasible is no larger than the true
    makespan: a valid lower bound, found by bisection (the value returned is the largest M
    shown infeasible, or the unpruned LP's optimum: never above it).
    """
    from scipy.optimize import linprog

    robots, tasks = cfg.robots, cfg.tasks
    nr, nt = len(robots), len(tasks)
    pos = np.array([[t.x, t.y] for t in tasks])
    dtt = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    np.fill_diagonal(dtt, np.inf)
    near = dtt.min(axis=1) if nt > 1 else np.full(nt, np.inf)
    work = np.array([_work_s(t.duration or 0.0, cfg.tick_s) for t in tasks])
    cap = _capable(cfg)
    pairs = [(r, k) for k in range(nt) for r in cap[k]]
    reach = np.array([math.dist(robots[r].start, pos[k]) / robots[r].speed + work[k]
                      for r, k in pairs])
    d_in = np.array([min(math.dist(robots[r].start, pos[k]), near[k]) for r, k in pairs])
    mst = rooted_mst_m(cfg)

    def solve(allowed: np.ndarray) -> float:
        """min M over the relaxation on the allowed pairs (inf when infeasible)."""
        idx = np.flatnonzero(allowed)
        nx = len(idx)
        nv = nx + nr + 1  # x..., L_r..., M
        a_eq = np.zeros((nt, nv))
        a_ub = np.zeros((2 * nr + 1, nv))
        for v, i in enumerate(idx):
            r, k = pairs[i]
            a_eq[k, v] = 1.0
            a_ub[r, v] = d_in[i]              # Σ d_in x - L_r ≤ 0
            a_ub[nr + r, v] = work[k]         # L_r / v_r + Σ work x - M ≤ 0
        for r in range(nr):
            a_ub[r, nx + r] = -1.0
            a_ub[nr + r, nx + r] = 1.0 / robots[r].speed
            a_ub[nr + r, -1] = -1.0
        a_ub[2 * nr, nx:nx + nr] = -1.0       # -Σ L_r ≤ -MST
        b_ub = np.zeros(2 * nr + 1)
        b_ub[-1] = -mst
        c = np.zeros(nv)
        c[-1] = 1.0
        res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=np.ones(nt),
                      bounds=[(0, None)] * nv, method="highs")
        return float(res.fun) if res.success else math.inf

    lo = max(solve(np.ones(len(pairs), bool)), reach_bound(cfg))
    hi = max(lo, float(reach.max())) + 1.0
    for _ in range(iters):
        if hi - lo < 0.05:
            break
        mid = 0.5 * (lo + hi)
        if solve(reach <= mid) <= mid:
            hi = mid
        else:
            lo = mid
    return lo


def exact_makespan(cfg: HarnessConfig) -> float:
    """The exact minimum makespan (tick-aware work, straight legs at top speed) by dynamic
    programming: for each robot the shortest open tour over every subset of the tasks it
    can do (Held–Karp), then the best split of the tasks between the robots. No schedule
    the harness can run is faster, so it is the tightest lower bound. Small instances only
    (2^tasks subsets per robot)."""
    tasks, nt = cfg.tasks, len(cfg.tasks)
    full = 1 << nt
    work = [_work_s(t.duration or 0.0, cfg.tick_s) for t in tasks]
    pts = [(t.x, t.y) for t in tasks]
    d = [[math.dist(p, q) for q in pts] for p in pts]
    prev = [0.0] + [math.inf] * (full - 1)  # best makespan of the robots so far, per done-set
    for r in cfg.robots:
        ok = 0
        for k, t in enumerate(tasks):
            if t.kind in r.type_utility:
                ok |= 1 << k
        # Held–Karp over the capable tasks: g[mask] = shortest open tour's time over mask.
        best = [[math.inf] * nt for _ in range(full)]
        for j in range(nt):
            if (ok >> j) & 1:
                best[1 << j][j] = math.dist(r.start, pts[j]) / r.speed
        g = [math.inf] * full
        g[0] = 0.0
        for mask in range(1, full):
            if mask & ~ok:
                continue
            row = best[mask]
            g[mask] = min(row)
            for j in range(nt):
                cur = row[j]
                if cur == math.inf:
                    continue
                for k in range(nt):
                    if (ok >> k) & 1 and not (mask >> k) & 1:
                        v = cur + d[j][k] / r.speed
                        nm = mask | (1 << k)
                        if v < best[nm][k]:
                            best[nm][k] = v
        wsum = [0.0] * full
        for mask in range(1, full):
            low = mask & -mask
            wsum[mask] = wsum[mask ^ low] + work[low.bit_length() - 1]
        cur = [math.inf] * full
        for s in range(full):
            # The robot takes a subset t of s (t ⊆ ok), the robots before it the rest.
            sub = s & ok
            t = sub
            while True:
                v = max(prev[s ^ t], g[t] + wsum[t] if t else 0.0)
                if v < cur[s]:
                    cur[s] = v
                if t == 0:
                    break
                t = (t - 1) & sub
        prev = cur
    return prev[full - 1]


def lower_bound(cfg: HarnessConfig, case: str) -> tuple[float, str]:
    """The best valid lower bound on the instance's makespan and its name."""
    if case == "small":
        return exact_makespan(cfg), "exact"
    if case == "esric":
        return max(husky_exclusive_bound(cfg.seed), lp_bound(cfg)), "max(husky exact tour, LP)"
    return lp_bound(cfg), "pruned LP"


# ---- the bench

def _one_coord(args: tuple[str, int, str, bool, dict[str, Any]]
               ) -> tuple[str, int, str, bool, dict[str, Any]]:
    case, seed, planner, blackouts, kw = args
    r = run(coord_scenario(seed, case, planner, blackouts, kw))
    return case, seed, planner, blackouts, {
        "makespan_s": r.makespan_s, "duplicated_work_s": r.duplicated_work_s,
        "duplicated_walk_m": r.duplicated_walk_m, "travel_m": sum(r.travel_m.values())}


def _sign_test(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """Per-seed wins of a over b (smaller makespan), a two-sided sign test on non-ties."""
    from scipy.stats import binomtest

    wins = sum(1 for x, y in zip(a, b, strict=True) if x < y)
    losses = sum(1 for x, y in zip(a, b, strict=True) if x > y)
    n = wins + losses
    p = binomtest(wins, n, 0.5).pvalue if n else 1.0
    return {"wins": wins, "losses": losses, "ties": len(a) - n, "p_value": round(float(p), 4)}


def _run_jobs(jobs: list[tuple], workers: int, results_path: str | None) -> list[tuple]:
    """Run coordination-bench jobs; with ``results_path``, one JSON line per finished run
    is appended there and runs already in it are not run again (a long bench resumes)."""
    import json
    from concurrent.futures import as_completed

    done: dict[tuple, dict[str, Any]] = {}
    if results_path is not None and Path(results_path).exists():
        for line in Path(results_path).read_text().splitlines():
            r = json.loads(line)
            done[(r["case"], r["seed"], r["planner"], r["blackouts"], r["kw"])] = r["m"]

    def key(j: tuple) -> tuple:
        return (j[0], j[1], j[2], j[3], json.dumps(j[4], sort_keys=True))

    todo = [j for j in jobs if key(j) not in done]

    def keep(res: tuple, kw: dict[str, Any]) -> None:
        c, s, p, bo, m = res
        done[(c, s, p, bo, json.dumps(kw, sort_keys=True))] = m
        if results_path is not None:
            with open(results_path, "a") as f:
                f.write(json.dumps({"case": c, "seed": s, "planner": p, "blackouts": bo,
                                    "kw": json.dumps(kw, sort_keys=True), "m": m}) + "\n")

    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            futs = {ex.submit(_one_coord, j): j for j in todo}
            for f in as_completed(futs):
                keep(f.result(), futs[f][4])
    else:
        for j in todo:
            keep(_one_coord(j), j[4])
    return [(j[0], j[1], j[2], j[3], done[key(j)]) for j in jobs]


def bench_coordination(seeds: Iterable[int] = range(1, 21), cases: Sequence[str] = CASES,
                       planners: Sequence[str] = PLANNERS, depth: int = 4,
                       floor: str = "min_bid", workers: int = 2,
                       paper_kwargs: dict[str, Any] | None = None,
                       results_path: str | None = None) -> dict[str, Any]:
    """Planners on instances where coordination matters, against a true lower bound.

    For each case (:func:`coord_scenario`) and link condition (perfect; 60 s on / 60 s off
    blackouts), per planner: median makespan, the median of the per-seed ratio to the
    instance's lower bound (:func:`lower_bound`), wins against greedy per seed with a sign
    test (``scipy.stats.binomtest``), and the median duplicated work and walk.

    Args:
        seeds: Instance seeds.
        cases: Which cases.
        planners: Planner names (``greedy`` is the reference for wins).
        depth: The paper planner's look-ahead depth.
        floor: The paper planner's ``max(U_i)`` floor when nobody bid.
        workers: Processes (1: run in this process).
        paper_kwargs: Extra arguments of the paper planner (e.g. ``spread_per_m``).
        results_path: A JSON-lines file of finished runs to append to and resume from.
    """
    seeds = list(seeds)
    bounds = {c: {s: lower_bound(coord_scenario(s, c), c) for s in seeds} for c in cases}
    jobs = []
    for bo in (False, True):
        for p in planners:
            for c in cases:
                kw = {}
                if p == "paper":
                    kw = {"depth": depth, "floor": floor, **(paper_kwargs or {})}
                elif p in PAPER_LIKE:
                    kw = {"depth": depth, "floor": floor}
                jobs += [(c, s, p, bo, kw) for s in seeds]
    out = _run_jobs(jobs, workers, results_path)
    got: dict[tuple[str, bool, str], dict[int, dict[str, Any]]] = {}
    for c, s, p, bo, m in out:
        got.setdefault((c, bo, p), {})[s] = m
    report: dict[str, Any] = {}
    for c in cases:
        lb = [bounds[c][s][0] for s in seeds]
        entry: dict[str, Any] = {
            "lower_bound": {"kind": bounds[c][seeds[0]][1],
                            "median_s": round(float(np.median(lb)), 1)},
            "robots": sorted({len(coord_scenario(s, c).robots) for s in seeds}),
            "tasks": sorted({len(coord_scenario(s, c).tasks) for s in seeds}),
        }
        for bo in (False, True):
            per: dict[str, Any] = {}
            greedy = [got[(c, bo, "greedy")][s]["makespan_s"] for s in seeds] \
                if "greedy" in planners else None
            for p in planners:
                ms = [got[(c, bo, p)][s]["makespan_s"] for s in seeds]
                ratio = [m / b for m, b in zip(ms, lb, strict=True)]
                assert min(ratio) >= 1.0 - 1e-9, f"{c} {p}: makespan below the lower bound"
                per[p] = {
                    "makespan_s_median": round(float(np.median(ms)), 1),
                    "ratio_to_bound_median": round(float(np.median(ratio)), 3),
                    "ratio_to_bound_min": round(float(min(ratio)), 3),
                    "duplicated_work_s_median": round(float(np.median(
                        [got[(c, bo, p)][s]["duplicated_work_s"] for s in seeds])), 1),
                    "duplicated_walk_m_median": round(float(np.median(
                        [got[(c, bo, p)][s]["duplicated_walk_m"] for s in seeds])), 1),
                    "unfinished": sum(1 for m in ms if not math.isfinite(m)),
                }
                if greedy is not None and p != "greedy":
                    per[p]["vs_greedy"] = _sign_test(ms, greedy)
                    per[p]["makespan_over_greedy_median"] = round(float(np.median(
                        [m / g for m, g in zip(ms, greedy, strict=True)])), 3)
            entry["blackouts" if bo else "perfect"] = per
        report[c] = entry
    return {"cases": report, "seeds": seeds, "depth": depth, "floor": floor,
            "paper_kwargs": dict(paper_kwargs or {}),
            "setup": {"roles": {k: {"speed": v, "kinds": sorted(c)}
                                for k, (v, c) in COORD_ROLES.items()},
                      "mix": {k: {"share": s, "duration_s": d} for k, (s, d) in COORD_MIX.items()},
                      "arena_m": COORD_ARENA_M, "tasks_per_robot": COORD_TASKS_PER_ROBOT,
                      "small": {"robots": SMALL_ROBOTS, "tasks": SMALL_TASKS},
                      "blackouts": "all links 60 s on / 60 s off", "tick_s": HARNESS_TICK_S}}
