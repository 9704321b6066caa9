"""Security of the task sync: authentication, replay protection, hostile frames, intruders.

Every rejection test feeds frames to a real :class:`TaskNode` with the team keyring and
checks four things: the frame is rejected with the expected reason, the node counts it in
``decode_errors`` and logs it, it does not crash, and its replica is unchanged (snapshot
hash); then a good frame still gets through.
"""

from __future__ import annotations

import base64
import logging
import math
import zlib
from collections import Counter

import numpy as np
import pytest

from autonomy.agent_sync import TaskNode
from autonomy.codec import MAX_BODY, MAX_INFLATED, WIRE_VERSION, Codec, Keyring, MsgType
from autonomy.keys import derive_keys, task_bytes
from autonomy.network import LinkParams, SimNetwork
from autonomy.taskdb import TaskDB
from autonomy.tasks import Stage, Task
from autonomy.utility import RobotProfile
from missions.tools.benchmarks import esric_scenario
from missions.tools.fuzz import build_frame
from missions.tools.harness import Harness
from missions.tools.intruder import CATEGORIES, Intruder

TEAM = ["spot", "anymal", "husky", "mc"]
KEYS = {r: f"secret-{r}".encode() for r in TEAM}
RING = Keyring(KEYS)
#: The same HMAC keys plus every writer's Ed25519 key (each node uses its own private key).
CREATORS = derive_keys(0, TEAM)
SIGNED_RING = Keyring(KEYS, CREATORS)


def _node(ring: Keyring = RING) -> TaskNode:
    """Receiver 'husky' with the team keyring, holding one task of its own."""
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0))
    for r in TEAM:
        if r != "husky":
            net.add_node(r)
    node = TaskNode("husky", RobotProfile("husky", {"exploration": 1.0}), None,
                    net.add_node("husky"), keyring=ring, authorized=set(TEAM))
    node.create_task("exploration", (3.0, 4.0))
    return node


def _spot_tasks() -> list[Task]:
    db = TaskDB("spot")
    db.create_task("exploration", (1.0, 2.0))
    db.create_task("rock_candidate", (5.0, -1.0), {"rock": 7})
    return list(db.tasks)


def _reject_all(node: TaskNode, frames: list[bytes], caplog: pytest.LogCaptureFixture
                ) -> Counter[str]:
    """Feed frames one by one; assert each is rejected, logged and changes nothing."""
    h0 = node.db.snapshot_hash()
    before = node.decode_errors.copy()
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="autonomy.sync"):
        for f in frames:
            n = sum(node.decode_errors.values())
            node._receive(f, 1.0)
            assert sum(node.decode_errors.values()) == n + 1, f"accepted: {f[:40].hex()}"
    assert node.db.snapshot_hash() == h0
    assert sum("rejected frame" in r.getMessage() for r in caplog.records) == len(frames)
    return node.decode_errors - before


def _accepts(node: TaskNode, frame: bytes) -> None:
    n = sum(node.decode_errors.values())
    node._receive(frame, 1.0)
    assert sum(node.decode_errors.values()) == n


def test_good_signed_frame_is_accepted() -> None:
    node, tasks = _node(), _spot_tasks()
    _accepts(node, Codec("spot", RING).encode_delta(tasks))
    assert all(t.id in node.db for t in tasks)


def test_spoofed_sender_rejected(caplog: pytest.LogCaptureFixture) -> None:
    node, tasks = _node(), _spot_tasks()
    body = zlib.compress(b"[]")
    frames = [
        Codec("spot", Keyring({"spot": b"a guess"})).encode_delta(tasks),  # wrong key
        build_frame(int(MsgType.DELTA), body, "spot", 5, KEYS["anymal"]),  # anymal's key
        Codec("spot").encode_delta(tasks),  # no signature at all (CRC frame)
        Codec("spot", Keyring({"spot": b""})).encode_bids(1.0, {"spot:1": 1e9}),
    ]
    assert _reject_all(node, frames, caplog) == Counter(signature=4)
    _accepts(node, Codec("spot", RING).encode_delta(tasks))


def test_bit_flip_anywhere_rejected_and_does_not_burn_the_counter(
        caplog: pytest.LogCaptureFixture) -> None:
    node, tasks = _node(), _spot_tasks()
    good = Codec("spot", RING).encode_delta(tasks)
    flipped = []
    for i in range(len(good)):
        for bit in range(8):
            f = bytearray(good)
            f[i] ^= 1 << bit
            flipped.append(bytes(f))
    reasons = _reject_all(node, flipped, caplog)
    assert set(reasons) <= {"magic", "version", "truncated", "oversized", "signature",
                            "unknown_sender", "body"}  # body: sender id no longer utf-8
    assert reasons["signature"] > 0.8 * len(flipped)  # counter, sender, body and MAC bytes
    # None of the forged copies consumed the counter: the genuine frame still gets in.
    _accepts(node, good)
    assert all(t.id in node.db for t in tasks)


def test_replays_rejected_exact_and_beyond_the_window(caplog: pytest.LogCaptureFixture
                                                      ) -> None:
    node, tasks = _node(), _spot_tasks()
    spot = Codec("spot", RING)
    first = spot.encode_delta(tasks)
    bids = [spot.encode_bids(float(i), {}) for i in range(300)]
    _accepts(node, first)
    h = node.db.snapshot_hash()
    for f in bids[1:]:
        _accepts(node, f)
    assert node.db.snapshot_hash() == h
    # bids[0] was never delivered, but its counter is 299 behind the newest (window 256).
    reasons = _reject_all(node, [first, bids[-1], bids[0], bids[-2]], caplog)
    assert reasons == Counter(replay=4)
    assert node.bids["spot"][0] == 299.0  # the stale bids did not overwrite the fresh ones


def test_own_frames_echoed_back_are_counted(caplog: pytest.LogCaptureFixture) -> None:
    node = _node()
    own = node.codec.encode_delta(list(node.db.tasks))
    assert _reject_all(node, [own, own], caplog) == Counter(own_sender=1, replay=1)


def _signed(mtype: int, body: bytes, counter: int = 1, sender: str = "spot") -> bytes:
    return build_frame(mtype, body, sender, counter, KEYS[sender])


def _row(**kw: object) -> list:
    r: dict[str, object] = dict(tid="spot:9", kind="exploration", x=1.0, y=2.0,
                                creator="spot", params={}, dur=2.0, stage=0, epoch=0,
                                owner="", util=0.0, lease=0.0, ver=1)
    r.update(kw)
    return list(r.values())


def _js(obj: object) -> bytes:
    import json

    return zlib.compress(json.dumps(obj).encode("utf-8", "surrogatepass"))


D, S, B, G, A = (int(m) for m in (MsgType.DELTA, MsgType.SUMMARY, MsgType.BIDS,
                                  MsgType.DIGEST, MsgType.APP))
DEEP: dict = {}
for _ in range(40):
    DEEP = {"d": DEEP}
MALFORMED = {
    "not zlib": (D, b"\x00\x01garbage"),
    "zlib not json": (D, zlib.compress(b"{nope")),
    "deeply nested json": (D, zlib.compress(b"[" * 100_000)),
    "delta not a list": (D, _js({"a": 1})),
    "row not a list": (D, _js([{"id": "spot:9"}])),
    "row too short": (D, _js([_row()[:12]])),
    "unknown kind": (D, _js([_row(kind="teleport")])),
    "nan x": (D, _js([_row(x=math.nan)])),
    "inf y": (D, _js([_row(y=math.inf)])),
    "nan utility": (D, _js([_row(util=math.nan, owner="spot")])),
    "nan lease": (D, _js([_row(lease=math.nan)])),
    "negative duration": (D, _js([_row(dur=-5.0)])),
    "huge epoch": (D, _js([_row(epoch=2**70)])),
    "float epoch": (D, _js([_row(epoch=1.5)])),
    "negative version": (D, _js([_row(ver=-1)])),
    "huge version": (D, _js([_row(ver=2**64)])),
    "bad stage": (D, _js([_row(stage=7)])),
    "bool stage": (D, _js([_row(stage=True)])),
    "string x": (D, _js([_row(x="1.0")])),
    "lone surrogate id": (D, _js([_row(tid="spot:\ud800")])),
    "lone surrogate owner": (D, _js([_row(owner="\udfff")])),
    "params not a dict": (D, _js([_row(params=[1, 2])])),
    "params too deep": (D, _js([_row(params=DEEP)])),
    "row too long": (D, _js([_row() + ["A" * 88, 1]])),
    "signature not a string": (D, _js([_row() + [64]])),
    "signature not base64": (D, _js([_row() + ["*" * 88]])),
    "signature too short": (D, _js([_row() + [base64.b64encode(bytes(63)).decode()]])),
    "signature too long": (D, _js([_row() + [base64.b64encode(bytes(65)).decode()]])),
    "signature lone surrogate": (D, _js([_row() + ["\ud800" * 88]])),
    "summary wrong shape": (S, _js({"0": [1, 2]})),
    "summary bucket out of range": (S, _js([[64], []])),
    "summary inf bucket": (S, _js([[math.inf], []])),
    "summary items a dict": (S, _js([[1], {"spot:1": 5}])),
    "summary hash not int": (S, _js([[1], [["spot:1", "x"]]])),
    "bids nan stamp": (B, _js([math.nan, []])),
    "bids inf stamp": (B, _js([math.inf, []])),
    "bids nan utility": (B, _js([1.0, [["spot:1", math.nan]]])),
    "bids string": (B, _js("12")),
    "digest wrong size": (G, b"\x00" * 17),
    "app empty": (A, b""),
    "app channel overruns": (A, b"\x09ab"),
    "app channel not utf-8": (A, b"\x02\xff\xfe"),
}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_malformed_bodies_signed_correctly_are_rejected(
        name: str, caplog: pytest.LogCaptureFixture) -> None:
    node = _node()
    mtype, body = MALFORMED[name]
    assert _reject_all(node, [_signed(mtype, body)], caplog) == Counter(body=1)
    _accepts(node, _signed(D, _js([_row()]), counter=2))  # the same shape, well formed
    assert "spot:9" in node.db


def test_truncated_every_length(caplog: pytest.LogCaptureFixture) -> None:
    node = _node()
    good = Codec("spot", RING).encode_delta(_spot_tasks())
    assert _reject_all(node, [good[:k] for k in range(len(good))], caplog) == Counter(
        truncated=len(good))
    _accepts(node, good)


def test_oversized_length_field_and_zip_bomb(caplog: pytest.LogCaptureFixture) -> None:
    node = _node()
    liar = build_frame(D, b"x" * 10, "spot", 1, KEYS["spot"], blen=MAX_BODY + 1)
    bomb = _signed(D, zlib.compress(b"[" + b" " * MAX_INFLATED + b"]", 9), counter=2)
    assert len(bomb) < 100_000  # small on the wire, 16 MiB inflated: refused while inflating
    assert _reject_all(node, [liar, bomb], caplog) == Counter(oversized=2)


def test_unknown_type_and_wrong_version(caplog: pytest.LogCaptureFixture) -> None:
    node = _node()
    frames = [_signed(9, _js([]), counter=1), _signed(0, b"", counter=2),
              build_frame(D, _js([]), "spot", 3, KEYS["spot"], version=WIRE_VERSION + 1),
              build_frame(D, _js([]), "spot", 4, KEYS["spot"], version=0)]
    assert _reject_all(node, frames, caplog) == Counter(type=2, version=2)


def test_sender_without_a_key_is_an_unknown_sender(caplog: pytest.LogCaptureFixture) -> None:
    node = _node()
    evil_tasks = [TaskDB("evil").create_task("exploration", (0.0, 0.0))]
    frames = [Codec("evil").encode_delta(evil_tasks),  # CRC frame
              Codec("evil", Keyring({"evil": b"own key"})).encode_delta(evil_tasks),
              Codec("zed", Keyring({"zed": b"k"})).encode_bids(0.0, {})]
    assert _reject_all(node, frames, caplog) == Counter(unknown_sender=3)


def test_signed_robot_cannot_create_unauthorized_or_misnamed_tasks() -> None:
    node = _node()
    h = node.db.snapshot_hash()
    spot = Codec("spot", RING)
    unauthorized = Task("zed:1", "exploration", 0.0, 0.0, "zed", version=1)
    misnamed = Task("anymal:7", "exploration", 0.0, 0.0, "spot", version=1)
    _accepts(node, spot.encode_delta([unauthorized, misnamed]))  # a valid frame …
    assert node.db.snapshot_hash() == h and node.db.rejected == 2  # … whose tasks are not
    # Merged states of others' tasks are fine: spot relays anymal's genuine task.
    genuine = TaskDB("anymal").create_task("exploration", (2.0, 2.0))
    _accepts(node, spot.encode_delta([genuine]))
    assert genuine.id in node.db


def test_signed_robot_cannot_forge_a_task_in_another_writers_name(
        caplog: pytest.LogCaptureFixture) -> None:
    """Spot holds every HMAC key of the team (it could even frame as anymal) and its own
    Ed25519 key, but not anymal's: no task 'created' by anymal gets into husky's replica
    unless anymal signed it; relaying anymal's genuine tasks still works."""
    node = _node(SIGNED_RING)
    h = node.db.snapshot_hash()
    spot_keys = CREATORS.for_node("spot")
    anymal_db = TaskDB("anymal", keys=CREATORS.for_node("anymal"))
    genuine = anymal_db.create_task("exploration", (2.0, 2.0))
    real_sig = anymal_db.signature(genuine.id)
    assert real_sig is not None
    forged = Task("anymal:99", "exploration", 0.0, 0.0, "anymal", version=1)
    moved = genuine.copy()
    moved.x = 40.0  # anymal's real task, moved by spot: the old signature no longer fits
    as_spot = Task("anymal:98", "exploration", 0.0, 0.0, "anymal", version=1)
    spot_sig = spot_keys._private["spot"].sign(task_bytes(as_spot))
    with pytest.raises(KeyError):
        spot_keys.sign_task(forged)  # spot cannot sign in anymal's name
    spot = Codec("spot", SIGNED_RING)
    frames = [
        spot.encode_delta([forged]),  # no signature
        spot.encode_delta([forged], {forged.id: real_sig}),  # another task's signature
        spot.encode_delta([forged], {forged.id: bytes(64)}),
        spot.encode_delta([as_spot], {as_spot.id: spot_sig}),  # signed with spot's own key
        spot.encode_delta([moved], {moved.id: real_sig}),  # a genuine task, tampered
        Codec("anymal", SIGNED_RING).encode_delta([forged]),  # framed as anymal, by spot
    ]
    caplog.set_level(logging.INFO, logger="autonomy.sync")
    for f in frames:
        node._receive(f, 1.0)
    assert node.db.snapshot_hash() == h
    assert node.decode_errors == Counter(forged_creator=6)
    assert node.db.forged == node.db.rejected == 6
    assert sum("forged_creator" in r.getMessage() for r in caplog.records) == 6
    # The genuine task, relayed by spot with anymal's signature, is accepted and kept
    # (with its signature, so husky can relay it in turn).
    _accepts(node, spot.encode_delta([genuine], {genuine.id: real_sig}))
    assert genuine.id in node.db and node.db.signature(genuine.id) == real_sig
    assert node.db.get(genuine.id).x == 2.0


def test_state_changes_stay_frame_authenticated_under_creation_signatures() -> None:
    """What creation signatures do not cover: a held task's state merges on the frame's
    MAC alone (claims and completions are relayed by anti-entropy too)."""
    node = _node(SIGNED_RING)
    mine = next(iter(node.db.tasks))
    assert node.db.signature(mine.id) is not None  # husky signed its own creation
    done = mine.copy()
    done.stage, done.owner, done.version = Stage.DONE, "spot", 50
    _accepts(node, Codec("spot", SIGNED_RING).encode_delta([done]))
    assert node.db.get(mine.id).stage == Stage.DONE and node.decode_errors == Counter()


def test_unsigned_ring_accepts_unsigned_creations_as_before() -> None:
    node = _node()  # HMAC keyring without creation keys: today's behaviour
    forged = Task("anymal:99", "exploration", 0.0, 0.0, "anymal", version=1)
    _accepts(node, Codec("spot", RING).encode_delta([forged]))
    assert forged.id in node.db


# ---------------------------------------------------------------------- intruder
def _mission(intruder_rate: float) -> tuple[Harness, Intruder | None]:
    cfg = esric_scenario(1, "paper")  # lossless links: every intruder frame arrives
    cfg.signed = True
    h = Harness(cfg)
    intr = None
    if intruder_rate > 0:
        intr = Intruder("evil", h.net.add_node("evil"), np.random.default_rng(7),
                        rate_hz=intruder_rate)
    while h.now < cfg.max_time_s and not h.mission_done():
        h.step()
        if intr is not None:
            intr.tick(h.now)
    for _ in range(10):  # the intruder stops; deliver what is still in flight
        h.step()
    return h, intr


def test_intruder_changes_nothing_and_every_frame_is_rejected(
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.ERROR, logger="autonomy.sync")  # thousands of warnings
    base, _ = _mission(0.0)
    h, intr = _mission(5.0)
    assert intr is not None and h.mission_done()
    # Same decisions, same replicas as without the intruder (the links are deterministic).
    assert h.result().completed_at == base.result().completed_at
    assert h.hashes() == base.hashes() and len(set(h.hashes().values())) == 1
    base_ids = {t.id for t in next(iter(base.bots.values())).node.db.tasks}
    authorized = set(h.bots) | {"mc"}
    for b in h.bots.values():
        db = b.node.db
        assert {t.id for t in db.tasks} == base_ids
        assert all(t.creator in authorized and "evil" not in t.params for t in db.tasks)
        assert all(t.owner != "evil" for t in db.tasks)
        assert "evil" not in b.node.bids
        assert sum(base.bots[b.spec.robot_id].node.decode_errors.values()) == 0
    # Every transmission of the intruder reached a robot and was rejected there, counted.
    assert set(intr.sent) == set(CATEGORIES) | {"replay_old"}
    for r, b in h.bots.items():
        link = h.net.link_stats("evil", r)
        assert link.sent == link.delivered == intr.sent_to[r] > 1000
        assert sum(b.node.decode_errors.values()) == intr.sent_to[r]
        assert {"signature", "unknown_sender", "replay", "own_sender", "truncated",
                "oversized"} <= set(b.node.decode_errors)
    assert sum(intr.sent.values()) == sum(intr.sent_to.values())


# ---------------------------------------------------------------------- scenario keys
def test_scenario_keys_from_dir_seed_or_none(tmp_path, capsys: pytest.CaptureFixture) -> None:
    from missions import build
    from missions.cli import main
    from missions.scenario import ScenarioError, load_scenario

    ids = TEAM
    plain = build.keyring(load_scenario("esric"), ids)
    assert plain is not None and plain.frames and plain.creators is None  # as before
    scn = load_scenario("esric", ["security.sign_creations=true"])
    derived = build.keyring(scn, ids)
    assert derived is not None and derived.frames and derived.creators is not None
    assert derived.creators.public_raw("mc") == derive_keys(scn.seed, ["mc"]).public_raw("mc")
    no_macs = build.keyring(load_scenario("esric", ["security.keyring={}",
                                                    "security.sign_creations=true"]), ids)
    assert no_macs is not None and not no_macs.frames and Codec("a", no_macs).keyring is None
    assert main(["keygen", "--out", str(tmp_path / "k"), "--team", ",".join(ids)]) == 0
    loaded = build.keyring(load_scenario("esric", [f"security.keys_dir={tmp_path / 'k'}"]),
                           ids)
    assert loaded is not None and loaded.creators is not None
    assert loaded.creators.writers == sorted(ids) and all(map(loaded.creators.can_sign, ids))
    (tmp_path / "k" / "anymal.key").rename(tmp_path / "anymal.key")  # not on spot's disk
    one = build.keyring(load_scenario("esric", [f"security.keys_dir={tmp_path / 'k'}"]), ids,
                        own="spot")
    assert one is not None and one.creators is not None and one.creators.can_sign("spot")
    assert not one.creators.can_sign("anymal") and one.creators.writers == sorted(ids)
    (tmp_path / "anymal.key").rename(tmp_path / "k" / "anymal.key")
    assert main(["keygen", "--out", str(tmp_path / "k")]) == 2  # exists: no overwrite
    assert "spot.key: exists" in capsys.readouterr().err
    (tmp_path / "k" / "husky.key").write_bytes(b"not a key")
    with pytest.raises(ScenarioError, match=r"security\.keys_dir: .*husky\.key: corrupt"):
        build.keyring(load_scenario("esric", [f"security.keys_dir={tmp_path / 'k'}"]), ids)
    (tmp_path / "k" / "husky.key").unlink()
    with pytest.raises(ScenarioError, match=r"husky\.key: key file not found"):
        build.keyring(load_scenario("esric", [f"security.keys_dir={tmp_path / 'k'}"]), ids)


@pytest.mark.slow
def test_esric_with_signed_creations_rejects_nothing(tmp_path) -> None:
    """ESRIC, 60 s, creations signed with seed-derived keys: every replica's tasks carry
    their creator's valid signature, and no genuine creation was rejected."""
    from missions.runner import Mission, RunOptions
    from missions.scenario import load_scenario

    scn = load_scenario("esric", ["security.sign_creations=true", "seed=1"])
    m = Mission(scn, RunOptions(duration_s=60.0, record=False, out_dir=tmp_path))
    s = m.run()
    keys = derive_keys(1, TEAM)
    assert sum(s["tasks"]["created"].values()) > 20
    assert m.mc.decode_errors["forged_creator"] == m.mc.db.forged == 0
    assert all(led.rejected.get("forged_creator", 0) == 0 for led in m.ledgers.values())
    assert len(m.mc.db) > 20
    assert all(keys.verify_task(t, m.mc.db.signature(t.id)) for t in m.mc.db.tasks)
