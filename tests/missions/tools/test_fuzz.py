"""Decoder fuzzing: no input makes the codec or a node raise anything but DecodeError."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.agent_sync import TaskNode
from autonomy.codec import Codec, DecodeError, Keyring
from autonomy.network import LinkParams, SimNetwork
from autonomy.tasks import kind_names
from autonomy.utility import RobotProfile
from missions.tools.fuzz import _CREATORS, _KEYS, _Gen, build_frame, fuzz_decoder

RING = Keyring(_KEYS)
SIGNED = Keyring(_KEYS, _CREATORS)


@pytest.fixture(autouse=True)
def _quiet(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.ERROR, logger="autonomy.sync")  # one warning per rejection


def test_fuzz_5000_inputs_no_crash() -> None:
    r = fuzz_decoder(5000, seed=1)
    assert r["crashes"] == 0, r["crash_examples"]
    assert r["inputs"] == 5000 and r["rejected"] + r["accepted"] == 5000
    assert set(r["mutators"]) >= {"bitflip", "truncate", "header", "row", "json_shape"}
    for name, t in r["targets"].items():
        assert t["rejected"] + t["accepted"] == 5000, name
    # The fuzzer reaches every layer: header checks, MAC, replay window, body parser …
    assert {"magic", "version", "truncated", "oversized", "signature", "replay", "type",
            "unknown_sender", "body"} <= set(r["reasons"])
    # … and gets well-formed frames through to the merge, not only rejections.
    assert r["targets"]["node"]["accepted"] > 100 and r["accepted"] > 0
    # The verifying node rejects forged creations and holds only verified tasks.
    signed = r["targets"]["node_signed"]
    assert signed["reasons"]["forged_creator"] > 50 and signed["accepted"] > 0
    assert r["signed_replica"]["tasks"] > 0 and r["signed_replica"]["unverified"] == 0
    assert "sig" in r["mutators"]


def test_fuzz_is_reproducible() -> None:
    a, b = fuzz_decoder(300, seed=5), fuzz_decoder(300, seed=5)
    assert a == b and a != fuzz_decoder(300, seed=6)


def test_fuzz_counts_crashes(monkeypatch: pytest.MonkeyPatch) -> None:
    """The harness is honest: a decoder that raises something else is reported."""
    real = Codec.decode

    def flaky(self: Codec, data: bytes) -> object:
        if len(data) % 7 == 0:
            raise KeyError("boom")
        return real(self, data)

    monkeypatch.setattr(Codec, "decode", flaky)
    r = fuzz_decoder(200, seed=2)
    assert r["crashes"] > 0 and "KeyError" in r["crash_examples"][0][2]


def _node(keyring: Keyring | None) -> TaskNode:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0))
    return TaskNode("b", RobotProfile("b", {k: 1.0 for k in kind_names()}), None,
                    net.add_node("b"), keyring=keyring)


def _feed_everywhere(data: bytes) -> None:
    for codec in (Codec("b"), Codec("b", RING)):
        try:
            codec.decode(data)
        except DecodeError:
            pass
    for node in (_node(None), _node(RING), _node(SIGNED)):
        node._receive(data, 1.0)  # must not raise at all


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes(data: bytes) -> None:
    _feed_everywhere(data)


_GEN = _Gen(np.random.default_rng(0))
_VALID = [_GEN.valid() for _ in range(40)]


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(_VALID),
       st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), max_size=6),
       st.integers(0, 10_000), st.binary(max_size=20))
def test_mutated_frames(frame: bytes, edits: list[tuple[int, int]], cut: int,
                        tail: bytes) -> None:
    f = bytearray(frame)
    for pos, val in edits:
        f[pos % len(f)] = val
    _feed_everywhere(bytes(f[: max(1, cut % (len(f) + 1))]) + tail)


@settings(max_examples=200, deadline=None)
@given(st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=4), kids,
                                                               max_size=4),
    max_leaves=20), st.sampled_from([1, 3, 4]), st.booleans())
def test_json_bodies_of_any_shape_behind_a_valid_signature(obj: object, mtype: int,
                                                           signed: bool) -> None:
    import json
    import zlib

    body = zlib.compress(json.dumps(obj).encode("utf-8", "surrogatepass"))
    _feed_everywhere(build_frame(mtype, body, "a", 1, _KEYS["a"] if signed else None))
