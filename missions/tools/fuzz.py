"""Fuzzing of the wire decoder and of a node's receive path.

:func:`fuzz_decoder` generates random and mutated frames and feeds each to three targets:

* ``codec``: :meth:`Codec.decode` without a keyring (CRC frames reach the body parser, and
  signed frames are parsed unchecked);
* ``codec_keyring``: :meth:`Codec.decode` with the team keyring (many inputs are signed with
  the right key after mutating, so they get past the MAC to the body parser too);
* ``node`` / ``node_keyring``: ``TaskNode._receive`` of a relay node without / with the
  keyring, i.e. decode *and* merge into its replica, answer digests and summaries, record
  bids and app payloads; every ``tick_every`` inputs a planning node ticks once on the
  replica the fuzzer filled;
* ``node_signed``: the same with the keyring and the writers' Ed25519 creation keys, so a
  task new to its replica must carry its creator's valid signature (the optional 14th
  element of a DELTA row).

A *crash* is any exception other than :class:`~autonomy.codec.DecodeError`. Inputs are
built from every message type: raw random bytes, bit/byte flips, truncations, extensions,
header field changes (with the checksum or MAC recomputed so the change is what gets
tested), valid-checksum garbage and zlib-garbage bodies, random JSON of the wrong shape,
valid task rows with one field replaced by a hostile value (NaN, inf, huge or
negative numbers, lone surrogates, deep nesting, wrong types), and creation signatures that
are flipped, borrowed from another task, random, malformed, or genuine on a tampered row.

Everything is driven by one ``numpy.random.Generator`` seeded from ``seed``: a run is
reproducible, and a crash report names the input that caused it.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import struct
import traceback
import zlib
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

from autonomy.agent_sync import RobotState, TaskNode
from autonomy.baselines import make_planner
from autonomy.codec import (
    _HEADER,
    FLAG_HMAC,
    MAGIC,
    WIRE_VERSION,
    Codec,
    DecodeError,
    Keyring,
    _task_row,
)
from autonomy.codec import MsgType as MT
from autonomy.keys import derive_keys
from autonomy.network import LinkParams, SimNetwork
from autonomy.seeding import stream
from autonomy.taskdb import N_BUCKETS, TaskDB
from autonomy.tasks import kind_names
from autonomy.utility import RobotProfile

_KEYS = {"a": b"key-a", "b": b"key-b", "mc": b"key-mc"}
_SENDER = "a"
#: The writers' creation keys (derived, as ``security.sign_creations`` does, from seed 0).
_CREATORS = derive_keys(0, sorted(_KEYS))
#: Values that broke, or could break, naive decoders and the code behind them.
_HOSTILE: list[Any] = [
    float("nan"), float("inf"), -float("inf"), 10**30, -(10**30), 2**63, 2**64, -1, 0, 1.5,
    1e308, -1e308, True, False, None, "", "\ud800", "a:\udfff", ":", "x" * 300, [], {},
    [[[]]], {"a": {"b": {}}}, "exploration", "no_kind", 3, 255, 256, -0.0,
]


def _sign(data: bytes, key: bytes | None) -> bytes:
    if key is None:
        return data + struct.pack("!I", zlib.crc32(data))
    return data + hmac.new(key, data, hashlib.sha256).digest()


def build_frame(mtype: int, body: bytes, sender: str = _SENDER, counter: int = 1,
                key: bytes | None = None, version: int = WIRE_VERSION,
                flags: int | None = None, slen: int | None = None,
                blen: int | None = None) -> bytes:
    """A frame around an arbitrary body, with a correct CRC (or HMAC with ``key``).

    Header fields can be overridden to lie (``slen``/``blen`` need not match), so a fuzzer
    or a test reaches exactly the check it means to exercise.

    Args:
        mtype: Message type byte (need not be a valid :class:`MsgType`).
        body: Body bytes, sent as is.
        sender: Sender id.
        counter: Message counter.
        key: HMAC key; None for a CRC32 trailer.
        version: Wire version byte.
        flags: Flags byte (default: ``FLAG_HMAC`` iff ``key``).
        slen: Sender length field (default: the true length).
        blen: Body length field (default: the true length).

    Returns:
        The frame bytes.
    """
    s = sender.encode("utf-8", "surrogatepass")
    fl = (FLAG_HMAC if key is not None else 0) if flags is None else flags
    head = _HEADER.pack(MAGIC, version & 0xFF, mtype & 0xFF, fl & 0xFF,
                        (len(s) if slen is None else slen) & 0xFF,
                        counter & ((1 << 64) - 1),
                        (len(body) if blen is None else blen) & 0xFFFFFFFF)
    return _sign(head + s + body, key)


def _json_body(obj: Any) -> bytes:
    return zlib.compress(json.dumps(obj, separators=(",", ":")).encode("utf-8",
                                                                        "surrogatepass"))


class _Gen:
    """Input generator: valid seeds plus mutators, all from one Generator."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.counter = 1 << 20
        db = TaskDB(_SENDER, keys=_CREATORS.for_node(_SENDER))
        for i, k in enumerate(kind_names()):
            db.create_task(k, (i * 1.5, -i / 3.0), {"rock": i, "robot": "b"} if i % 2 else {})
        db.claim(f"{_SENDER}:2", -3.25, 1.0, 20.0)
        db.complete(f"{_SENDER}:3")
        self.tasks = list(db.tasks)
        self.sigs = dict(db.signatures)
        # Unsigned rows (13 fields) and signed ones (14: the creator's signature).
        self.rows = [json.loads(json.dumps(_task_row(t, s))) for t in self.tasks
                     for s in (None, self.sigs[t.id])]
        self._n_new = 0
        self.buckets = np.arange(N_BUCKETS, dtype=np.uint64) * np.uint64(2**58)

    # ------------------------------------------------------------------ helpers
    def _i(self, n: int) -> int:
        return int(self.rng.integers(n))

    def _pick(self, seq: list) -> Any:
        return seq[self._i(len(seq))]

    def _bytes(self, n: int) -> bytes:
        return bytes(self.rng.integers(0, 256, n, dtype=np.uint8))

    def _key(self) -> bytes | None:
        # Half the inputs are signed with the right key, so the keyring decoder parses
        # their bodies too; a few with a wrong one.
        r = self.rng.random()
        return _KEYS[_SENDER] if r < 0.5 else (None if r < 0.9 else b"wrong")

    def _next_counter(self) -> int:
        self.counter += 1
        return self.counter

    def valid(self) -> bytes:
        """A well-formed frame of a random type."""
        key = self._key()
        c = Codec(_SENDER, Keyring({_SENDER: key}) if key else None)
        c.counter = self._next_counter() - 1  # the codec adds one for the frame it sends
        t = self._i(5)
        if t == 0:
            idx = self.rng.permutation(len(self.tasks))[: 1 + self._i(len(self.tasks))]
            return c.encode_delta([self.tasks[j] for j in idx], self.sigs if self._i(2) else None)
        if t == 1:
            return c.encode_digest(self._i(1000), self.buckets ^ np.uint64(self._i(1 << 30)))
        if t == 2:
            b = sorted({self._i(N_BUCKETS) for _ in range(1 + self._i(4))})
            return c.encode_summary(b, {t.id: t.state_hash() for t in self.tasks[:3]})
        if t == 3:
            return c.encode_bids(float(self._i(100)), {t.id: -float(self._i(9))
                                                       for t in self.tasks[:3]})
        return c.encode_app("map" if self._i(2) else "img", self._bytes(self._i(64)))

    def rand_json(self, depth: int = 0) -> Any:
        """A random JSON value, hostile leaves included."""
        r = self._i(10)
        if depth > 4 or r < 4:
            return self._pick(_HOSTILE)
        if r < 7:
            return [self.rand_json(depth + 1) for _ in range(self._i(4))]
        return {str(self._pick(_HOSTILE)) if self._i(2) else f"k{self._i(9)}":
                self.rand_json(depth + 1) for _ in range(self._i(4))}

    # ------------------------------------------------------------------ mutators
    def m_random(self) -> bytes:
        data = self._bytes(self._i(300))
        if self._i(2):  # often start like a frame so the header checks are passed
            data = MAGIC + bytes([WIRE_VERSION]) + data[3:]
        return data

    def m_bitflip(self) -> bytes:
        f = bytearray(self.valid())
        for _ in range(1 + self._i(8)):
            f[self._i(len(f))] ^= 1 << self._i(8)
        return bytes(f)

    def m_byteset(self) -> bytes:
        f = bytearray(self.valid())
        for _ in range(1 + self._i(4)):
            f[self._i(len(f))] = self._i(256)
        return bytes(f)

    def m_truncate(self) -> bytes:
        f = self.valid()
        return f[: self._i(len(f))]

    def m_extend(self) -> bytes:
        return self.valid() + self._bytes(1 + self._i(40))

    def m_header(self) -> bytes:
        """Re-frame a valid body with one header field changed and a fresh trailer."""
        f = self.valid()
        _m, ver, mt, fl, slen, ctr, blen = _HEADER.unpack_from(f)
        body = f[_HEADER.size + slen: _HEADER.size + slen + blen]
        kw: dict[str, Any] = {"mtype": mt, "body": body, "counter": self._next_counter(),
                              "key": self._key()}
        field = self._i(7)
        if field == 0:
            kw["version"] = self._pick([0, 2, 255, WIRE_VERSION])
        elif field == 1:
            kw["mtype"] = self._pick([0, 6, 7, 255] + [int(m) for m in MT])
        elif field == 2:
            kw["flags"] = self._i(256)
        elif field == 3:
            kw["slen"] = self._i(256)
        elif field == 4:
            kw["blen"] = self._pick([0, blen - 1, blen + 1, 4 << 20, (4 << 20) + 1,
                                     0xFFFFFFFF])
        elif field == 5:
            # Old or repeated counters. No far-future one: signed with the right key it would
            # (legitimately) move the replay window past every later input.
            kw["counter"] = self._pick([0, 1, ctr])
        else:
            kw["sender"] = self._pick(["b", "mc", "zed", "", "a" * 255, "\u00e9"])
            if kw["key"] == _KEYS[_SENDER]:  # signed right for that sender, where it has a key
                kw["key"] = _KEYS.get(kw["sender"], b"none")
        return build_frame(**kw)

    def m_crc_garbage(self) -> bytes:
        """A checksummed (or signed) frame of a random type around a garbage body."""
        mt = self._pick([int(m) for m in MT])
        r = self._i(4)
        if r == 0:
            body = self._bytes(self._i(600))
        elif r == 1:
            body = zlib.compress(self._bytes(self._i(200)))
        elif r == 2:
            body = zlib.compress(b"[" * (1 + self._i(200_000)))  # deep nesting
        else:
            body = bytes([self._i(256)]) + self._bytes(self._i(40))  # APP channel lengths
        return build_frame(mt, body, counter=self._next_counter(), key=self._key())

    def m_json_shape(self) -> bytes:
        """A JSON body of the wrong shape for its (random) type."""
        mt = self._pick([int(MT.DELTA), int(MT.SUMMARY), int(MT.BIDS)])
        r = self._i(3)
        if r == 0:
            obj = self.rand_json()
        elif r == 1:
            obj = [self.rand_json(), self.rand_json()]
        else:
            obj = [[self.rand_json() for _ in range(self._i(3))],
                   [[self.rand_json(), self.rand_json()] for _ in range(self._i(3))]]
        return build_frame(mt, _json_body(obj), counter=self._next_counter(), key=self._key())

    def m_row(self) -> bytes:
        """A DELTA whose task rows are valid but for one or two hostile fields."""
        rows = []
        for _ in range(1 + self._i(3)):
            row = list(self._pick(self.rows))
            for _ in range(1 + self._i(2)):
                i = self._i(15)
                if i == 14:
                    row.append(self.rand_json())  # wrong length
                elif i == 13:  # the signature field: hostile, or a wrong-looking string
                    v = (self.rand_json() if self._i(2) else
                         self._pick(["=" * 88, "A" * 87, "A" * 89, "*" * 88, "\ud800" * 88,
                                     base64.b64encode(self._bytes(self._pick([63, 64, 65])))
                                     .decode()]))
                    row[13:] = [v]
                else:
                    row[i] = self.rand_json() if self._i(3) else self._pick(_HOSTILE)
            if self._i(4) == 0:  # a new task id, so the row is merged as a creation
                row[0] = f"{row[4] if isinstance(row[4], str) else 'a'}:{self._i(1 << 30)}"
            rows.append(row)
        if self._i(8) == 0:  # deep but legal-looking params
            row = list(self._pick(self.rows))
            p: Any = {}
            for _ in range(self._i(40)):
                p = {"p": p}
            row[5] = p
            rows.append(row)
        return build_frame(int(MT.DELTA), _json_body(rows), counter=self._next_counter(),
                           key=self._key())

    def m_sig(self) -> bytes:
        """A DELTA of new tasks whose creation signatures are forged in some way."""
        rows = []
        for _ in range(1 + self._i(3)):
            t = self._pick(self.tasks)
            sig = bytearray(self.sigs[t.id])
            row = json.loads(json.dumps(_task_row(t, bytes(sig))))
            self._n_new += 1
            creator = self._pick(["a", "b", "mc", "zed"])
            row[0], row[4] = f"{creator}:{(1 << 24) + self._n_new}", creator  # new: verified
            how = self._i(5)
            if how == 0:
                sig[self._i(64)] ^= 1 << self._i(8)  # a flipped bit
            elif how == 1:
                sig = bytearray(self.sigs[self._pick(self.tasks).id])  # another task's
            elif how == 2:
                sig = bytearray(self._bytes(64))
            elif how == 3:
                # Genuine for the row it was made for, then one immutable field changed.
                row[0], row[4] = t.id.replace(_SENDER, creator, 1), creator
                j = self._pick([1, 2, 3, 5, 6])
                row[j] = self._pick([0.5, "exploration", {"rock": 99}, 7.0])
            else:
                row.pop()  # no signature at all
            if len(row) == 14:
                row[13] = base64.b64encode(bytes(sig)).decode()
            rows.append(row)
        return build_frame(int(MT.DELTA), _json_body(rows), counter=self._next_counter(),
                           key=self._key())

    def mutators(self) -> list[tuple[str, Callable[[], bytes], float]]:
        """(name, mutator, weight)."""
        return [("random", self.m_random, 1.0), ("bitflip", self.m_bitflip, 2.0),
                ("byteset", self.m_byteset, 1.0), ("truncate", self.m_truncate, 1.0),
                ("extend", self.m_extend, 0.5), ("header", self.m_header, 1.5),
                ("crc_garbage", self.m_crc_garbage, 1.0), ("json_shape", self.m_json_shape,
                                                             1.5),
                ("row", self.m_row, 3.0), ("sig", self.m_sig, 1.0),
                ("valid", self.valid, 0.5)]


class _Target:
    """Counts of one target."""

    def __init__(self) -> None:
        self.rejected = 0
        self.accepted = 0
        self.crashes = 0
        self.reasons: Counter[str] = Counter()

    def as_dict(self) -> dict[str, Any]:
        return {"rejected": self.rejected, "accepted": self.accepted, "crashes": self.crashes,
                "reasons": dict(sorted(self.reasons.items()))}


def fuzz_decoder(n_inputs: int, seed: int, tick_every: int = 1000,
                 max_examples: int = 20) -> dict[str, Any]:
    """Feed ``n_inputs`` random and mutated frames to the decoder and a node.

    Args:
        n_inputs: Number of generated inputs (each goes to every target).
        seed: Seed of the generator (a run is reproducible).
        tick_every: Tick a planning node on the fuzzed replica every this many inputs
            (0: never), so accepted-but-odd tasks also reach the planner.
        max_examples: Crash examples kept in the report.

    Returns:
        ``{"inputs", "rejected", "accepted", "crashes", "reasons", "mutators",
        "targets", "crash_examples", "signed_replica"}``: ``rejected``/``accepted``/``reasons`` are those of
        the keyring decoder (``rejected + accepted == inputs``); ``crashes`` is the total
        over all targets; ``targets`` has the same counts per target; ``mutators`` counts
        inputs per generator; ``crash_examples`` holds (target, mutator, exception, input
        hex) of the first crashes; ``signed_replica`` counts the tasks in the verifying
        node's replica and those of them without a valid creation signature (always 0).
    """
    rng = stream(seed, "fuzz", "inputs")
    gen = _Gen(rng)
    muts = gen.mutators()
    probs = np.array([w for _, _, w in muts])
    probs /= probs.sum()
    ring = Keyring(_KEYS)
    plain = Codec("b")
    signed = Codec("b", ring)
    net = SimNetwork(stream(seed, "fuzz", "network"), LinkParams(latency_s=0.0))
    profile = RobotProfile("b", {k: 1.0 for k in kind_names()})
    relay = TaskNode("b", profile, None, net.add_node("b"))
    relay_kr = TaskNode("b", profile, None, net.add_node("b2"), keyring=ring)
    relay_signed = TaskNode("b", profile, None, net.add_node("b3"),
                            keyring=Keyring(_KEYS, _CREATORS))
    planner_node = TaskNode("mc", RobotProfile("mc", {k: 1.0 for k in kind_names()}),
                            make_planner("paper"), net.add_node("mc"))
    targets = {"codec": _Target(), "codec_keyring": _Target(), "node": _Target(),
               "node_keyring": _Target(), "node_signed": _Target()}
    examples: list[tuple[str, str, str, str]] = []
    per_mut: Counter[str] = Counter()

    def crash(name: str, mut: str, data: bytes) -> None:
        targets[name].crashes += 1
        if len(examples) < max_examples:
            examples.append((name, mut, traceback.format_exc(limit=-3), data[:200].hex()))

    for i in range(n_inputs):
        name, fn, _w = muts[int(rng.choice(len(muts), p=probs))]
        per_mut[name] += 1
        data = fn()
        for tname, codec in (("codec", plain), ("codec_keyring", signed)):
            tgt = targets[tname]
            try:
                codec.decode(data)
                tgt.accepted += 1
            except DecodeError as e:
                tgt.rejected += 1
                tgt.reasons[e.reason] += 1
            except Exception:  # noqa: BLE001 - that is what a fuzzer is for
                crash(tname, name, data)
        for tname, node in (("node", relay), ("node_keyring", relay_kr),
                            ("node_signed", relay_signed)):
            tgt = targets[tname]
            before = sum(node.decode_errors.values())
            try:
                node._receive(data, float(i))
                if sum(node.decode_errors.values()) > before:
                    tgt.rejected += 1
                else:
                    tgt.accepted += 1
            except Exception:  # noqa: BLE001
                crash(tname, name, data)
        if tick_every and (i + 1) % tick_every == 0:
            # Hand the fuzzed replica's tasks to a planning node, which then plans over them.
            try:
                planner_node.db.merge_many(list(relay.db.tasks))
                planner_node.tick(float(i), RobotState(0.0, 0.0))
            except Exception:  # noqa: BLE001
                crash("node", "tick", b"")
            net.advance(float(i))  # drain what the nodes sent (summaries, deltas)
            for tr in net.nodes.values():
                tr.receive()
    targets["node"].reasons = relay.decode_errors.copy()
    targets["node_keyring"].reasons = relay_kr.decode_errors.copy()
    targets["node_signed"].reasons = relay_signed.decode_errors.copy()
    # Every task the verifying node accepted carries its creator's valid signature.
    unverified = sum(not _CREATORS.verify_task(t, relay_signed.db.signature(t.id))
                     for t in relay_signed.db.tasks)
    kr = targets["codec_keyring"]
    return {"inputs": n_inputs, "rejected": kr.rejected, "accepted": kr.accepted,
            "crashes": sum(t.crashes for t in targets.values()),
            "reasons": dict(sorted(kr.reasons.items())), "mutators": dict(sorted(
                per_mut.items())), "targets": {k: t.as_dict() for k, t in targets.items()},
            "crash_examples": examples, "signed_replica": {
                "tasks": len(relay_signed.db), "unverified": unverified}}
