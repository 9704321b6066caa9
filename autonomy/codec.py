"""Versioned wire format of the task-sync messages.

Frame layout (network byte order)::

    magic  "FS"        2 B
    version            1 B   (WIRE_VERSION)
    type               1 B   (MsgType)
    flags              1 B   bit0: HMAC-SHA256 trailer instead of CRC32
    sender length      1 B
    counter            8 B   per-sender monotonic message counter (replay protection)
    body length        4 B
    sender             n B   utf-8
    body               m B   zlib(JSON) for task lists, packed struct for digests
    trailer            4 B CRC32 of everything before, or 32 B HMAC-SHA256 with the
                       sender's key from a :class:`Keyring`

A DELTA body is a JSON list of task rows ``[id, kind, x, y, creator, params, duration,
stage, epoch, owner, utility, lease, version]``; a row may carry a 14th element, the
creator's Ed25519 signature of the task's immutable fields (base64 of 64 B,
:mod:`autonomy.keys`), which receivers holding the team's public keys require before a task
enters their replica. Rows without it are byte for byte the version-1 rows they always were,
so runs without creation signatures send exactly the frames they sent before.

Anything malformed, truncated, of another version, failing its checksum/signature or
replayed raises :class:`DecodeError` with a ``reason``; the receiving node counts and logs it
and carries on.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import json
import math
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from autonomy.taskdb import N_BUCKETS
from autonomy.tasks import Stage, Task, kind_spec

if TYPE_CHECKING:
    from autonomy.keys import CreatorKeys

MAGIC = b"FS"
WIRE_VERSION = 1
_HEADER = struct.Struct("!2sBBBBQI")
_DIGEST = struct.Struct(f"<I{N_BUCKETS}Q")
FLAG_HMAC = 0x01
MAX_BODY = 4 << 20  # refuse absurd lengths before allocating anything
MAX_INFLATED = 16 << 20  # a compressed body may not inflate past this (zip bombs)
_COUNTER_WINDOW = 256  # accept reordered counters this far behind the newest (not repeats)


class MsgType(IntEnum):
    """Message types of the sync protocol."""

    DELTA = 1  # task states (eager push or answer to a summary)
    DIGEST = 2  # task count + per-bucket state hashes
    SUMMARY = 3  # id → state hash for some buckets: "send me what differs"
    BIDS = 4  # the sender's current plan utilities (paper Alg. 1 "Communicate(u_n)")
    APP = 5  # application payload on a named channel (map tiles, context images, results)
    PORT = 6  # an agent-port message (autonomy.messages: Observation, Command, AgentReport)


class Priority(IntEnum):
    """Link queue classes: lower goes first on a busy link."""

    URGENT = 0  # claims, completions, plan bids
    SYNC = 1  # digests and summaries
    BULK = 2  # anti-entropy repairs, new-task bursts


class DecodeError(ValueError):
    """A received frame was rejected.

    Attributes:
        reason: Short machine-readable cause (``truncated``, ``magic``, ``version``,
            ``checksum``, ``signature``, ``replay``, ``unknown_sender``, ``type``, ``body``,
            ``oversized``).
    """

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


class Keyring:
    """Per-robot HMAC keys, and optionally the team's creation-signature keys.

    Args:
        keys: Node id → secret key bytes (the frame layer's HMAC keys).
        creators: Ed25519 keys of the team's writers (:class:`autonomy.keys.CreatorKeys`):
            with them every node signs the tasks it creates and accepts a new task only
            with its creator's valid signature. None: creations are not signed (as before).
        frames: False for a keyring that only carries ``creators``: frames then keep their
            CRC32 trailer (no HMAC, no replay window), as without a keyring.
    """

    def __init__(self, keys: dict[str, bytes], creators: CreatorKeys | None = None,
                 frames: bool = True) -> None:
        self._keys = dict(keys)
        self.creators = creators
        self.frames = frames

    def key(self, node_id: str) -> bytes | None:
        """The key of a node, or None if it has none."""
        return self._keys.get(node_id)


@dataclass(slots=True)
class Message:
    """A decoded message.

    Attributes:
        type: Message type.
        sender: Node id from the header (authenticated when a keyring is used).
        counter: The sender's message counter.
        payload: Type-dependent: DELTA → list[Task]; DIGEST → (count, np.ndarray of
            bucket hashes); SUMMARY → (list of buckets, dict id → hash); BIDS →
            (timestamp, dict task id → utility); APP → (channel, bytes); PORT → the
            agent-port message (an ``autonomy.messages`` object).
        size: Size of the frame in bytes.
        signatures: DELTA only: task id → the creator's signature carried with that task
            (rows without one are absent).
    """

    type: MsgType
    sender: str
    counter: int
    payload: Any
    size: int
    signatures: dict[str, bytes] = field(default_factory=dict)


def _task_row(t: Task, sig: bytes | None = None) -> list:
    row = [t.id, t.kind, t.x, t.y, t.creator, t.params, t.duration, int(t.stage), t.epoch,
           t.owner, t.utility, t.lease, t.version]
    if sig is not None:
        row.append(base64.b64encode(sig).decode("ascii"))
    return row


#: Length of a creation signature (Ed25519) and of its base64 form in a row.
SIG_LEN = 64
_SIG_B64_LEN = 88


def _text(v: Any) -> bool:
    """A str that survives ``.encode()`` (JSON may carry lone surrogates, which would crash
    the state hash and bucket of a merged task far from the decoder)."""
    if not isinstance(v, str):
        return False
    try:
        v.encode()
    except UnicodeEncodeError:
        return False
    return True


def _num(v: Any) -> bool:
    # bool is an int subclass, but True is no coordinate; reject it with the other types.
    return isinstance(v, int | float) and not isinstance(v, bool)


def _int_in(v: Any, lo: int, hi: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v < hi


#: Nesting allowed inside a task's ``params``. json.loads accepts nesting almost up to the
#: recursion limit, and re-encoding such a task later (anti-entropy answers run deeper in
#: the stack than the decoder) would then raise RecursionError inside a node.
MAX_PARAMS_DEPTH = 16


def _shallow(v: Any, depth: int = MAX_PARAMS_DEPTH) -> bool:
    stack = [(v, 0)]  # iterative: the check itself must not recurse
    while stack:
        x, d = stack.pop()
        if isinstance(x, dict | list):
            if d >= depth:
                return False
            stack.extend((y, d + 1) for y in (x.values() if isinstance(x, dict) else x))
    return True


def _row_sig(v: Any) -> bytes:
    """The creation signature of a row's 14th element (strict base64 of 64 B)."""
    if not isinstance(v, str) or len(v) != _SIG_B64_LEN:
        raise DecodeError("body", "bad creation signature")
    try:
        sig = base64.b64decode(v.encode("ascii"), validate=True)
    except (UnicodeEncodeError, binascii.Error, ValueError):
        raise DecodeError("body", "bad creation signature") from None
    if len(sig) != SIG_LEN:
        raise DecodeError("body", "bad creation signature")
    return sig


def _row_task(r: Any) -> Task:
    if not isinstance(r, list) or len(r) not in (13, 14):
        raise DecodeError("body", "bad task row")
    tid, kind, x, y, creator, params, dur, stage, epoch, owner, util, lease, ver = r[:13]
    if not (_text(tid) and _text(kind) and _text(creator) and _text(owner)
            and isinstance(params, dict)):
        raise DecodeError("body", "bad task field types")
    if not _shallow(params):
        raise DecodeError("body", "task params nested too deep")
    if not all(_num(v) for v in (x, y, dur, util, lease)):
        raise DecodeError("body", "bad task number types")
    # Ranges the replica relies on: the state hash packs epoch as int64 and version as
    # uint64 (larger values would raise struct.error inside the merge), and NaN breaks the
    # total merge order (replicas that saw the same states could then disagree).
    if not (_int_in(stage, 0, 256) and _int_in(epoch, 0, 1 << 63)
            and _int_in(ver, 0, 1 << 64)):
        raise DecodeError("body", "task integer field out of range")
    try:
        xf, yf, df, uf, lf = float(x), float(y), float(dur), float(util), float(lease)
        kind_spec(kind)
        st = Stage(stage)
    except (KeyError, ValueError, TypeError, OverflowError) as e:
        raise DecodeError("body", str(e)) from None
    if not (math.isfinite(xf) and math.isfinite(yf) and math.isfinite(df) and df >= 0.0):
        raise DecodeError("body", "task position/duration not finite or negative")
    if math.isnan(uf) or math.isnan(lf):
        raise DecodeError("body", "NaN claim utility/lease")
    return Task(tid, kind, xf, yf, creator, params, df, st, epoch, owner, uf, lf, ver)


def _pairs(items: Any) -> list:
    """A JSON list of [key, value] pairs (a dict or string would unpack silently)."""
    if not isinstance(items, list) or not all(
            isinstance(p, list) and len(p) == 2 for p in items):
        raise DecodeError("body", "expected a list of pairs")
    return items


class Codec:
    """Encoder/decoder of one node (owns its send counter and replay windows).

    Args:
        node_id: The node's id (written as sender).
        keyring: If given (and not ``frames=False``), frames are signed with the node's key
            and incoming frames must carry a valid HMAC of their sender's key and a fresh
            counter. Creation signatures are not the codec's business: it carries them
            (:attr:`Message.signatures`), the replica checks them.
    """

    def __init__(self, node_id: str, keyring: Keyring | None = None) -> None:
        self.node_id = node_id
        self._sender = node_id.encode()
        if len(self._sender) > 255:
            raise ValueError("node id too long")
        #: The frame layer's HMAC keys (None: CRC32 frames).
        self.keyring = keyring if keyring is not None and keyring.frames else None
        self.counter = 0
        self._seen: dict[str, tuple[int, set[int]]] = {}

    # ------------------------------------------------------------------ encode
    def _frame(self, mtype: MsgType, body: bytes) -> bytes:
        self.counter += 1
        key = self.keyring.key(self.node_id) if self.keyring else None
        flags = FLAG_HMAC if key is not None else 0
        head = _HEADER.pack(MAGIC, WIRE_VERSION, int(mtype), flags, len(self._sender),
                            self.counter, len(body))
        data = head + self._sender + body
        if key is not None:
            return data + hmac.new(key, data, hashlib.sha256).digest()
        return data + struct.pack("!I", zlib.crc32(data))

    @staticmethod
    def _pack_json(obj: Any) -> bytes:
        return zlib.compress(json.dumps(obj, separators=(",", ":")).encode(), 6)

    def encode_delta(self, tasks: list[Task],
                     signatures: Mapping[str, bytes] | None = None) -> bytes:
        """Frame a list of task states.

        Args:
            tasks: The states.
            signatures: Task id → its creator's signature, sent with the task where known
                (a relay forwards the creator's signature; it cannot make one).
        """
        sig = signatures.get if signatures else (lambda _tid: None)
        return self._frame(MsgType.DELTA, self._pack_json([_task_row(t, sig(t.id))
                                                           for t in tasks]))

    def encode_digest(self, count: int, buckets: np.ndarray) -> bytes:
        """Frame a replica digest (task count + bucket hashes)."""
        return self._frame(MsgType.DIGEST, _DIGEST.pack(count, *[int(b) for b in buckets]))

    def encode_summary(self, buckets: list[int], summary: dict[str, int]) -> bytes:
        """Frame a bucket summary (id → state hash) asking the peer for differing tasks."""
        return self._frame(MsgType.SUMMARY, self._pack_json([buckets, list(summary.items())]))

    def encode_bids(self, stamp: float, bids: dict[str, float]) -> bytes:
        """Frame the sender's plan utilities at sim time ``stamp``."""
        return self._frame(MsgType.BIDS, self._pack_json([stamp, list(bids.items())]))

    def encode_app(self, channel: str, payload: bytes) -> bytes:
        """Frame an application payload (raw bytes) on a named channel."""
        ch = channel.encode()
        if not 0 < len(ch) < 256:
            raise ValueError(f"channel name must be 1..255 bytes, got {channel!r}")
        return self._frame(MsgType.APP, bytes([len(ch)]) + ch + bytes(payload))

    def encode_port(self, message: Any) -> bytes:
        """Frame an agent-port message (:mod:`autonomy.messages`), signed like any frame:
        how an observation, a command or a report crosses a process boundary."""
        from autonomy.messages import to_wire

        return self._frame(MsgType.PORT, to_wire(message))

    # ------------------------------------------------------------------ decode
    def decode(self, data: bytes) -> Message:
        """Parse and check a frame.

        Raises:
            DecodeError: On any malformed, truncated, wrong-version, corrupt, forged or
                replayed frame.
        """
        if not isinstance(data, bytes | bytearray | memoryview):
            raise DecodeError("type", "not bytes")
        data = bytes(data)
        if len(data) < _HEADER.size:
            raise DecodeError("truncated", f"{len(data)} B < header")
        magic, ver, mtype, flags, slen, counter, blen = _HEADER.unpack_from(data)
        if magic != MAGIC:
            raise DecodeError("magic", repr(magic))
        if ver != WIRE_VERSION:
            raise DecodeError("version", f"{ver} != {WIRE_VERSION}")
        if blen > MAX_BODY:
            raise DecodeError("oversized", f"body length {blen} > {MAX_BODY}")
        trailer = 32 if flags & FLAG_HMAC else 4
        end = _HEADER.size + slen + blen
        if len(data) != end + trailer:
            raise DecodeError("truncated", f"{len(data)} B != {end + trailer} B")
        try:
            sender = data[_HEADER.size: _HEADER.size + slen].decode()
        except UnicodeDecodeError:
            raise DecodeError("body", "sender not utf-8") from None
        signed, mac = data[:end], data[end:]
        if self.keyring is not None:
            key = self.keyring.key(sender)
            if key is None:
                raise DecodeError("unknown_sender", sender)
            if not flags & FLAG_HMAC or not hmac.compare_digest(
                mac, hmac.new(key, signed, hashlib.sha256).digest()
            ):
                raise DecodeError("signature", sender)
        elif flags & FLAG_HMAC:
            pass  # no keyring: accept signed frames unchecked (mixed deployments)
        elif struct.unpack("!I", mac)[0] != zlib.crc32(signed):
            raise DecodeError("checksum")
        try:
            mt = MsgType(mtype)
        except ValueError:
            raise DecodeError("type", str(mtype)) from None
        payload = self._body(mt, data[_HEADER.size + slen: end])
        sigs: dict[str, bytes] = {}
        if mt == MsgType.DELTA:
            payload, sigs = payload
        if self.keyring is not None:
            self._check_replay(sender, counter)  # only after the MAC proved the counter
        return Message(mt, sender, counter, payload, len(data), sigs)

    def _check_replay(self, sender: str, counter: int) -> None:
        top, recent = self._seen.get(sender, (0, set()))
        if counter in recent or counter + _COUNTER_WINDOW <= top:
            raise DecodeError("replay", f"{sender}#{counter}")
        recent.add(counter)
        if counter > top:
            top = counter
            recent = {c for c in recent if c + _COUNTER_WINDOW > top}
        self._seen[sender] = (top, recent)

    @staticmethod
    def _body(mt: MsgType, body: bytes) -> Any:
        if mt == MsgType.PORT:
            from autonomy.messages import WireError, from_wire

            try:
                return from_wire(body)
            except (WireError, RecursionError) as e:
                raise DecodeError("body", f"port: {e}") from None
        if mt == MsgType.APP:
            if not body or len(body) < 1 + body[0] or body[0] == 0:
                raise DecodeError("body", "app channel")
            try:
                channel = body[1: 1 + body[0]].decode()
            except UnicodeDecodeError:
                raise DecodeError("body", "app channel not utf-8") from None
            return channel, body[1 + body[0]:]
        if mt == MsgType.DIGEST:
            if len(body) != _DIGEST.size:
                raise DecodeError("body", "digest size")
            vals = _DIGEST.unpack(body)
            return vals[0], np.array(vals[1:], dtype=np.uint64)
        try:
            inflater = zlib.decompressobj()
            raw = inflater.decompress(body, MAX_INFLATED)
            if inflater.unconsumed_tail:
                raise DecodeError("oversized", "inflates past the size limit")
            obj = json.loads(raw)
        except (zlib.error, ValueError, UnicodeDecodeError, RecursionError) as e:
            if isinstance(e, DecodeError):
                raise
            raise DecodeError("body", str(e)) from None
        try:
            if mt == MsgType.DELTA:
                if not isinstance(obj, list):
                    raise DecodeError("body", "delta not a list")
                tasks, sigs = [], {}
                for r in obj:
                    t = _row_task(r)
                    if len(r) == 14:
                        sigs[t.id] = _row_sig(r[13])
                    tasks.append(t)
                return tasks, sigs
            if not isinstance(obj, list) or len(obj) != 2:
                raise DecodeError("body", "expected [header, items]")
            if mt == MsgType.SUMMARY:
                buckets, items = obj
                if not isinstance(buckets, list) or not all(
                        _int_in(b, 0, N_BUCKETS) for b in buckets):
                    raise DecodeError("body", "bucket out of range")
                summary = {}
                for k, v in _pairs(items):
                    if not (isinstance(k, str) and _int_in(v, 0, 1 << 64)):
                        raise DecodeError("body", "bad summary entry")
                    summary[k] = v
                return list(buckets), summary
            stamp, items = obj
            if not _num(stamp) or not math.isfinite(float(stamp)):
                # A NaN stamp would freeze the sender's bids: no later stamp compares >= it.
                raise DecodeError("body", "bad bid stamp")
            bids = {}
            for k, v in _pairs(items):
                if not (isinstance(k, str) and _num(v)) or math.isnan(float(v)):
                    raise DecodeError("body", "bad bid entry")
                bids[k] = float(v)
            return float(stamp), bids
        except (TypeError, ValueError, OverflowError) as e:
            if isinstance(e, DecodeError):
                raise
            raise DecodeError("body", str(e)) from None
