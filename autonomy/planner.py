"""The paper's task planner (Algorithm 1) with a branch-and-bound utility filter.

Each planning cycle, for depth d = 1..D:

1. for every candidate task i: ``u_i = Σ_j w_j u_j`` at the estimated state s;
2. ``o_i = u_i − max(U_i)``, ``U_i`` = the other robots' fresh plan bids for i (bids older
   than ``bid_max_age_s`` are ignored; where nobody bid, ``max(U_i)`` is the *floor*);
3. append the task with the highest ``o_i`` (ties → lowest replica slot, so every planner
   variant is deterministic) and estimate the state after it: pose at the task, battery
   minus path length × learned consumption per metre minus duration × consumption per
   second, health unchanged, time plus travel (at the speed its health lets it expect,
   :func:`autonomy.health.expected_performance`) and task duration.

The fast filter (paper §2.2) is a branch-and-bound: with Euclidean distance ≤ path length
the Euclidean utility is an upper bound of the exact one, so exact path queries are made
only for tasks whose bound can still beat the best exact value; it returns exactly the plan
of exhaustive evaluation (``exhaustive=True``), which the tests check.

Floors for ``max(U_i)`` when nobody bid (``floor`` option), chosen by measurement
(:mod:`missions.tools.benchmarks`):

* ``"zero"``: ``max(U_i) = 0``, i.e. ``o_i = u_i`` (behaves like greedy for unbid tasks);
* ``"min_bid"``: the lowest fresh bid any other robot made this cycle (a "typical
  competitor" level; unbid tasks then compete on the same scale as bid ones).

Hysteresis: at depth 1 the current task gets ``+hysteresis`` so the robot keeps it unless
another task beats it by that margin. Contest: a task claimed by another robot is a
candidate only when our utility beats its claim utility by ``contest_margin`` — this is how
a damaged robot (health feature lower) loses its tasks to healthy ones (paper §2.5); the
higher claim then wins the merge (§2.4).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Protocol

import numpy as np

from autonomy.health import expected_performance
from autonomy.taskdb import TaskDB
from autonomy.tasks import Stage, kind_index
from autonomy.utility import (
    EuclideanPathCost,
    PathCostProvider,
    RobotProfile,
    UtilityTerms,
    utility,
)

NEG = -np.inf
_RECHARGE = kind_index("recharge")


@dataclass(slots=True)
class EstState:
    """(Estimated) robot state used by the planner.

    ``spread_m``, ``spread_battery`` and ``spread_s`` are the standard deviations of the
    position, battery and time estimates (0: known, as the current state is); they grow
    along a plan only when the planner's ``spread_per_m`` is set (§3.3).
    """

    x: float
    y: float
    battery: float = 1.0
    health: float = 1.0
    t: float = 0.0
    spread_m: float = 0.0
    spread_battery: float = 0.0
    spread_s: float = 0.0


@dataclass(slots=True)
class PlanStep:
    """One selected task with its utility, optimality and the state after it."""

    task_id: str
    slot: int
    utility: float
    optimality: float
    after: EstState
    #: Weighted utility terms by name (``type``, ``path``, ``battery``, ``health``); for
    #: logging only, empty where a planner does not fill them.
    terms: dict[str, float] = field(default_factory=dict)


@dataclass(slots=True)
class CandidateTerms:
    """Depth-1 candidates of a plan with their weighted utility terms (for logging only).

    The path term uses the straight-line length (the filter's bound), so no path query is
    made for them; ``bid`` is the best fresh bid of another robot on each (−inf: none).
    """

    task_ids: tuple[str, ...]
    xy: np.ndarray
    terms: UtilityTerms
    bid: np.ndarray


@dataclass(slots=True)
class Plan:
    """A planner's output: ordered steps plus the number of exact path queries made."""

    steps: list[PlanStep] = field(default_factory=list)
    exact_queries: int = 0
    #: Makes the depth-1 candidates' terms when asked (logging only: building them for
    #: thousands of candidates every cycle cost more than the plan itself).
    candidates_fn: Callable[[], CandidateTerms] | None = None

    def candidates(self) -> CandidateTerms | None:
        """The depth-1 candidates with their terms (None when the plan had none)."""
        return self.candidates_fn() if self.candidates_fn is not None else None

    @property
    def ids(self) -> list[str]:
        """Task ids in plan order."""
        return [s.task_id for s in self.steps]

    def first(self) -> PlanStep | None:
        """The task to do now, or None."""
        return self.steps[0] if self.steps else None


@dataclass(slots=True)
class PlanContext:
    """Everything a planner may look at in one cycle (one robot's local view).

    Attributes:
        db: The robot's replica.
        profile: The robot's profile (capabilities, weights, base).
        state: Current state.
        now: Sim time.
        battery_per_m: Learned consumption per metre.
        others_max: Per replica slot, the max fresh bid of the other robots (-inf: none).
        current: Id of the task being pursued, if any.
        locked: True if the robot is executing ``current`` (it must stay first).
        reserved: Tasks this robot took over from a silent robot: they come next, before
            any other task (after ``current`` while it is being executed).
    """

    db: TaskDB
    profile: RobotProfile
    state: EstState
    now: float
    battery_per_m: float
    others_max: np.ndarray | None = None
    current: str | None = None
    locked: bool = False
    reserved: tuple[str, ...] = ()


class Planner(Protocol):
    """Interface of the paper planner and the baselines."""

    name: str
    respects_claims: bool  # False: keeps working a task after losing its claim

    def plan(self, ctx: PlanContext) -> Plan:
        """Return this cycle's plan."""


@dataclass(slots=True)
class _Cands:
    slot: np.ndarray
    pos: np.ndarray
    type_u: np.ndarray
    base_dist: np.ndarray
    dur: np.ndarray
    recharge: np.ndarray
    ref: np.ndarray  # max(U_i) (others' bids or floor), subtracted from u
    bar: np.ndarray  # u must exceed this to be selectable (contests); -inf otherwise


def candidates(ctx: PlanContext, respect_claims: bool, use_bids: bool, floor: str,
               contest_margin: float | None) -> _Cands:
    """Gather the candidate tasks of a cycle as arrays (vectorized over the replica)."""
    db, prof = ctx.db, ctx.profile
    n = db.n
    cap, const = prof.type_table()
    kind = db.kind[:n]
    ok = (db.stage[:n] == Stage.LIVE) & cap[kind] & ~db.foreign[:n]
    claimed = db.other_until[:n] > ctx.now
    bar_all = np.full(n, NEG)
    if respect_claims:
        if contest_margin is None:
            ok &= ~claimed
        else:
            bar_all[claimed] = db.claim_u[:n][claimed] + contest_margin
    slot = np.flatnonzero(ok)
    pos = db.pos[slot]
    b = np.asarray(prof.base, dtype=float)
    base_dist = np.hypot(pos[:, 0] - b[0], pos[:, 1] - b[1])
    ref = np.zeros(len(slot))
    if use_bids and ctx.others_max is not None:
        om = ctx.others_max[slot]
        # Bids on a task we hold the claim of are moot: the bidders respect our claim (they
        # saw it, or will on merge). Counting them made two robots that claimed the same
        # task in the same cycle both drop it and swap, cycle after cycle.
        has = np.isfinite(om) & ~db.mine[slot]
        if floor == "zero":
            fl = 0.0
        elif floor == "min_bid":
            allb = ctx.others_max[: n][np.isfinite(ctx.others_max[:n])]
            fl = float(allb.min()) if len(allb) else 0.0
        else:
            raise ValueError(f"unknown floor {floor!r}; known: ['min_bid', 'zero']")
        ref = np.where(has, om, fl)
    return _Cands(slot, pos, const[kind[slot]], base_dist, db.duration[slot],
                  kind[slot] == _RECHARGE, ref, bar_all[slot])


def _utility(prof: RobotProfile, c: _Cands, idx: np.ndarray, plen: np.ndarray,
             s: EstState, per_m: float) -> np.ndarray:
    """Utility of candidates ``idx`` at state s given path lengths ``plen`` (−inf if
    infeasible or under a contest bar)."""
    u = utility(prof.weights, c.type_u[idx], plen, s.battery, c.base_dist[idx], s.health).total
    if per_m > 0 or prof.battery_per_s_task > 0:
        left = (s.battery - plen * per_m - c.dur[idx] * prof.battery_per_s_task
                - c.base_dist[idx] * per_m)
        u = np.where((left >= prof.battery_reserve) | c.recharge[idx], u, NEG)
    u = np.where(u > c.bar[idx], u, NEG)
    return np.where(np.isfinite(plen), u, NEG)


def _euclid(s: EstState, pos: np.ndarray) -> np.ndarray:
    return np.hypot(pos[:, 0] - s.x, pos[:, 1] - s.y)


def _pessimistic(s: EstState, w_path: float) -> tuple[EstState, float]:
    """The state a later step is valued at under its spread, and the utility taken off.

    One standard deviation on the bad side: the battery lower by its spread (so the reserve
    check and the battery term see less charge), and every path longer by the position
    spread (an uncertain start adds about that much to any path: ``w_path·σ`` off).
    """
    if not (s.spread_m or s.spread_battery):
        return s, 0.0
    low = EstState(s.x, s.y, max(s.battery - s.spread_battery, 0.0), s.health, s.t)
    return low, w_path * s.spread_m


def _spread_after(s: EstState, plen: float, dur: float, per_m: float, speed: float,
                  k: float, recharge: bool) -> tuple[float, float, float]:
    """Spreads after a step of ``plen`` metres and ``dur`` seconds, each growing with the
    step (``k`` per metre of position, of the battery used and of the time taken; variances
    add, as for independent errors). A recharge resets the battery's spread."""
    sm = math.hypot(s.spread_m, k * plen)
    sb = 0.0 if recharge else math.hypot(s.spread_battery, k * plen * per_m)
    st = math.hypot(s.spread_s, k * (plen / max(speed, 1e-9) + dur))
    return sm, sb, st


def select_plan(ctx: PlanContext, c: _Cands, depth: int, path: PathCostProvider,
                hysteresis: float = 0.0, exhaustive: bool = False, score: str = "utility",
                spread_per_m: float = 0.0) -> Plan:
    """Algorithm 1 over candidate arrays.

    Args:
        ctx: Planning context (state, profile, current task).
        c: Candidates from :func:`candidates`.
        depth: Planning depth (number of tasks in the plan).
        path: Path-length provider (must be ≥ Euclidean).
        hysteresis: Bonus of the current task at depth 1.
        exhaustive: Evaluate every candidate exactly (reference for the filter).
        score: ``"utility"`` (o = u − max U) or ``"nearest"`` (o = −path length).
        spread_per_m: Growth of the estimate's spread per metre planned (0: point
            estimates, the paper's Algorithm 1 as it was). Later steps are valued at a
            pessimistic state (:func:`_pessimistic`), which lowers their utilities and so
            the bids broadcast for them.

    Returns:
        The plan (exact-query count included).
    """
    prof, db = ctx.profile, ctx.db
    s = EstState(ctx.state.x, ctx.state.y, ctx.state.battery, ctx.state.health, ctx.state.t)
    per_m = ctx.battery_per_m
    m = len(c.slot)
    alive = np.ones(m, dtype=bool)
    plan = Plan()
    cur_i = -1
    if ctx.current is not None and ctx.current in db:
        hit = np.flatnonzero(c.slot == db.slot(ctx.current))
        cur_i = int(hit[0]) if len(hit) else -1
    res_i = np.flatnonzero(np.isin(c.slot, [db.slot(r) for r in ctx.reserved if r in db]))
    # A reservation (a task taken over from a lost robot) is the next step after the
    # current task — not instead of it, so a partition that makes two robots take over each
    # other's work does not make both abandon their own — and the first step when idle.
    res_depth = 1 if cur_i >= 0 else 0
    for d in range(depth):
        s_true, penalty = s, 0.0
        if spread_per_m > 0:
            # The position penalty shifts every candidate alike (selection unchanged): it
            # only lowers this step's utility, i.e. the bid; the lower battery can change
            # which tasks are feasible.
            s, penalty = _pessimistic(s, prof.weights.path)
        bonus = np.zeros(m)
        if d == 0 and cur_i >= 0:
            bonus[cur_i] = hysteresis
        idx_all = np.flatnonzero(alive)
        if d == 0 and m:
            plan.candidates_fn = partial(_candidate_terms, prof, c, s, db.ids(), ctx.others_max)
        if d == 0 and ctx.locked and cur_i >= 0:
            idx_all = np.array([cur_i])
        if len(idx_all) == 0:
            break

        def exact(idx: np.ndarray, s: EstState = s, bonus: np.ndarray = bonus) -> np.ndarray:
            plen = path.distances((s.x, s.y), c.pos[idx])
            plan.exact_queries += len(idx)
            if score == "nearest":
                o = np.where(np.isfinite(plen), -plen, NEG)
                o = np.where(np.isfinite(_utility(prof, c, idx, plen, s, per_m)), o, NEG)
                return o + bonus[idx]
            return _utility(prof, c, idx, plen, s, per_m) - c.ref[idx] + bonus[idx]

        def best_of(idx: np.ndarray, exact=exact, s: EstState = s,
                    bonus: np.ndarray = bonus) -> tuple[int, float]:
            if exhaustive:
                o = exact(idx)
                k = int(np.argmax(o))  # first max = lowest slot among ties
                return int(idx[k]), float(o[k])
            return _branch_and_bound(idx, exact, _bound(prof, c, idx, s, per_m, score, bonus))

        best_i, best_o = -1, NEG
        pick = res_i[alive[res_i]] if d == res_depth else res_i[:0]
        if len(pick):
            # Reservations come first when feasible (an infeasible one, e.g. out of battery
            # reach, leaves the step to the free choice below).
            best_i, best_o = best_of(pick)
        if not math.isfinite(best_o):
            best_i, best_o = best_of(idx_all)
        if not math.isfinite(best_o):
            break
        plen = float(path.distances((s.x, s.y), c.pos[best_i: best_i + 1])[0])
        u = float(_utility(prof, c, np.array([best_i]), np.array([plen]), s, per_m)[0])
        nb = 1.0 if c.recharge[best_i] else (
            s.battery - plen * per_m - c.dur[best_i] * prof.battery_per_s_task)
        if spread_per_m > 0:
            s = s_true
            nb = 1.0 if c.recharge[best_i] else (
                s.battery - plen * per_m - c.dur[best_i] * prof.battery_per_s_task)
        speed = prof.speed * expected_performance(s.health)
        after = EstState(float(c.pos[best_i, 0]), float(c.pos[best_i, 1]), nb, s.health,
                         s.t + plen / max(speed, 1e-9) + float(c.dur[best_i]))
        if spread_per_m > 0:
            after.spread_m, after.spread_battery, after.spread_s = _spread_after(
                s, plen, float(c.dur[best_i]), per_m, speed, spread_per_m,
                bool(c.recharge[best_i]))
            u -= penalty
        ut = utility(prof.weights, float(c.type_u[best_i]), plen, s.battery,
                     float(c.base_dist[best_i]), s.health)
        plan.steps.append(PlanStep(db.ids()[int(c.slot[best_i])], int(c.slot[best_i]), u,
                                   best_o - float(bonus[best_i]), after,
                                   {"type": float(ut.type), "path": float(ut.path),
                                    "battery": float(ut.battery), "health": float(ut.health)}))
        alive[best_i] = False
        s = after
    return plan


def _candidate_terms(prof: RobotProfile, c: _Cands, s: EstState, ids: list[str],
                     others_max: np.ndarray | None) -> CandidateTerms:
    """Terms of every candidate at state ``s`` over straight-line paths (logging only)."""
    t = utility(prof.weights, c.type_u, _euclid(s, c.pos), s.battery, c.base_dist, s.health)
    bid = np.full(len(c.slot), NEG) if others_max is None else others_max[c.slot].astype(float)
    return CandidateTerms(tuple(ids[int(i)] for i in c.slot), c.pos.copy(), t, bid)


def _bound(prof: RobotProfile, c: _Cands, idx: np.ndarray, s: EstState, per_m: float,
           score: str, bonus: np.ndarray) -> np.ndarray:
    """Upper bound of the exact score of each candidate (Euclidean ≤ path length)."""
    e = _euclid(s, c.pos[idx])
    if score == "nearest":
        o = np.where(np.isfinite(_utility(prof, c, idx, e, s, per_m)), -e, NEG)
        return o + bonus[idx]
    return _utility(prof, c, idx, e, s, per_m) - c.ref[idx] + bonus[idx]


def _branch_and_bound(idx: np.ndarray, exact, ub: np.ndarray) -> tuple[int, float]:
    """Best (index, exact score) with the fewest exact evaluations.

    Candidates are evaluated in decreasing bound order, in growing batches, until the best
    exact score is strictly above every remaining bound (ties are evaluated, so the tie
    rule — lowest index — matches exhaustive evaluation).
    """
    m = len(idx)
    order_done = np.zeros(m, dtype=bool)
    best_i, best_o = -1, NEG
    k = 4
    ub = ub.copy()
    while True:
        rem = np.flatnonzero(~order_done)
        if len(rem) == 0:
            break
        top = float(ub[rem].max())
        if top == NEG or (best_i >= 0 and best_o > top):
            break
        kk = min(k, len(rem))
        if kk < len(rem):
            part = rem[np.argpartition(-ub[rem], kk - 1)[:kk]]
        else:
            part = rem
        part = part[np.isfinite(ub[part])]
        if len(part) == 0:
            break
        o = exact(idx[part])
        order_done[part] = True
        for j, oj in zip(part, o, strict=True):
            if oj > best_o or (oj == best_o and oj > NEG and idx[j] < best_i):
                best_i, best_o = int(idx[j]), float(oj)
        k *= 2
    if best_i < 0:
        return -1, NEG
    return best_i, best_o


class PaperPlanner:
    """Algorithm 1 with look-ahead, bids, floor, hysteresis and contests.

    Args:
        depth: Planning depth.
        path: Path-length provider (Euclidean by default).
        floor: ``max(U_i)`` when nobody bid: ``"zero"`` or ``"min_bid"``.
        hysteresis: Margin another task must beat the current one by.
        contest_margin: Claimed tasks become candidates when our utility beats the claim
            utility by this much (None: never contest).
        exhaustive: Disable the filter (reference mode for tests).
        spread_per_m: Uncertainty in the look-ahead: the spread of the estimated state
            grows by this much per metre planned and discounts later steps (0, the
            default: point estimates, bit for bit the planner without it).
    """

    name = "paper"
    respects_claims = True
    uses_bids = True  # the node broadcasts this planner's plan utilities

    def __init__(self, depth: int = 3, path: PathCostProvider | None = None,
                 floor: str = "min_bid", hysteresis: float = 2.0,
                 contest_margin: float | None = 5.0, exhaustive: bool = False,
                 spread_per_m: float = 0.0) -> None:
        self.depth = depth
        self.path = path or EuclideanPathCost()
        self.floor = floor
        self.hysteresis = hysteresis
        self.contest_margin = contest_margin
        self.exhaustive = exhaustive
        self.spread_per_m = spread_per_m

    def plan(self, ctx: PlanContext) -> Plan:
        """Plan ``depth`` tasks ahead against the others' bids."""
        c = candidates(ctx, True, True, self.floor, self.contest_margin)
        return select_plan(ctx, c, self.depth, self.path, self.hysteresis, self.exhaustive,
                           spread_per_m=self.spread_per_m)
