"""The per-robot communication + planning node (paper Fig. 2: task handler + comm node).

:class:`TaskNode` owns one robot's replica, its planner, its codec and a transport. Each
:meth:`TaskNode.tick` it

1. decodes every received frame (a :class:`~autonomy.codec.DecodeError` is counted, logged
   and skipped) and merges task states, answers digests with summaries and summaries with
   the differing tasks (state-based anti-entropy), and records the others' plan bids;
2. learns battery consumption per metre from the observed battery and odometry;
3. resolves conflicts: if a merge took its current task away, it re-claims it when its
   current utility beats the winner's claim (so after a partition the lower utility yields,
   whichever claim was written later), otherwise it stops (paper §2.4);
4. re-opens other robots' claims whose lease expired (robot loss, §2.5) and refreshes its
   own leases (with its current utility, so contests compare fresh values); a task whose
   silent owner's lease ran out is *taken over*: every robot able to do it claims it as a
   reservation with its utility, the join keeps the highest, and the winner does it next
   (after the task it is executing), so a lost robot's work is owned again within one
   planning period of the lease — not only once some planner happens to pick it;
5. plans every ``plan_period_s`` (Algorithm 1), claims the first task, gives up a task it
   switched away from, and broadcasts its plan utilities (bids);
6. pushes its own writes at once (urgent class) and sends a digest every ``sync_period_s``.

It never reads the wall clock: ``now`` is sim time from the caller.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np

from autonomy.codec import Codec, DecodeError, Keyring, Message, MsgType, Priority
from autonomy.network import Transport
from autonomy.planner import EstState, Plan, PlanContext, Planner
from autonomy.taskdb import LostClaim, TaskDB
from autonomy.tasks import Stage, Task
from autonomy.utility import (
    ConsumptionEstimator,
    EuclideanPathCost,
    PathCostProvider,
    RobotProfile,
    utility,
)

log = logging.getLogger("autonomy.sync")


@dataclass(slots=True)
class RobotState:
    """What the node is told about its robot each tick.

    Attributes:
        x: Position x (m).
        y: Position y (m).
        yaw: Heading (rad).
        battery: Charge fraction in [0, 1].
        health: Health estimate in [0, 1].
        speed: Current top speed (m/s).
    """

    x: float
    y: float
    yaw: float = 0.0
    battery: float = 1.0
    health: float = 1.0
    speed: float = 1.0

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw)."""
        return (self.x, self.y, self.yaw)


@dataclass(slots=True)
class NodeConfig:
    """Timing parameters of a node (sim seconds).

    Attributes:
        lease_s: Claim lease; a silent owner's claim re-opens after it.
        refresh_s: The owner refreshes its lease this often.
        plan_period_s: Planning cycle.
        sync_period_s: Digest (anti-entropy) period.
        bid_max_age_s: Bids older than this are ignored. Long on purpose: during a blackout
            the last plan a peer sent is still the best guess of what it is doing (soft
            reservations); 5 s gave ~1.8x the duplicated work of 60 s under blackouts.
        recharge_below: Battery below which the node creates its own recharge task.
        delta_chunk: Max tasks per DELTA frame.
    """

    lease_s: float = 20.0
    refresh_s: float = 5.0
    plan_period_s: float = 1.0
    sync_period_s: float = 2.0
    #: Per-peer floor on the digest period, e.g. ``{"mc": 15.0}`` for a narrow, delayed
    #: link to mission control where 2 s digests alone would fill the pipe.
    peer_sync_period_s: dict[str, float] = field(default_factory=dict)
    bid_max_age_s: float = 60.0
    recharge_below: float = 0.3
    delta_chunk: int = 200
    #: Reservations (taken-over tasks of silent robots) a node holds at once; more would
    #: hoard work one robot cannot reach soon.
    max_reserved: int = 1


@dataclass(slots=True)
class Decision:
    """A node's output for one tick.

    Attributes:
        task: The task to pursue (None: idle).
        goal: Its position (x, y), or None.
        plan: Planned task ids (first = task).
        lost: Claims lost this tick.
        log: (task id, utility, optimality) of this cycle's plan steps.
    """

    task: Task | None
    goal: tuple[float, float] | None
    plan: list[str]
    lost: list[LostClaim] = field(default_factory=list)
    log: list[tuple[str, float, float]] = field(default_factory=list)


class TaskNode:
    """One robot's task handler and communication node.

    Args:
        robot_id: The robot's id.
        profile: Its utility profile.
        planner: A planner (see :func:`autonomy.baselines.make_planner`); None for a relay
            node such as mission control.
        transport: Its transport.
        config: Timing parameters.
        keyring: HMAC keys (enables signing, verification and replay protection).
        authorized: Creator ids allowed to create tasks.
        path: Path-length provider for conflict checks (the planner's own by default).
    """

    def __init__(self, robot_id: str, profile: RobotProfile, planner: Planner | None,
                 transport: Transport, config: NodeConfig | None = None,
                 keyring: Keyring | None = None, authorized: set[str] | None = None,
                 path: PathCostProvider | None = None) -> None:
        self.robot_id = robot_id
        self.profile = profile
        self.planner = planner
        self._keyring = keyring
        self._authorized = authorized
        self.transport = transport
        self.cfg = config or NodeConfig()
        creators = keyring.creators if keyring is not None else None
        self.db = TaskDB(robot_id, authorized,
                         creators.for_node(robot_id) if creators is not None else None)
        self.codec = Codec(robot_id, keyring)
        self.path = path or getattr(planner, "path", None) or EuclideanPathCost()
        self.consumption = ConsumptionEstimator(profile.battery_per_m)
        self.bids: dict[str, tuple[float, dict[str, float]]] = {}
        self.decode_errors: Counter[str] = Counter()
        self.sent_frames = 0
        self.sent_bytes = 0
        self.recv_frames = 0
        self.recv_bytes = 0
        self.lost_total = 0
        self._current: str | None = None
        self._locked = False
        self._plan = Plan()
        self._next_plan = -math.inf
        self._next_sync = 0.0
        self._peer_digest: dict[str, np.ndarray] = {}
        self._dig_sent: dict[str, tuple[bytes, float]] = {}
        self._backoff: dict[str, float] = {}
        self._state = EstState(0.0, 0.0)
        self._lost: list[LostClaim] = []
        #: Application payloads received: (sender, channel, bytes); the owner drains it.
        self.app_inbox: list[tuple[str, str, bytes]] = []
        self._stranded = False
        #: Tasks re-opened here because their owner fell silent, awaiting takeover.
        self._orphans: set[str] = set()
        #: Taken-over tasks this robot owns and will do after its current one.
        self._reserved: list[str] = []
        self.takeovers = 0

    # ------------------------------------------------------------------ public API
    def restart(self, wipe: bool) -> None:
        """A reboot. With ``wipe`` the node starts over with an empty database.

        Two counters survive, as they would in non-volatile memory on a real robot: the
        message counter (else every peer rejects the rebooted robot's frames as replays)
        and the task-id counter with the creation log (else it would re-issue used ids).
        """
        if not wipe:
            return
        counter, old_db = self.codec.counter, self.db
        TaskNode.__init__(self, self.robot_id, self.profile, self.planner, self.transport,
                          self.cfg, keyring=self._keyring, authorized=self._authorized,
                          path=self.path)
        self.codec.counter = counter + 1024
        self.db.carry_over(old_db)

    def counters(self) -> dict[str, int]:
        """What a real robot keeps in non-volatile memory: the message counter (else peers
        reject its frames as replays after a restart) and the task-id counter."""
        return {"codec": int(self.codec.counter), "task": self.db.id_counter}

    def restore_counters(self, nvm: dict[str, int], codec_margin: int = 0, task_margin: int = 0) -> None:
        """Continue the counters of an earlier life, with margins for values never seen."""
        if "codec" in nvm:
            self.codec.counter = max(self.codec.counter, int(nvm["codec"]) + codec_margin)
        if "task" in nvm:
            self.db.resume_ids(int(nvm["task"]) + task_margin)

    def stop_planning(self) -> None:
        """Plan nothing from now on; the node only syncs and relays (the end of a run)."""
        self.planner = None

    def current_task(self) -> Task | None:
        """The task being pursued, or None."""
        return self.db.get(self._current) if self._current else None

    def plan(self) -> list[str]:
        """Task ids of the latest plan."""
        return self._plan.ids

    def plan_log(self) -> list[tuple[str, float, float]]:
        """(task id, utility, optimality) of the latest plan, for logging."""
        return [(s.task_id, s.utility, s.optimality) for s in self._plan.steps]

    def plan_terms(self) -> dict[str, dict[str, float]]:
        """Weighted utility terms of the latest plan's steps by task id, for logging."""
        return {s.task_id: s.terms for s in self._plan.steps if s.terms}

    def plan_candidates(self):
        """The latest plan's depth-1 candidates and their terms
        (:class:`~autonomy.planner.CandidateTerms`), or None; for logging."""
        return self._plan.candidates()

    def create_task(self, kind: str, pos: tuple[float, float],
                    params: dict | None = None, duration: float | None = None) -> Task:
        """Create a task authored by this robot (synced on the next tick)."""
        return self.db.create_task(kind, pos, params, duration)

    def begin_execution(self, task_id: str) -> None:
        """The robot reached the task and works on it: keep it first until it ends."""
        if task_id == self._current:
            self._locked = True

    def complete_task(self, task_id: str) -> bool:
        """Mark a task done (by this robot)."""
        ok = self.db.complete(task_id)
        if task_id == self._current:
            self._drop_current()
        return ok

    def cancel_task(self, task_id: str) -> bool:
        """Cancel a pointless task."""
        ok = self.db.cancel(task_id)
        if task_id == self._current:
            self._drop_current()
        return ok

    def give_up(self, task_id: str) -> bool:
        """Release a claimed task (versioned re-open) so others may take it."""
        t = self.db.get(task_id)
        ok = bool(t and t.owner == self.robot_id and self.db.reopen(task_id))
        if task_id == self._current:
            self._drop_current()
        return ok

    def stats(self) -> dict[str, int]:
        """Counters for logs and tests."""
        return {"sent_frames": self.sent_frames, "sent_bytes": self.sent_bytes,
                "recv_frames": self.recv_frames, "recv_bytes": self.recv_bytes,
                "decode_errors": sum(self.decode_errors.values()),
                "lost_claims": self.lost_total, "rejected_tasks": self.db.rejected}

    # ------------------------------------------------------------------ tick
    def tick(self, now: float, state: RobotState) -> Decision:
        """Run one cycle at sim time ``now``.

        Args:
            now: Sim time (s).
            state: The robot's current state.

        Returns:
            The decision (task to pursue, its goal, plan, lost claims, plan log).
        """
        self._state = EstState(state.x, state.y, state.battery, state.health, now)
        self._lost = []
        for _src, data in self.transport.receive():
            self._receive(data, now)
        self.consumption.observe((state.x, state.y), state.battery)
        self._resolve_lost(now)
        cur = self.current_task()
        if cur is not None and cur.stage != Stage.LIVE:
            self._drop_current()
        self._expire(now)
        if self.planner is not None:
            self._maybe_recharge(state)
            self._refresh(now)
            self._take_over(now)  # every tick: a lost robot's work is owned again at once
            if now >= self._next_plan or self._current is None:
                self._replan(now)
        self._push(now)
        cur = self.current_task()
        return Decision(cur, (cur.x, cur.y) if cur else None, self._plan.ids, self._lost,
                        self.plan_log())

    # ------------------------------------------------------------------ receiving
    def _receive(self, data: bytes, now: float) -> None:
        self.recv_frames += 1
        self.recv_bytes += len(data)
        try:
            msg = self.codec.decode(data)
        except DecodeError as e:
            self.decode_errors[e.reason] += 1
            # Replays are what a duplicating radio produces every minute: not a warning.
            level = logging.INFO if e.reason == "replay" else logging.WARNING
            log.log(level, "%s: rejected frame (%d B): %s", self.robot_id, len(data), e)
            return
        if msg.sender == self.robot_id:
            # Nodes never receive their own frames, so one claiming to be from us is a
            # replay of what we sent (or a forgery): count it like any other rejection.
            self.decode_errors["own_sender"] += 1
            log.info("%s: rejected frame (%d B): own_sender", self.robot_id, len(data))
            return
        self._backoff[msg.sender] = self.cfg.sync_period_s  # the link works: sync promptly
        self._handle(msg, now)

    def _handle(self, msg: Message, now: float) -> None:
        if msg.type == MsgType.DELTA:
            # A peer may expire a silent owner's lease before we do and send us the
            # re-open: then our own expiry never sees it, so note those here (a claim whose
            # lease had already run out, open after the merge) — else only the replica that
            # expired it first would take the task over (chaos seed 4: not for 640 s).
            me = self.robot_id
            stale = []
            for inc in msg.payload:
                cur = self.db.get(inc.id)
                if (cur is not None and cur.stage == Stage.LIVE and cur.owner
                        and cur.owner != me and cur.lease <= now):
                    stale.append(inc.id)
            forged = self.db.forged
            self._lost.extend(self.db.merge_many(msg.payload, owned=True,
                                                 signatures=msg.signatures))
            if self.db.forged > forged:
                # New tasks without their creator's valid signature: the frame was genuine
                # (its sender's MAC held), the creations in it were not.
                self.decode_errors["forged_creator"] += self.db.forged - forged
                log.warning("%s: rejected %d task(s) from %s: forged_creator", self.robot_id,
                            self.db.forged - forged, msg.sender)
            for tid in stale:
                t = self.db.get(tid)
                if t is not None and t.stage == Stage.LIVE and not t.owner:
                    self._mark_orphan(t)
        elif msg.type == MsgType.DIGEST:
            _count, buckets = msg.payload
            self._peer_digest[msg.sender] = buckets
            diff = self.db.diff_buckets(_count, buckets)
            if diff:
                self._send(msg.sender, self.codec.encode_summary(
                    diff, self.db.bucket_summary(diff)), Priority.SYNC)
        elif msg.type == MsgType.SUMMARY:
            buckets, summary = msg.payload
            todo = self.db.tasks_differing(buckets, summary)
            for i in range(0, len(todo), self.cfg.delta_chunk):
                self._send(msg.sender, self.codec.encode_delta(todo[i: i + self.cfg.delta_chunk],
                                                          self.db.signatures),
                           Priority.BULK)
        elif msg.type == MsgType.APP:
            channel, payload = msg.payload
            self.app_inbox.append((msg.sender, channel, payload))
        elif msg.type == MsgType.BIDS:
            stamp, bids = msg.payload
            old = self.bids.get(msg.sender)
            if old is None or stamp >= old[0]:
                self.bids[msg.sender] = (stamp, bids)
        else:
            # Agent-port frames travel between a robot's body and its autonomy, never
            # between task nodes: one here is misrouted or hostile, counted and dropped.
            self.decode_errors["port"] += 1

    # ------------------------------------------------------------------ conflicts/leases
    def _utility_now(self, t: Task) -> float:
        p, s = self.profile, self._state
        if t.kind not in p.type_utility:
            return -math.inf
        d = float(self.path.distances((s.x, s.y), np.array([[t.x, t.y]]))[0])
        bd = math.hypot(t.x - p.base[0], t.y - p.base[1])
        return utility(p.weights, p.type_utility[t.kind], d, s.battery, bd, s.health).total

    def _resolve_lost(self, now: float) -> None:
        self.lost_total += len(self._lost)
        for ev in self._lost:
            if ev.task_id != self._current:
                continue
            t = self.db.get(ev.task_id)
            if t is None or t.stage != Stage.LIVE:
                self._drop_current()
                continue
            if self.planner is None or not self.planner.respects_claims:
                continue  # blind baselines keep working it
            # Our claim may have lost only to a later epoch (a peer saw our lease expire while
            # we were cut off). Re-claim with our current utility: the join keeps the higher.
            if not self.db.claim(t.id, self._utility_now(t), now, self.cfg.lease_s):
                log.info("%s: yields %s to %s (%s)", self.robot_id, t.id, ev.winner, ev.reason)
                self._drop_current()

    def _refresh(self, now: float) -> None:
        self._reserved = [tid for tid in self._reserved if self._still_reserved(tid, now)]
        t = self.current_task()
        if t is None or t.stage != Stage.LIVE or t.owner != self.robot_id:
            return
        if t.lease - now > self.cfg.lease_s - self.cfg.refresh_s:
            return
        # Refresh with the current utility (it rises as we approach), so a contest compares
        # like with like; claim() re-opens + re-claims if the utility changed.
        if not self.db.claim(t.id, self._utility_now(t), now, self.cfg.lease_s):
            self._drop_current()

    def _still_reserved(self, tid: str, now: float) -> bool:
        """Keep a reservation's lease alive; False once it is no longer ours to do."""
        t = self.db.get(tid)
        if t is None or t.stage != Stage.LIVE or t.owner != self.robot_id or tid == self._current:
            return False
        if t.lease - now <= self.cfg.lease_s - self.cfg.refresh_s:
            # The claim keeps the utility it won with: re-claiming at the (changing) current
            # utility would re-open it and let the contest start over every refresh.
            self.db.refresh(tid, now, self.cfg.lease_s)
        return True

    # ------------------------------------------------------------------ robot loss
    def _expire(self, now: float) -> None:
        """Re-open claims of silent owners (lease ran out) and mark them for takeover.

        A silent robot's own recharge task is cancelled instead: nobody else can do it, and
        the robot, if it is alive and merely cut off, creates a new one when it needs it.
        """
        for tid in self.db.expire_leases(now):
            t = self.db.get(tid)
            if t is not None:
                self._mark_orphan(t)

    def _mark_orphan(self, t: Task) -> None:
        """A silent owner's task, re-opened: take it over (its recharge: cancel it)."""
        who = t.params.get("robot") if isinstance(t.params, dict) else None
        if t.kind == "recharge" and who not in (None, self.robot_id):
            self.db.cancel(t.id)
        else:
            self._orphans.add(t.id)

    def _take_over(self, now: float) -> None:
        """Claim orphaned tasks as reservations (paper §2.5: a lost robot's tasks move on).

        Every robot that can do an orphan claims it with its own utility; the merge keeps
        the highest claim, and the others drop theirs when they see it (lost claims). A
        robot with a full reservation list leaves further orphans to the planners.
        """
        if not self._orphans:
            return
        for tid in sorted(self._orphans):
            t = self.db.get(tid)
            if t is None or t.stage != Stage.LIVE or (t.owner and t.owner != self.robot_id
                                                       and t.lease > now):
                self._orphans.discard(tid)  # ended, or someone already took it over
                continue
            if tid == self._current or tid in self._reserved:
                self._orphans.discard(tid)
                continue
            if len(self._reserved) >= self.cfg.max_reserved:
                return
            if t.kind not in self.profile.type_utility:
                self._orphans.discard(tid)  # not ours to do: others may
                continue
            u = self._utility_now(t)
            if not math.isfinite(u):
                continue  # out of reach on our map for now (unknown ground): try again later
            if self.db.claim(tid, u, now, self.cfg.lease_s):
                self._reserved.append(tid)
                self.takeovers += 1
                log.info("%s: takes over %s (utility %.1f)", self.robot_id, tid, u)
            self._orphans.discard(tid)

    def _maybe_recharge(self, state: RobotState) -> None:
        if "recharge" not in self.profile.type_utility:
            return
        if state.battery >= self.cfg.recharge_below and not (
                self._stranded and state.battery < 0.999):
            return
        for t in self.db.tasks:
            if (t.kind == "recharge" and t.stage == Stage.LIVE
                    and t.params.get("robot") == self.robot_id):
                return
        self.db.create_task("recharge", self.profile.base, {"robot": self.robot_id})

    # ------------------------------------------------------------------ planning
    def others_max(self, now: float) -> np.ndarray:
        """Per replica slot, the max fresh bid of the other robots (-inf where none)."""
        out = np.full(self.db.n, -np.inf)
        for r, (stamp, bids) in self.bids.items():
            if r == self.robot_id or now - stamp > self.cfg.bid_max_age_s:
                continue
            for tid, u in bids.items():
                if tid in self.db:
                    i = self.db.slot(tid)
                    if u > out[i]:
                        out[i] = u
        return out

    def _replan(self, now: float) -> None:
        assert self.planner is not None
        self._next_plan = now + self.cfg.plan_period_s
        locked = self._locked and self._current is not None
        ctx = PlanContext(self.db, self.profile, self._state, now, self.consumption.per_m,
                          self.others_max(now), self._current, locked, tuple(self._reserved))
        self._plan = self.planner.plan(ctx)
        first = self._plan.first()
        # Nothing feasible although work is left: if the battery reserve is what rules every
        # task out, charge now even above ``recharge_below`` (else the robot would idle for
        # ever). Checked by planning once more on a full battery: work that is out of reach
        # for other reasons (unreachable on the map) must not send the robot home — in the
        # 4 h ESRIC run that loop completed ~2000 empty recharges per robot.
        self._stranded = False
        if first is None and self._work_left():
            full = replace(ctx, state=EstState(ctx.state.x, ctx.state.y, 1.0, ctx.state.health, now))
            self._stranded = self.planner.plan(full).first() is not None
        if first is not None and first.task_id != self._current:
            if self._current is not None:
                self.give_up(self._current)
            if first.task_id in self._reserved:
                self._reserved.remove(first.task_id)  # keeps the claim it won the takeover with
                self._current = first.task_id
                self._locked = False
            elif self.db.claim(first.task_id, first.utility, now, self.cfg.lease_s):
                self._current = first.task_id
                self._locked = False
            elif not self.planner.respects_claims:
                self._current = first.task_id  # blind: works it regardless
        elif first is None and self._current is not None and not locked:
            self.give_up(self._current)
        if getattr(self.planner, "uses_bids", False):
            bids = {s.task_id: s.utility for s in self._plan.steps}
            frame = self.codec.encode_bids(now, bids)
            for p in self.transport.peers():
                self._send(p, frame, Priority.URGENT)

    def _work_left(self) -> bool:
        db = self.db
        n = db.n
        cap, _ = self.profile.type_table()
        live = (db.stage[:n] == Stage.LIVE) & cap[db.kind[:n]] & ~db.foreign[:n]
        return bool(live.any())

    def _drop_current(self) -> None:
        self._current = None
        self._locked = False
        self._next_plan = -math.inf

    # ------------------------------------------------------------------ sending
    def send_app(self, dst: str, channel: str, payload: bytes,
                 priority: Priority = Priority.BULK) -> int:
        """Send an application payload to ``dst`` (``"*"``: every peer); returns bytes sent.

        Task traffic keeps precedence: application data goes out in the bulk class unless
        the caller asks otherwise, so map tiles and images yield to claims on a busy link.
        """
        frame = self.codec.encode_app(channel, payload)
        dsts = self.transport.peers() if dst == "*" else [dst]
        for d in dsts:
            if d != self.robot_id:
                self._send(d, frame, priority)
        return len(frame) * len(dsts)

    def _send(self, dst: str, frame: bytes, prio: Priority) -> None:
        self.sent_frames += 1
        self.sent_bytes += len(frame)
        self.transport.send(dst, frame, int(prio))

    def _push(self, now: float) -> None:
        dirty = self.db.pop_dirty()
        peers = self.transport.peers()
        if dirty:
            prio = Priority.URGENT if len(dirty) <= 20 else Priority.BULK
            for i in range(0, len(dirty), self.cfg.delta_chunk):
                frame = self.codec.encode_delta(dirty[i: i + self.cfg.delta_chunk],
                                                self.db.signatures)
                for p in peers:
                    self._send(p, frame, prio)
        if now >= self._next_sync:
            self._next_sync = now + self.cfg.sync_period_s
            count, buckets = self.db.digest()
            key = buckets.tobytes()
            frame = None
            for p in peers:
                seen = self._peer_digest.get(p)
                if seen is not None and seen.tobytes() == key:
                    continue  # the peer told us it holds exactly our state
                last_key, last_t = self._dig_sent.get(p, (b"", -math.inf))
                if now - last_t < self.cfg.peer_sync_period_s.get(p, 0.0):
                    continue
                back = self._backoff.get(p, self.cfg.sync_period_s)
                if last_key == key and now - last_t < back:
                    continue  # unchanged and unanswered: back off (peer silent or agreeing)
                self._backoff[p] = (min(2 * back, 8 * self.cfg.sync_period_s)
                                    if last_key == key else self.cfg.sync_period_s)
                self._dig_sent[p] = (key, now)
                frame = frame or self.codec.encode_digest(count, buckets)
                self._send(p, frame, Priority.SYNC)
