"""Wire format: round trips, rejection of bad frames, HMAC and replay protection."""

from __future__ import annotations

import logging
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autonomy.agent_sync import RobotState, TaskNode
from autonomy.codec import WIRE_VERSION, Codec, DecodeError, Keyring, MsgType
from autonomy.network import LinkParams, SimNetwork
from autonomy.taskdb import N_BUCKETS, TaskDB
from autonomy.utility import RobotProfile


def _tasks(n: int = 5) -> list:
    db = TaskDB("a")
    for i in range(n):
        db.create_task("rock_candidate", (i * 1.5, -i / 3), {"rock": i})
    db.claim("a:2", -3.25, 1.0, 20.0)
    db.complete("a:3")
    return list(db.tasks)


def test_delta_round_trip_is_exact() -> None:
    tasks = _tasks()
    msg = Codec("b").decode(Codec("a").encode_delta(tasks))
    assert msg.type == MsgType.DELTA and msg.sender == "a" and msg.counter == 1
    assert [(t.id, t.kind, t.x, t.y, t.params, t.state_key()) for t in msg.payload] == [
        (t.id, t.kind, t.x, t.y, t.params, t.state_key()) for t in tasks]
    assert [t.state_hash() for t in msg.payload] == [t.state_hash() for t in tasks]


def test_other_types_round_trip() -> None:
    c, d = Codec("a"), Codec("b")
    buckets = np.arange(N_BUCKETS, dtype=np.uint64) * np.uint64(2**60)
    n, b = d.decode(c.encode_digest(7, buckets)).payload
    assert n == 7 and np.array_equal(b, buckets)
    assert d.decode(c.encode_summary([1, 5], {"a:1": 2**63 + 1})).payload == (
        [1, 5], {"a:1": 2**63 + 1})
    assert d.decode(c.encode_bids(3.5, {"a:1": -2.0})).payload == (3.5, {"a:1": -2.0})
    assert c.counter == 3


def test_compact_size() -> None:
    tasks = _tasks(100)
    size = len(Codec("a").encode_delta(tasks))
    assert size < 30 * len(tasks)  # zlib(JSON): ~20 B per task here


def _reason(data: bytes) -> str:
    with pytest.raises(DecodeError) as e:
        Codec("b").decode(data)
    return e.value.reason


def test_rejects_truncated_every_length() -> None:
    frame = Codec("a").encode_delta(_tasks())
    for k in range(len(frame)):
        assert _reason(frame[:k]) == "truncated"


def test_rejects_wrong_version_magic_and_corruption() -> None:
    frame = bytearray(Codec("a").encode_delta(_tasks()))
    bad = bytearray(frame)
    bad[2] = WIRE_VERSION + 1
    assert _reason(bytes(bad)) == "version"
    bad = bytearray(frame)
    bad[0:2] = b"XX"
    assert _reason(bytes(bad)) == "magic"
    bad = bytearray(frame)
    bad[-10] ^= 0x40
    assert _reason(bytes(bad)) == "checksum"


def test_rejects_valid_checksum_but_bad_body() -> None:
    import zlib

    from autonomy.codec import _HEADER, MAGIC

    body = zlib.compress(b'[["a:1","no_such_kind",0,0,"a",{},1,0,0,"",0,0,1]]')
    head = _HEADER.pack(MAGIC, WIRE_VERSION, int(MsgType.DELTA), 0, 1, 1, len(body))
    data = head + b"a" + body
    assert _reason(data + struct.pack("!I", zlib.crc32(data))) == "body"


@given(st.binary(max_size=200))
def test_random_bytes_only_raise_decode_error(data: bytes) -> None:
    try:
        Codec("b").decode(data)
    except DecodeError:
        pass


def test_hmac_signature_and_replay() -> None:
    ring = Keyring({"a": b"ka", "b": b"kb"})
    tx, rx = Codec("a", ring), Codec("b", ring)
    f1, f2, f3 = (tx.encode_bids(float(i), {}) for i in range(3))
    assert rx.decode(f3).counter == 3
    assert rx.decode(f1).counter == 1  # reordered, inside the window: accepted
    with pytest.raises(DecodeError) as e:
        rx.decode(f1)
    assert e.value.reason == "replay"
    forged = Codec("a", Keyring({"a": b"wrong"})).encode_bids(0.0, {})
    with pytest.raises(DecodeError) as e:
        rx.decode(forged)
    assert e.value.reason == "signature"
    with pytest.raises(DecodeError) as e:
        rx.decode(Codec("a").encode_bids(0.0, {}))  # unsigned frame
    assert e.value.reason == "signature"
    with pytest.raises(DecodeError) as e:
        rx.decode(Codec("zed", Keyring({"zed": b"k"})).encode_bids(0.0, {}))
    assert e.value.reason == "unknown_sender"
    assert rx.decode(f2).counter == 2


def test_node_counts_logs_and_survives_bad_frames(caplog: pytest.LogCaptureFixture) -> None:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0))
    a = TaskNode("a", RobotProfile("a", {"exploration": 1.0}), None, net.add_node("a"))
    b = TaskNode("b", RobotProfile("b", {"exploration": 1.0}), None, net.add_node("b"))
    good = a.codec.encode_delta([a.create_task("exploration", (1, 2))])
    tr = net.nodes["a"]
    for junk in (b"", b"FS", good[:-1], b"\x00" * 40, good[:5] + b"!" + good[6:]):
        tr.send("b", junk)
    tr.send("b", good)
    net.advance(1.0)
    with caplog.at_level(logging.WARNING, logger="autonomy.sync"):
        b.tick(1.0, RobotState(0.0, 0.0))
    assert b.stats()["decode_errors"] == 5
    assert sum("rejected frame" in r.message for r in caplog.records) == 5
    assert "a:1" in b.db  # the good frame after the junk still got through


def test_delta_carries_creation_signatures_per_row() -> None:
    from autonomy.keys import derive_keys

    keys = derive_keys(3, ["a"])
    db = TaskDB("a", keys=keys)
    signed = db.create_task("exploration", (1.0, 2.0))
    unsigned = TaskDB("a").create_task("exploration", (5.0, 6.0))
    unsigned.id = "a:77"
    frame = Codec("a").encode_delta([signed, unsigned], db.signatures)
    msg = Codec("b").decode(frame)
    assert [t.id for t in msg.payload] == [signed.id, "a:77"]
    assert msg.signatures == {signed.id: db.signature(signed.id)}
    assert keys.verify_task(msg.payload[0], msg.signatures[signed.id])
    assert WIRE_VERSION == 1  # rows without a signature are the version-1 rows unchanged
    # Other message types never carry signatures.
    assert Codec("b").decode(Codec("a").encode_bids(1.0, {})).signatures == {}
