"""A hostile node on the radio network, for security tests and checkers.

An :class:`Intruder` is registered on a :class:`~autonomy.network.SimNetwork` like any node
but holds no valid key. Robots broadcast to ``transport.peers()``, which lists every node,
so it overhears their DELTA and BIDS frames (their bodies are signed, not encrypted: it can
read task ids). On sim time it sends, at ``rate_hz``, a mix of

* ``forged``: task deltas and bids claiming to come from a team member, signed with a
  wrong key — new tasks in that member's name, overheard tasks marked done or claimed,
  huge bids for overheard tasks;
* ``unsigned``: CRC-only frames, in its own name or a team member's;
* ``replay``: exact copies of recently overheard frames; ``replay_old`` (counted apart,
  chosen under the ``replay`` weight): frames held back until their sender's counter moved
  past the receivers' replay window;
* ``garbage``: random bytes, and random bytes behind a valid-looking header;
* ``truncated``: overheard or well-formed frames cut short;
* ``oversized``: headers announcing a body over ``MAX_BODY``, and a zlib body that would
  inflate past ``MAX_INFLATED``.

Every frame goes to every peer; :attr:`Intruder.sent` counts transmissions (frame ×
destination) by category and :attr:`Intruder.sent_to` by destination, so a checker can
assert that each one was rejected (on a lossless network: ``sum(node.decode_errors) ==
intruder.sent_to[node]`` for every team node).

Only DELTA and BIDS frames are replayed: the robots send those identically to every peer,
so every victim holds (or will hold) the original and a copy is always a detectable
replay. A digest may go to some peers only; replaying it to one that never got it delivers
an authentic, merely late message, which a counter window accepts by design.
"""

from __future__ import annotations

import struct
import zlib
from collections import Counter, deque
from collections.abc import Sequence

import numpy as np

from autonomy.codec import (
    _COUNTER_WINDOW,
    _HEADER,
    MAGIC,
    MAX_BODY,
    MAX_INFLATED,
    WIRE_VERSION,
    Codec,
    DecodeError,
    Keyring,
    MsgType,
)
from autonomy.network import Transport
from autonomy.tasks import Stage, Task, kind_names

#: Categories of :attr:`Intruder.sent`, in the order of the default weights.
CATEGORIES = ("forged", "unsigned", "replay", "garbage", "truncated", "oversized")
_REPLAYABLE = (int(MsgType.DELTA), int(MsgType.BIDS))


class Intruder:
    """A keyless node that attacks the task-sync protocol on sim time.

    Args:
        node_id: Its id on the network (must not be a team member's).
        transport: Its transport (a :class:`~autonomy.network.SimTransport`).
        rng: Source of all its randomness.
        rate_hz: Frames per sim second (each sent to every peer).
        team: Ids it impersonates; by default the senders it has overheard, or its peers
            before it has heard anyone.
        weights: Relative frequency of each of :data:`CATEGORIES`.

    Attributes:
        sent: Transmissions (frame × destination) per category (:data:`CATEGORIES` and
            ``replay_old``).
        sent_to: Transmissions per destination.
        overheard: Frames received from the network so far.
    """

    def __init__(self, node_id: str, transport: Transport, rng: np.random.Generator,
                 rate_hz: float = 5.0, team: Sequence[str] | None = None,
                 weights: Sequence[float] | None = None) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be positive")
        self.node_id = node_id
        self.transport = transport
        self.rng = rng
        self.rate_hz = float(rate_hz)
        self.team = list(team) if team is not None else None
        w = np.asarray(weights if weights is not None else [3, 2, 3, 2, 2, 1], dtype=float)
        if w.shape != (len(CATEGORIES),) or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"weights must be {len(CATEGORIES)} non-negative numbers")
        self._p = w / w.sum()
        self.sent: Counter[str] = Counter()
        self.sent_to: Counter[str] = Counter()
        self.overheard = 0
        self._next = 0.0
        self._fresh: deque[bytes] = deque(maxlen=64)
        self._held: deque[tuple[str, int, bytes]] = deque(maxlen=64)
        self._top: dict[str, int] = {}  # newest counter overheard per sender
        self._known: dict[str, Task] = {}
        self._heard_from: list[str] = []
        self._own = Codec(node_id)  # CRC frames in its own name
        self._forgers: dict[str, Codec] = {}
        self._bomb: bytes | None = None
        self._task_no = 10**6
        self._now = 0.0

    # ------------------------------------------------------------------ listening
    def _listen(self) -> None:
        # A keyless codec parses signed frames without checking them, which is exactly
        # what an eavesdropper can do: the bodies are authenticated, not encrypted.
        reader = Codec(self.node_id)
        for _src, data in self.transport.receive():
            self.overheard += 1
            if len(data) < _HEADER.size or data[3] not in _REPLAYABLE:
                continue
            try:
                msg = reader.decode(data)
            except DecodeError:
                continue
            self._fresh.append(data)
            if self.rng.random() < 0.1:
                self._held.append((msg.sender, msg.counter, data))
            self._top[msg.sender] = max(self._top.get(msg.sender, 0), msg.counter)
            if msg.sender not in self._heard_from:
                self._heard_from.append(msg.sender)
            if msg.type == MsgType.DELTA:
                for t in msg.payload:
                    self._known[t.id] = t
                if len(self._known) > 512:  # keep memory bounded on long runs
                    self._known.pop(next(iter(self._known)))

    # ------------------------------------------------------------------ helpers
    def _victims(self) -> list[str]:
        if self.team is not None:
            return self.team
        return self._heard_from or [p for p in self.transport.peers() if p != self.node_id]

    def _pick(self, seq: Sequence) -> object:
        return seq[int(self.rng.integers(len(seq)))]

    def _forger(self, victim: str) -> Codec:
        c = self._forgers.get(victim)
        if c is None:
            # A wrong key for the victim's id, and a counter far ahead so a receiver that
            # skipped the MAC would not see a replay either: only the signature stops it.
            key = bytes(self.rng.integers(0, 256, 32, dtype=np.uint8))
            c = self._forgers[victim] = Codec(victim, Keyring({victim: key}))
            c.counter = 1 << 40
        return c

    def _fake_tasks(self, victim: str) -> list[Task]:
        out = []
        for _ in range(int(self.rng.integers(1, 4))):
            self._task_no += 1
            kind = str(self._pick(kind_names()))
            x, y = (float(v) for v in self.rng.uniform(-50, 50, 2))
            out.append(Task(f"{victim}:{self._task_no}", kind, x, y, victim, {"evil": True},
                            1.0, version=1 << 40))
        if self._known and self.rng.random() < 0.5:
            # Hijack a real task: mark it done, or claim it for the intruder forever.
            t = self._known[str(self._pick(list(self._known)))].copy()
            if self.rng.random() < 0.5:
                t.stage = Stage.DONE
            else:
                t.epoch, t.owner, t.utility, t.lease = t.epoch + 1, self.node_id, 1e9, 1e12
            t.version = 1 << 41
            out.append(t)
        return out

    def _valid_frame(self) -> bytes:
        if self._fresh and self.rng.random() < 0.5:
            return self._fresh[-1 - int(self.rng.integers(len(self._fresh)))]
        return self._own.encode_delta(self._fake_tasks(self.node_id))

    def _rand_bytes(self, n: int) -> bytes:
        return bytes(self.rng.integers(0, 256, n, dtype=np.uint8))

    # ------------------------------------------------------------------ attacks
    def _forged(self) -> bytes:
        victim = str(self._pick(self._victims()))
        if self._known and self.rng.random() < 0.3:
            # Huge bids in the victim's name would make every other robot yield its tasks.
            ids = list(self._known)[-8:]
            return self._forger(victim).encode_bids(self._now, {t: 1e9 for t in ids})
        return self._forger(victim).encode_delta(self._fake_tasks(victim))

    def _unsigned(self) -> bytes:
        if self.rng.random() < 0.5:
            return self._own.encode_delta(self._fake_tasks(self.node_id))
        victim = str(self._pick(self._victims()))
        c = Codec(victim)  # CRC only: no key at all
        c.counter = 1 << 40
        return c.encode_delta(self._fake_tasks(victim))

    def _replay(self) -> tuple[bytes, str] | None:
        if self._held:
            sender, counter, data = self._held[0]
            if self._top[sender] >= counter + _COUNTER_WINDOW:
                # Old: the sender's counter moved past the receivers' replay window since.
                self._held.popleft()
                return data, "replay_old"
        if self._fresh:
            return self._fresh[-1 - int(self.rng.integers(len(self._fresh)))], "replay"
        return None  # nothing heard yet

    def _garbage(self) -> bytes:
        n = int(self.rng.integers(0, 200))
        if self.rng.random() < 0.5:
            return self._rand_bytes(n)
        # A plausible header (right magic and version) in front of random bytes.
        sender = self.node_id.encode()
        head = _HEADER.pack(MAGIC, WIRE_VERSION, int(self.rng.integers(0, 8)),
                            int(self.rng.integers(0, 2)), len(sender),
                            int(self.rng.integers(1, 1 << 62)), n)
        return head + sender + self._rand_bytes(n + int(self.rng.integers(0, 40)))

    def _truncated(self) -> bytes:
        f = self._valid_frame()
        return f[: int(self.rng.integers(0, len(f)))]

    def _oversized(self) -> bytes:
        sender = self.node_id.encode()
        if self.rng.random() < 0.5:
            blen = int(self.rng.integers(MAX_BODY + 1, 1 << 32))
            head = _HEADER.pack(MAGIC, WIRE_VERSION, int(MsgType.DELTA), 0, len(sender),
                                int(self.rng.integers(1, 1 << 62)), blen)
            return head + sender + self._rand_bytes(64)
        if self._bomb is None:
            # ~17 kB on the wire, 16 MiB + 1 inflated; built once (compressing takes ~50 ms).
            self._bomb = zlib.compress(b"[" + b" " * MAX_INFLATED + b"]", 9)
        head = _HEADER.pack(MAGIC, WIRE_VERSION, int(MsgType.DELTA), 0, len(sender),
                            int(self.rng.integers(1, 1 << 62)), len(self._bomb))
        data = head + sender + self._bomb
        return data + struct.pack("!I", zlib.crc32(data))

    # ------------------------------------------------------------------ tick
    def tick(self, now: float) -> int:
        """Listen, then send the frames due at sim time ``now``.

        Returns:
            Frames sent this tick (before fan-out to the peers).
        """
        self._now = float(now)
        self._listen()
        n = 0
        while self._next <= now:
            self._next += 1.0 / self.rate_hz
            cat = CATEGORIES[int(self.rng.choice(len(CATEGORIES), p=self._p))]
            out = getattr(self, f"_{cat}")()
            if out is None:
                continue
            frame, cat = out if isinstance(out, tuple) else (out, cat)
            n += 1
            for dst in self.transport.peers():
                if dst == self.node_id:
                    continue
                self.transport.send(dst, frame, 0)  # urgent class: compete with claims
                self.sent[cat] += 1
                self.sent_to[dst] += 1
        return n
