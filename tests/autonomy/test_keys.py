"""Per-robot Ed25519 creation keys: signing, verification, key files, the replica's check."""

from __future__ import annotations

import dataclasses
import os
import stat

import numpy as np
import pytest

from autonomy.agent_sync import RobotState, TaskNode
from autonomy.codec import Codec, Keyring
from autonomy.keys import (
    CreatorKeys,
    KeyFileError,
    derive_keys,
    load_key_dir,
    load_private_key,
    task_bytes,
    write_key_dir,
)
from autonomy.network import LinkParams, SimNetwork
from autonomy.taskdb import TaskDB
from autonomy.tasks import Task
from autonomy.utility import RobotProfile

TEAM = ["spot", "anymal", "husky", "mc"]
KEYS = derive_keys(7, TEAM)


def _signed_task(creator: str = "anymal") -> tuple[Task, bytes]:
    db = TaskDB(creator, keys=KEYS.for_node(creator))
    t = db.create_task("rock_candidate", (1.25, -3.5), {"rock": 4, "why": ["a", 1.5]}, 12.0)
    sig = db.signature(t.id)
    assert sig is not None and len(sig) == 64
    return t, sig


def test_canonical_bytes_are_deterministic_and_survive_the_wire() -> None:
    t, sig = _signed_task()
    msg = Codec("x").decode(Codec("anymal").encode_delta([t], {t.id: sig}))
    (r,) = msg.payload
    assert task_bytes(r) == task_bytes(t) and msg.signatures == {t.id: sig}
    assert KEYS.verify_task(r, msg.signatures[r.id])
    # Same key, same task → same signature (Ed25519 is deterministic): runs stay reproducible.
    assert _signed_task()[1] == sig
    # State changes are not signed: a claimed or completed copy still verifies.
    done = dataclasses.replace(t, stage=2, owner="husky", version=99)
    assert KEYS.verify_task(done, sig)


def test_unsigned_frames_are_byte_identical_to_the_old_layout() -> None:
    t, sig = _signed_task()
    assert Codec("a").encode_delta([t]) == Codec("a").encode_delta([t], {})
    assert Codec("a").encode_delta([t]) == Codec("a").encode_delta([t], {"other:1": sig})
    assert len(Codec("a").encode_delta([t], {t.id: sig})) > len(Codec("a").encode_delta([t]))


@pytest.mark.parametrize("field,value", [
    ("id", "anymal:2"), ("kind", "exploration"), ("x", 1.2500001), ("y", -3.0),
    ("params", {"rock": 5, "why": ["a", 1.5]}), ("params", {}), ("duration", 12.5),
    ("creator", "spot"),
])
def test_tampering_with_an_immutable_field_breaks_the_signature(field: str, value: object
                                                                 ) -> None:
    t, sig = _signed_task()
    assert not KEYS.verify_task(dataclasses.replace(t, **{field: value}), sig)


def test_wrong_key_missing_or_malformed_signature_rejected() -> None:
    t, sig = _signed_task()
    other = derive_keys(8, TEAM)  # another team's keys: same ids, different secrets
    assert not other.verify_task(t, sig)
    assert not KEYS.verify_task(t, other.sign_task(t))
    assert not KEYS.verify_task(t, KEYS.sign_task(dataclasses.replace(t, creator="spot")))
    for bad in (None, b"", sig[:63], sig + b"\0", bytes(64), "x" * 64):
        assert not KEYS.verify_task(t, bad)  # type: ignore[arg-type]
    stranger = Task("zed:1", "exploration", 0.0, 0.0, "zed")
    assert not KEYS.verify_task(stranger, sig)  # no public key for the creator


def test_for_node_holds_only_its_own_private_key() -> None:
    spot = KEYS.for_node("spot")
    assert spot.can_sign("spot") and not spot.can_sign("anymal")
    assert spot.writers == sorted(TEAM)
    with pytest.raises(KeyError):
        spot.sign_task(Task("anymal:1", "exploration", 0.0, 0.0, "anymal"))


def test_replica_rejects_unverifiable_creations_and_keeps_verified_signatures() -> None:
    t, sig = _signed_task()
    db = TaskDB("husky", keys=KEYS.for_node("husky"))
    db.merge_many([t], signatures={})
    db.merge_many([dataclasses.replace(t, x=99.0)], signatures={t.id: sig})
    assert len(db) == 0 and db.forged == 2 and db.rejected == 2
    db.merge_many([t], signatures={t.id: sig})
    assert t.id in db and db.signature(t.id) == sig and db.forged == 2
    # Later states of a held task merge without a signature (the fields were checked once).
    db.merge_many([dataclasses.replace(t, stage=2, owner="anymal", version=50)])
    assert db.get(t.id).stage == 2
    # Without keys nothing is checked (runs without creation signatures are unchanged).
    plain = TaskDB("husky")
    plain.merge_many([t])
    assert t.id in plain and plain.forged == 0 and plain.signature(t.id) is None


def test_keys_derive_deterministically_from_the_seed() -> None:
    a, b, c = derive_keys(7, ["spot"]), derive_keys(7, ["spot"]), derive_keys(8, ["spot"])
    assert a.public_raw("spot") == b.public_raw("spot") != c.public_raw("spot")
    assert derive_keys(7, ["anymal"]).public_raw("anymal") != a.public_raw("spot")


def test_key_dir_round_trip(tmp_path) -> None:
    seeded = write_key_dir(tmp_path / "s", TEAM, seed=7)
    assert len(seeded) == 8
    loaded = load_key_dir(tmp_path / "s", TEAM)
    for r in TEAM:  # keygen --seed writes the very keys sign_creations derives
        assert loaded.public_raw(r) == KEYS.public_raw(r) and loaded.can_sign(r)
    assert stat.S_IMODE(os.stat(tmp_path / "s" / "spot.key").st_mode) == 0o600
    t, sig = _signed_task()
    assert loaded.verify_task(t, sig)
    write_key_dir(tmp_path / "r", TEAM)  # os.urandom
    fresh = load_key_dir(tmp_path / "r", TEAM)
    assert fresh.public_raw("spot") != KEYS.public_raw("spot")
    assert write_key_dir(tmp_path / "r2", ["spot"]) and (
        load_key_dir(tmp_path / "r2", ["spot"]).public_raw("spot")
        != fresh.public_raw("spot"))
    # One robot's process: every public key, its own private key only.
    (tmp_path / "s" / "anymal.key").unlink()
    own = load_key_dir(tmp_path / "s", TEAM, private=["spot"])
    assert own.can_sign("spot") and not own.can_sign("anymal")
    # Raw 32-byte files load too.
    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "spot.key").write_bytes(bytes(range(32)))
    pub = CreatorKeys({}, {"spot": load_private_key(raw / "spot.key")}).public_raw("spot")
    assert pub is not None
    (raw / "spot.pub").write_bytes(pub)
    assert load_key_dir(raw, ["spot"]).public_raw("spot") == pub


def test_key_file_errors_name_the_file(tmp_path) -> None:
    write_key_dir(tmp_path, TEAM, seed=1)
    with pytest.raises(KeyFileError, match="exists"):
        write_key_dir(tmp_path, TEAM, seed=1)
    write_key_dir(tmp_path, TEAM, seed=1, force=True)
    with pytest.raises(KeyFileError, match="key directory not found"):
        load_key_dir(tmp_path / "nope", TEAM)
    (tmp_path / "mc.key").unlink()
    with pytest.raises(KeyFileError, match=r"mc\.key: key file not found"):
        load_key_dir(tmp_path, TEAM)
    write_key_dir(tmp_path, TEAM, seed=1, force=True)
    (tmp_path / "husky.pub").write_text("-----BEGIN PUBLIC KEY-----\ngarbage\n")
    with pytest.raises(KeyFileError, match=r"husky\.pub: corrupt") as e:
        load_key_dir(tmp_path, TEAM)
    assert "\n" not in str(e.value)
    write_key_dir(tmp_path, TEAM, seed=1, force=True)
    (tmp_path / "spot.key").write_bytes(b"short")
    with pytest.raises(KeyFileError, match=r"spot\.key: corrupt"):
        load_key_dir(tmp_path, TEAM)
    write_key_dir(tmp_path, TEAM, seed=1, force=True)
    (tmp_path / "spot.key").write_bytes((tmp_path / "anymal.key").read_bytes())
    with pytest.raises(KeyFileError, match=r"spot\.key: does not match"):
        load_key_dir(tmp_path, TEAM)
    for bad in (["a/b"], ["a:b"], [""], ["spot", "spot"], []):
        with pytest.raises(KeyFileError):
            write_key_dir(tmp_path / "x", bad)


def _pair(ring: Keyring) -> tuple[SimNetwork, TaskNode, TaskNode]:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0))
    prof = RobotProfile
    a = TaskNode("spot", prof("spot", {"exploration": 1.0}), None, net.add_node("spot"),
                 keyring=ring, authorized=set(TEAM))
    b = TaskNode("anymal", prof("anymal", {"exploration": 1.0}), None, net.add_node("anymal"),
                 keyring=ring, authorized=set(TEAM))
    return net, a, b


def _run(net: SimNetwork, nodes: list[TaskNode], t0: float, t1: float) -> None:
    t = t0
    while t < t1:
        for n in nodes:
            n.tick(t, RobotState(0.0, 0.0))
        net.advance(t)
        t += 0.5


@pytest.mark.parametrize("frames", [True, False])
def test_wiped_and_rebooted_robot_creations_still_verify(frames: bool) -> None:
    ring = Keyring({r: f"k-{r}".encode() for r in TEAM} if frames else {}, KEYS,
                   frames=frames)
    net, a, b = _pair(ring)
    old = [a.create_task("exploration", (float(i), 0.0)).id for i in range(3)]
    _run(net, [a, b], 0.0, 5.0)
    assert all(i in b.db for i in old)
    a.restart(wipe=True)
    assert len(a.db) == 0
    new = a.create_task("exploration", (9.0, 9.0)).id
    assert new not in old
    _run(net, [a, b], 5.0, 30.0)
    # Its new creation is signed with the same key and verifies; its old tasks came back
    # by sync with their signatures (relayed by the peer, verified again).
    assert new in b.db and all(i in a.db for i in old)
    assert a.db.snapshot_hash() == b.db.snapshot_hash()
    assert a.decode_errors["forged_creator"] == b.decode_errors["forged_creator"] == 0
    assert a.db.signature(old[0]) == b.db.signature(old[0]) is not None
