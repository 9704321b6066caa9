"""One robot's replica of the task database, with state-based (CRDT) merge.

The replica changes only through its own robot's writes (create, claim, refresh, complete,
cancel, re-open) and through :meth:`TaskDB.merge_many` of task states received from peers.
Merging is the per-task join of :func:`autonomy.tasks.join`, so replicas that have seen the
same set of states are equal whatever the order, duplication or loss of messages was.

For the planner the replica keeps numpy arrays of the task positions, kinds, durations and
claim state, updated incrementally on every write/merge (never rebuilt from the dicts).
For anti-entropy it keeps per-task 64-bit state hashes XOR-folded into ``N_BUCKETS``
bucket hashes, so two replicas find the buckets where they differ from a ~0.5 kB digest.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Iterable, Mapping, ValuesView
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from autonomy.tasks import Stage, Task, claim_beats, dominates, kind_index, kind_spec, make_task_id

if TYPE_CHECKING:
    from autonomy.keys import CreatorKeys

#: Buckets of the anti-entropy digest (a power of two keeps the id → bucket map cheap).
N_BUCKETS = 64
_MASK64 = (1 << 64) - 1


def bucket_of(task_id: str) -> int:
    """Stable bucket of a task id (the same on every robot and process)."""
    return hashlib.blake2b(task_id.encode(), digest_size=2).digest()[0] % N_BUCKETS


@dataclass(frozen=True, slots=True)
class LostClaim:
    """Event: this replica's robot no longer owns a task it owned before a merge.

    Attributes:
        task_id: The task.
        winner: The new owner ("" if the task was re-opened).
        reason: ``"outbid"`` (a higher claim won), ``"reopened"`` (epoch bump, e.g. a peer
            saw this robot's lease expire), ``"done"`` or ``"cancelled"``.
    """

    task_id: str
    winner: str
    reason: str


class TaskDB:
    """A robot's own replica of the team's task database.

    Args:
        robot_id: Id of the robot that owns this replica (its writes carry this id).
        authorized: If given, the creator ids allowed to create tasks; merged tasks from any
            other creator are rejected and counted (invariant 2).
        keys: The team's creation keys (:class:`autonomy.keys.CreatorKeys`, this robot's
            view: every public key, its own private key). With them each task this robot
            creates is signed once (:meth:`signature`), and a merged task new to the replica
            is accepted only with its creator's valid signature (else rejected and counted
            in :attr:`forged`). None: nothing is signed or checked (as before).
    """

    def __init__(self, robot_id: str, authorized: Iterable[str] | None = None,
                 keys: CreatorKeys | None = None) -> None:
        if ":" in robot_id:
            raise ValueError("robot id must not contain ':'")
        self.robot_id = robot_id
        self.authorized = set(authorized) if authorized is not None else None
        self.keys = keys
        self._signs = keys is not None and keys.can_sign(robot_id)
        #: Task id → its creator's signature (own creations and verified merges), relayed
        #: with the task in every DELTA.
        self.signatures: dict[str, bytes] = {}
        #: New tasks rejected because their creation signature was missing or wrong
        #: (also counted in :attr:`rejected`).
        self.forged = 0
        self.clock = 0
        self._counter = 0
        #: Ids this writer created, in order (its own log, for the invariant checker).
        self.created_log: list[str] = []
        self._tasks: dict[str, Task] = {}
        self._slot: dict[str, int] = {}
        self._ids: list[str] = []
        self._bucket_members: list[set[str]] = [set() for _ in range(N_BUCKETS)]
        self._bucket_hash = np.zeros(N_BUCKETS, dtype=np.uint64)
        cap = 64
        self.pos = np.zeros((cap, 2))
        self.kind = np.zeros(cap, dtype=np.int16)
        self.duration = np.zeros(cap)
        self.stage = np.zeros(cap, dtype=np.int8)
        # Lease of a claim held by *another* robot (-inf if none): "claimed by others until".
        self.other_until = np.full(cap, -np.inf)
        self.claim_u = np.zeros(cap)  # claim utility of that claim (for contests)
        self.mine = np.zeros(cap, dtype=bool)
        # Tasks reserved for another robot (params["robot"], e.g. its own recharge task).
        self.foreign = np.zeros(cap, dtype=bool)
        self._hash = np.zeros(cap, dtype=np.uint64)
        self._bucket = np.zeros(cap, dtype=np.int16)
        self.rejected = 0
        self._dirty: set[str] = set()

    @property
    def id_counter(self) -> int:
        """The last task-id counter this writer used."""
        return self._counter

    def resume_ids(self, counter: int) -> None:
        """Never issue an id at or below ``counter`` (a robot restarted from non-volatile
        memory)."""
        self._counter = max(self._counter, int(counter))

    def carry_over(self, old: TaskDB) -> None:
        """Continue the id counter and the creation log of ``old`` (a reboot that wiped
        the tasks): a rebooted robot must not re-issue ids it already used."""
        self._counter = old._counter
        self.created_log = old.created_log

    # ------------------------------------------------------------------ reading
    @property
    def tasks(self) -> ValuesView[Task]:
        """All tasks of this replica (live objects: read, do not mutate)."""
        return self._tasks.values()

    def __len__(self) -> int:
        return len(self._tasks)

    def __contains__(self, task_id: object) -> bool:
        return task_id in self._tasks

    def get(self, task_id: str) -> Task | None:
        """The task with this id, or None."""
        return self._tasks.get(task_id)

    @property
    def n(self) -> int:
        """Number of slots in use (array views are ``[:n]``)."""
        return len(self._ids)

    def ids(self) -> list[str]:
        """Slot index → task id (the order of the numpy arrays)."""
        return self._ids

    def slot(self, task_id: str) -> int:
        """Slot index of a task in the numpy arrays."""
        return self._slot[task_id]

    def owned_by_me(self) -> list[str]:
        """Ids of LIVE tasks this robot currently claims."""
        idx = np.flatnonzero(self.mine[: self.n])
        return [self._ids[i] for i in idx]

    def snapshot_hash(self) -> str:
        """Hash of the whole replicated state: equal replicas give equal hashes."""
        h = hashlib.blake2b(digest_size=16)
        h.update(struct.pack("<Q", len(self._tasks)))
        h.update(self._bucket_hash.tobytes())
        return h.hexdigest()

    def digest(self) -> tuple[int, np.ndarray]:
        """(task count, copy of the per-bucket XOR of task state hashes)."""
        return len(self._tasks), self._bucket_hash.copy()

    def diff_buckets(self, count: int, buckets: np.ndarray) -> list[int]:
        """Buckets whose hash differs from a peer's digest."""
        del count  # the bucket hashes already cover membership
        return [int(b) for b in np.flatnonzero(buckets != self._bucket_hash)]

    def bucket_summary(self, buckets: Iterable[int]) -> dict[str, int]:
        """Task id → state hash for every task in the given buckets."""
        out: dict[str, int] = {}
        for b in buckets:
            # Sorted: a set's order follows Python's per-process string hashing, and the
            # frame's bytes (so its compressed size on a capped link) must not.
            for tid in sorted(self._bucket_members[b]):
                out[tid] = int(self._hash[self._slot[tid]])
        return out

    def tasks_differing(self, buckets: Iterable[int], peer: dict[str, int]) -> list[Task]:
        """Own tasks in ``buckets`` that the peer lacks or holds in another state."""
        out = []
        for b in buckets:
            for tid in sorted(self._bucket_members[b]):
                if peer.get(tid) != int(self._hash[self._slot[tid]]):
                    out.append(self._tasks[tid])
        return out

    def signature(self, task_id: str) -> bytes | None:
        """The creator's signature of a task, if this replica holds one."""
        return self.signatures.get(task_id)

    def pop_dirty(self) -> list[Task]:
        """Tasks changed by this robot's own writes since the last call (for eager push)."""
        out = [self._tasks[t] for t in sorted(self._dirty)]
        self._dirty.clear()
        return out

    # ------------------------------------------------------------------ local writes
    def _tick(self) -> int:
        self.clock += 1
        return self.clock

    def create_task(
        self,
        kind: str,
        pos: tuple[float, float],
        params: dict[str, Any] | None = None,
        duration: float | None = None,
    ) -> Task:
        """Create a new open task authored by this robot.

        Args:
            kind: A registered kind.
            pos: (x, y) in metres.
            params: Kind-specific parameters.
            duration: Execution time; the kind's default if None.

        Returns:
            The stored task.
        """
        spec = kind_spec(kind)
        self._counter += 1
        tid = make_task_id(self.robot_id, self._counter)
        while tid in self._tasks:  # a restarted writer must not reuse an id it once issued
            self._counter += 1
            tid = make_task_id(self.robot_id, self._counter)
        t = Task(
            tid, kind, float(pos[0]), float(pos[1]), self.robot_id, dict(params or {}),
            spec.default_duration_s if duration is None else float(duration),
        )
        if self._signs:
            assert self.keys is not None
            self.signatures[tid] = self.keys.sign_task(t)  # once: the fields never change
        t.version = self._tick()
        self._store(t)
        self._dirty.add(tid)
        self.created_log.append(tid)
        return t

    def _write(self, t: Task) -> None:
        t.version = self._tick()
        self._store(t)
        self._dirty.add(t.id)

    def claim(self, task_id: str, utility: float, now: float, lease_s: float) -> bool:
        """Claim a LIVE task for this robot with claim utility ``utility``.

        Succeeds if the task is open, its claim has expired (then a re-open is written
        first, as the lattice requires), it is already ours, or our claim beats the current
        one (the rule merges apply anyway, so local and remote decisions agree).

        Returns:
            True if this robot owns the task afterwards.
        """
        t = self._tasks.get(task_id)
        if t is None or t.stage != Stage.LIVE:
            return False
        me = self.robot_id
        if t.owner and t.owner != me and t.lease <= now:
            self._reopen(t)
        if t.owner == me:
            if t.utility == utility:
                t.lease = max(t.lease, now + lease_s)
                self._write(t)
                return True
            # Changing the claim utility within an epoch could lose to our own old claim in
            # the join; re-open first so the new claim is the only one of the new epoch.
            self._reopen(t)
        elif t.owner and not claim_beats(utility, me, t.utility, t.owner):
            return False
        t.owner, t.utility, t.lease = me, float(utility), float(now + lease_s)
        self._write(t)
        return True

    def refresh(self, task_id: str, now: float, lease_s: float) -> bool:
        """Extend this robot's lease on a task it owns. Returns False if not ours."""
        t = self._tasks.get(task_id)
        if t is None or t.stage != Stage.LIVE or t.owner != self.robot_id:
            return False
        if now + lease_s > t.lease:
            t.lease = float(now + lease_s)
            self._write(t)
        return True

    def _reopen(self, t: Task) -> None:
        t.epoch += 1
        t.owner, t.utility, t.lease = "", 0.0, 0.0
        self._write(t)

    def reopen(self, task_id: str) -> bool:
        """Explicit, versioned re-open (give-up / yield). Returns False if not LIVE."""
        t = self._tasks.get(task_id)
        if t is None or t.stage != Stage.LIVE:
            return False
        self._reopen(t)
        return True

    def expire_leases(self, now: float) -> list[str]:
        """Re-open every task whose claim by another robot ran out at ``now``.

        Returns:
            Ids of the re-opened tasks.
        """
        n = self.n
        idx = np.flatnonzero((self.stage[:n] == Stage.LIVE) & (self.other_until[:n] <= now))
        out = []
        for i in idx:
            t = self._tasks[self._ids[i]]
            if t.owner and t.owner != self.robot_id:
                self._reopen(t)
                out.append(t.id)
        return out

    def complete(self, task_id: str) -> bool:
        """Mark a task done by this robot (never undone). Returns False if unknown/ended."""
        t = self._tasks.get(task_id)
        if t is None or t.stage == Stage.DONE:
            return False
        t.stage = Stage.DONE
        t.owner = self.robot_id
        self._write(t)
        return True

    def cancel(self, task_id: str) -> bool:
        """Cancel a pointless LIVE task. Returns False if unknown or not LIVE."""
        t = self._tasks.get(task_id)
        if t is None or t.stage != Stage.LIVE:
            return False
        t.stage = Stage.CANCELLED
        self._write(t)
        return True

    # ------------------------------------------------------------------ merge
    def merge_many(self, incoming: Iterable[Task], owned: bool = False,
                   signatures: Mapping[str, bytes] | None = None) -> list[LostClaim]:
        """Join received task states into this replica.

        Args:
            incoming: Task states from a peer.
            owned: True if the caller hands the objects over (e.g. freshly decoded), so
                they may be stored without a copy.
            signatures: Task id → creator's signature received with the states. With
                :attr:`keys`, a task new to the replica needs a valid one; a task already
                held merges its state alone (its immutable fields were checked once).

        Returns:
            A :class:`LostClaim` for every task this robot owned before and not after.
        """
        lost: list[LostClaim] = []
        me = self.robot_id
        for inc in incoming:
            cur = self._tasks.get(inc.id)
            if cur is None:
                if self.authorized is not None and inc.creator not in self.authorized:
                    self.rejected += 1
                    continue
                if inc.id.partition(":")[0] != inc.creator:
                    self.rejected += 1  # an id must name its creator, or ids could collide
                    continue
                sig = signatures.get(inc.id) if signatures else None
                if self.keys is not None and not self.keys.verify_task(inc, sig):
                    self.rejected += 1  # no proof its creator made it: a forgery
                    self.forged += 1
                    continue
                if sig is not None:
                    self.signatures[inc.id] = sig
                t = inc if owned else inc.copy()
                if t.version > self.clock:
                    self.clock = t.version
                self._store(t)
                continue
            if inc.version > self.clock:
                self.clock = inc.version
            if dominates(inc, cur):
                was_mine = cur.stage == Stage.LIVE and cur.owner == me
                cur.stage, cur.epoch, cur.owner = inc.stage, inc.epoch, inc.owner
                cur.utility, cur.lease = inc.utility, inc.lease
                cur.version = max(cur.version, inc.version)
                self._store(cur)
                if was_mine and not (cur.stage == Stage.LIVE and cur.owner == me):
                    if cur.stage == Stage.DONE:
                        reason = "done"
                    elif cur.stage == Stage.CANCELLED:
                        reason = "cancelled"
                    elif cur.owner:
                        reason = "outbid"
                    else:
                        reason = "reopened"
                    lost.append(LostClaim(cur.id, cur.owner, reason))
            elif inc.version > cur.version:
                cur.version = inc.version
                self._store(cur)
        return lost

    # ------------------------------------------------------------------ arrays
    def _grow(self) -> None:
        cap = 2 * len(self.kind)

        def ext(a: np.ndarray, fill: Any = 0) -> np.ndarray:
            b = np.full((cap,) + a.shape[1:], fill, dtype=a.dtype)
            b[: len(a)] = a
            return b

        self.pos = ext(self.pos)
        self.kind = ext(self.kind)
        self.duration = ext(self.duration)
        self.stage = ext(self.stage)
        self.other_until = ext(self.other_until, -np.inf)
        self.claim_u = ext(self.claim_u)
        self.mine = ext(self.mine, False)
        self.foreign = ext(self.foreign, False)
        self._hash = ext(self._hash)
        self._bucket = ext(self._bucket)

    def _store(self, t: Task) -> None:
        """Insert or update a task and keep arrays, hashes and buckets in step."""
        i = self._slot.get(t.id)
        h = np.uint64(t.state_hash())
        if i is None:
            i = len(self._ids)
            if i >= len(self.kind):
                self._grow()
            self._ids.append(t.id)
            self._slot[t.id] = i
            self._tasks[t.id] = t
            b = bucket_of(t.id)
            self._bucket[i] = b
            self._bucket_members[b].add(t.id)
            self.pos[i, 0], self.pos[i, 1] = t.x, t.y
            self.kind[i] = kind_index(t.kind)
            self.duration[i] = t.duration
            who = t.params.get("robot") if isinstance(t.params, dict) else None
            self.foreign[i] = who is not None and who != self.robot_id
            self._bucket_hash[b] ^= h
        else:
            b = self._bucket[i]
            self._bucket_hash[b] ^= self._hash[i] ^ h
        self._hash[i] = h
        self.stage[i] = t.stage
        live_claim = t.stage == Stage.LIVE and bool(t.owner)
        self.mine[i] = live_claim and t.owner == self.robot_id
        other = live_claim and t.owner != self.robot_id
        self.other_until[i] = t.lease if other else -np.inf
        self.claim_u[i] = t.utility if other else 0.0
