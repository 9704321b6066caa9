"""``paper+makespan``: the paper's planner with a makespan-aware allocation (issue 16).

The paper's Algorithm 1 values a task by ``o_i = u_i − max(U_i)``: its own utility against
the best bid another robot broadcast for it. Those bids exist only for the few tasks in the
others' plans, the utility is in metres (a fast robot and a slow one at the same distance
look alike) and nothing in it sees *when the team finishes*. On the coordination bench
(:func:`missions.tools.benchmarks.bench_coordination`) that leaves the robots that alone
can do some kinds (the analysers) working shared tasks while the others idle, and the
makespan at 1.3–2 × the lower bound.

This extension keeps everything of the paper's planner that coordination relies on — the
candidate set (claims respected, contests by ``contest_margin``), the step utilities (the
paper's utility at the estimated state, so claims, lease refreshes, contests and the bids it
broadcasts compare like with like with every other robot) and the reservations after a
robot loss — and changes only *which* tasks it picks and in what order:

1. **Team estimate from the replica.** Every teammate holding a live claim is an active
   robot; it is taken to be at its claimed task, free once that task's duration has passed.
   Its capabilities are the kinds it was seen claiming or completing (or the ``team``
   roster, when the mission gives one); its speed is the roster's, else this robot's own.
   A teammate without a live claim is left out (idle robots claim within a planning
   period; a dead one must not be counted on).
2. **A simulated team schedule, in time.** Over the open tasks, each robot's completion
   time of a task is its free time plus the straight-line travel at its speed plus the
   task's duration. The *sufferage* rule (a regret rule: Maheswaran et al. 1999, as used
   in market-based multi-robot allocation) repeatedly assigns the task whose best robot's
   advantage over the second-best robot is largest (a task only one robot can do first),
   to that best robot, and moves that robot on. So scarce robots are booked for the work
   only they can do, and shared work goes to whoever would finish it soonest.
3. **The plan** is this robot's own tasks of that schedule, in order, up to ``depth``,
   with the paper's utilities (exact path lengths) as step utilities and bids.

It is decentralized: each robot runs it on its own replica (claims, completions) and never
sees another robot's state except through them. Where the schedule gives this robot no
task (all open work is estimated to be done sooner by teammates) it falls back to the
paper's choice, so a stale estimate never leaves work undone; it also falls back for a
recharge (the paper's battery term decides those) and for reservations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from autonomy.health import expected_performance
from autonomy.planner import (
    EstState,
    Plan,
    PlanContext,
    PlanStep,
    _Cands,
    _utility,
    candidates,
    select_plan,
)
from autonomy.tasks import Stage, kind_index, kind_names
from autonomy.utility import EuclideanPathCost, PathCostProvider, utility

INF = math.inf


@dataclass(slots=True)
class Mate:
    """A teammate as this robot estimates it.

    Attributes:
        robot_id: Its id.
        x: Estimated position x (its claimed task).
        y: Estimated position y.
        free_s: Sim time it is estimated to be free.
        speed: Its speed (m/s).
        kinds: Kind indices it can do.
    """

    robot_id: str
    x: float
    y: float
    free_s: float
    speed: float
    kinds: frozenset[int]


def team_estimate(ctx: PlanContext, team: Mapping[str, tuple[float, Sequence[str]]] | None
                  ) -> list[Mate]:
    """The active teammates, estimated from the replica (see the module docstring).

    Args:
        ctx: This robot's planning context.
        team: Optional roster, robot id → (speed m/s, kinds it can do).
    """
    me, now = ctx.profile.robot_id, ctx.now
    seen: dict[str, set[int]] = {}
    claim: dict[str, tuple[int, float, float, float]] = {}  # id → (version, x, y, free)
    for t in ctx.db.tasks:
        if not t.owner or t.owner == me:
            continue
        if t.stage == Stage.DONE or (t.stage == Stage.LIVE and t.lease > now):
            seen.setdefault(t.owner, set()).add(kind_index(t.kind))
        if t.stage == Stage.LIVE and t.lease > now:
            prev = claim.get(t.owner)
            if prev is None or t.version > prev[0]:  # the latest claim is the one it pursues
                claim[t.owner] = (t.version, t.x, t.y, now + float(t.duration or 0.0))
    mates = []
    for rid in sorted(claim):
        _v, x, y, free = claim[rid]
        if team is not None and rid in team:
            speed, kinds = team[rid]
            ks = frozenset(kind_index(k) for k in kinds if k in kind_names())
        else:
            speed, ks = ctx.profile.speed, frozenset(seen.get(rid, ()))
        mates.append(Mate(rid, x, y, free, float(speed), ks))
    return mates


def sufferage_schedule(pos: np.ndarray, dur: np.ndarray, capable: np.ndarray,
                       start: np.ndarray, free_s: np.ndarray, speed: np.ndarray,
                       me: int = 0, stop_after: int | None = None,
                       bias: np.ndarray | None = None,
                       value: np.ndarray | None = None) -> list[int]:
    """A team schedule by the sufferage rule; returns robot ``me``'s tasks in order.

    Args:
        pos: Task positions (N, 2).
        dur: Task durations (N,).
        capable: (R, N) which robot can do which task.
        start: Robot positions (R, 2).
        free_s: When each robot is free (R,).
        speed: Robot speeds (R,).
        me: The robot whose tasks are returned.
        stop_after: Stop once ``me`` has this many tasks (None: schedule every task).
        bias: Seconds taken off ``me``'s completion time per task (hysteresis).
        value: Per task, seconds its type value is worth; among tasks of equal regret
            (those only one robot can do, above all) the earliest completion less its
            value goes first, so a robot's exclusive work keeps the mission's priorities.

    Returns:
        Indices of the tasks assigned to ``me``, in assignment order.
    """
    n_r, n = capable.shape
    if n == 0:
        return []
    sp = np.maximum(speed, 1e-9)

    def row(r: int, p: np.ndarray, t0: float) -> np.ndarray:
        d = np.hypot(pos[:, 0] - p[0], pos[:, 1] - p[1])
        c = t0 + d / sp[r] + dur
        if r == me and bias is not None:
            c = c - bias
        return np.where(capable[r], c, INF)

    cost = np.stack([row(r, start[r], float(free_s[r])) for r in range(n_r)])
    left = np.ones(n, dtype=bool)
    mine: list[int] = []
    while left.any():
        cols = np.flatnonzero(left)
        sub = cost[:, cols]
        if n_r > 1:
            two = np.partition(sub, 1, axis=0)
            b1, b2 = two[0], two[1]
        else:
            b1, b2 = sub[0], np.full(len(cols), INF)
        ok = np.isfinite(b1)
        if not ok.any():
            break
        # Sufferage: the regret of not giving the task to its best robot; a task only one
        # robot can do has infinite regret. Ties: the earliest completion less the task's
        # value, then lowest index.
        with np.errstate(invalid="ignore"):
            suff = np.where(ok, np.where(np.isfinite(b2), b2 - b1, INF), -INF)
        top = suff.max()
        cand = np.flatnonzero(suff == top)
        key = b1[cand] if value is None else b1[cand] - value[cols[cand]]
        k = int(cand[np.argmin(key)])
        i = int(cols[k])
        r = int(np.argmin(cost[:, i]))
        left[i] = False
        cost[:, i] = INF
        if r == me:
            mine.append(i)
            if stop_after is not None and len(mine) >= stop_after:
                break
        done = float(cost_at(start, r, pos, i, free_s, sp, dur))
        start[r] = pos[i]
        free_s[r] = done
        cost[r] = np.where(left, row(r, start[r], done), INF)
    return mine


def cost_at(start: np.ndarray, r: int, pos: np.ndarray, i: int, free_s: np.ndarray,
            sp: np.ndarray, dur: np.ndarray) -> float:
    """Completion time of task ``i`` by robot ``r`` from its current state."""
    return float(free_s[r] + math.dist(start[r], pos[i]) / sp[r] + dur[i])


class MakespanPlanner:
    """The paper's planner, allocating by a simulated team schedule (module docstring).

    Args:
        depth: Planning depth (this robot's tasks of the schedule in the plan).
        path: Path-length provider (exact path lengths of the plan's steps).
        floor: The paper's ``max(U_i)`` floor (for the fallback plan).
        hysteresis: Margin another task must beat the current one by: in the schedule,
            seconds off the current task's completion time; in the fallback, utility.
        contest_margin: Claimed tasks become candidates when our utility beats the claim
            utility by this much (None: never contest).
        team: Optional roster, robot id → (speed m/s, kinds); without it capabilities are
            learnt from the replica and teammates are taken to move at this robot's speed.
    """

    name = "paper+makespan"
    respects_claims = True
    uses_bids = True

    def __init__(self, depth: int = 3, path: PathCostProvider | None = None,
                 floor: str = "min_bid", hysteresis: float = 2.0,
                 contest_margin: float | None = 5.0,
                 team: Mapping[str, tuple[float, Sequence[str]]] | None = None) -> None:
        self.depth = depth
        self.path = path or EuclideanPathCost()
        self.floor = floor
        self.hysteresis = hysteresis
        self.contest_margin = contest_margin
        self.team = dict(team) if team is not None else None
        #: Cycles planned by the schedule vs by the paper's fallback (for diagnostics).
        self.scheduled = 0
        self.fallbacks = 0

    def _fallback(self, ctx: PlanContext, c: _Cands) -> Plan:
        self.fallbacks += 1
        return select_plan(ctx, c, self.depth, self.path, self.hysteresis)

    def plan(self, ctx: PlanContext) -> Plan:
        """This cycle's plan: this robot's part of the simulated team schedule."""
        c = candidates(ctx, True, True, self.floor, self.contest_margin)
        db, prof, s0 = ctx.db, ctx.profile, ctx.state
        if len(c.slot) == 0 or ctx.reserved or c.recharge.any():
            return self._fallback(ctx, c)
        # Tasks this robot may take now: feasible (battery, contest bars) on the straight
        # line, which is the best case of any path.
        e = np.hypot(c.pos[:, 0] - s0.x, c.pos[:, 1] - s0.y)
        feas = np.isfinite(_utility(prof, c, np.arange(len(c.slot)), e, s0, ctx.battery_per_m))
        cur = db.slot(ctx.current) if ctx.current is not None and ctx.current in db else -1
        locked_i = -1
        if ctx.locked and cur >= 0:
            hit = np.flatnonzero(c.slot == cur)
            locked_i = int(hit[0]) if len(hit) else -1
        # The open work of the team: open tasks nobody else holds, whether or not this
        # robot can do them (the teammates' share of the load shapes its own).
        n = db.n
        open_ = (db.stage[:n] == Stage.LIVE) & ~db.foreign[:n] & (db.other_until[:n] <= ctx.now)
        open_[c.slot] = False
        others = np.flatnonzero(open_)
        slots = np.concatenate([c.slot, others])
        pos = np.concatenate([c.pos, db.pos[others]]) if len(others) else c.pos.copy()
        dur = db.duration[slots].astype(float)
        mates = team_estimate(ctx, self.team)
        kinds = db.kind[slots]
        cap = np.zeros((1 + len(mates), len(slots)), dtype=bool)
        cap[0, : len(c.slot)] = feas
        for j, m in enumerate(mates, start=1):
            cap[j] = np.isin(kinds, list(m.kinds)) if m.kinds else False
        start = np.array([[s0.x, s0.y]] + [[m.x, m.y] for m in mates], dtype=float)
        free = np.array([ctx.now] + [max(m.free_s, ctx.now) for m in mates], dtype=float)
        speed = np.array([prof.speed] + [m.speed for m in mates], dtype=float)
        # The type value c(kind) in seconds at this robot's speed (the paper's utility puts
        # w_type·c against w_path·metres): it orders work of equal regret, e.g. the Husky's
        # rock analyses (c 80) before its ground analyses (c 50) in ESRIC.
        value = np.zeros(len(slots))
        value[: len(c.slot)] = (prof.weights.type * c.type_u
                                / max(prof.weights.path * prof.speed, 1e-9))
        bias = np.zeros(len(slots))
        if cur >= 0:
            bias[slots == cur] = self.hysteresis
        if locked_i >= 0:
            # Executing: it stays first; the schedule goes on from there.
            first = [locked_i]
            cap[:, locked_i] = False
            start[0] = c.pos[locked_i]
            free[0] = ctx.now + float(c.dur[locked_i])
            mine = first + sufferage_schedule(pos, dur, cap, start, free, speed,
                                              stop_after=self.depth - 1, value=value)
        else:
            mine = sufferage_schedule(pos, dur, cap, start, free, speed,
                                      stop_after=self.depth, bias=bias, value=value)
        if not mine:
            return self._fallback(ctx, c)
        plan = self._steps(ctx, c, mine)
        if not plan.steps:
            return self._fallback(ctx, c)
        self.scheduled += 1
        return plan

    def _steps(self, ctx: PlanContext, c: _Cands, order: list[int]) -> Plan:
        """Plan steps for candidate indices ``order`` with the paper's utilities."""
        prof, db = ctx.profile, ctx.db
        s = EstState(ctx.state.x, ctx.state.y, ctx.state.battery, ctx.state.health,
                     ctx.state.t)
        per_m = ctx.battery_per_m
        plan = Plan()
        ids = db.ids()
        for i in order:
            plen = float(self.path.distances((s.x, s.y), c.pos[i: i + 1])[0])
            plan.exact_queries += 1
            u = float(_utility(prof, c, np.array([i]), np.array([plen]), s, per_m)[0])
            if not math.isfinite(u):
                break  # unreachable on the map or out of battery: the plan ends here
            ut = utility(prof.weights, float(c.type_u[i]), plen, s.battery,
                         float(c.base_dist[i]), s.health)
            nb = s.battery - plen * per_m - c.dur[i] * prof.battery_per_s_task
            after = EstState(float(c.pos[i, 0]), float(c.pos[i, 1]), nb, s.health,
                             s.t + plen / max(prof.speed * expected_performance(s.health), 1e-9)
                             + float(c.dur[i]))
            plan.steps.append(PlanStep(ids[int(c.slot[i])], int(c.slot[i]), u,
                                       u - float(c.ref[i]), after,
                                       {"type": float(ut.type), "path": float(ut.path),
                                        "battery": float(ut.battery),
                                        "health": float(ut.health)}))
            s = after
        return plan
