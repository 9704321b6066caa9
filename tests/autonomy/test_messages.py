"""The agent's port: every message survives its wire form and the codec's signed frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.agent_sync import TaskNode
from autonomy.codec import Codec, DecodeError, Keyring, MsgType
from autonomy.messages import (
    AgentReport,
    ArmPose,
    Command,
    Event,
    GroundSample,
    ImageRequest,
    ImageResult,
    InstrumentRequest,
    Observation,
    PlanStep,
    ReportRequest,
    RockComposition,
    WireError,
    from_wire,
    to_wire,
)
from autonomy.network import LinkParams, SimNetwork
from autonomy.tasks import Stage, Task
from autonomy.utility import RobotProfile


def _eq(a, b) -> bool:
    """Structural equality that treats arrays by value and NaN as equal to NaN."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, tuple | list):
        return type(a) is type(b) and len(a) == len(b) and all(_eq(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_eq(a[k], b[k]) for k in a)
    if hasattr(a, "__dataclass_fields__"):
        return type(a) is type(b) and all(_eq(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    return a == b


def _samples():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    task = Task("spot:3", "exploration", 1.5, -2.0, "spot", {"gain": 12}, 0.5, Stage.DONE, 2, "spot", 31.5, 40.0, 7)
    return [
        Observation(12.5, 1.0, 2.0, 0.3, 0.8, 0.9, 0.95, pts, np.array([1.0, 2.0, 0.6]), False,
                    {3: ImageResult(3, b"\x89PNG..."), 4: RockComposition(4, {"TiO2": 0.05}),
                     5: GroundSample(5, 0.031)}, np.zeros((0, 2))),
        Observation(0.0, 0.0, 0.0, 0.0),
        Command(0.5, 0.0, -0.2, ArmPose("grind", (1.0, 2.0)),
                [ImageRequest(1, (1.0, 2.0, 0.0)), InstrumentRequest(2, "xrf_ground", (1.0, 2.0, 0.0))], True),
        ReportRequest(tasks=True, task_ids=("a:1", "b:2"), maps=True),
        AgentReport("spot", 10.0, True, ("spot:1",), ((9.5, "spot:1", "exploration"),),
                    (("spot:1", 8.0, 9.5),), (Event(9.5, "spot", "done", "spot completed"),),
                    ((1.0, 2.0, 0.04),), (("mc:4", {"TiO2": 0.1}),), "spot:1",
                    (PlanStep("spot:1", 25.0, -math.inf, {"type": 30.0, "path": -5.0}),),
                    np.array([[0.0, 0.0], [1.0, 1.0]]), 1234, {"replay": 2}, True, (task,), (task,),
                    np.packbits(np.ones(20, bool)), (4, 5)),
    ]


@pytest.mark.parametrize("msg", _samples(), ids=lambda m: type(m).__name__)
def test_every_port_message_round_trips_its_wire_form(msg) -> None:
    back = from_wire(to_wire(msg))
    assert _eq(back, msg)


@pytest.mark.parametrize("msg", _samples(), ids=lambda m: type(m).__name__)
def test_the_codec_signs_and_checks_port_frames(msg) -> None:
    keys = Keyring({"sim": b"k" * 16, "spot": b"s" * 16})
    frame = Codec("sim", keys).encode_port(msg)
    got = Codec("spot", keys).decode(frame)
    assert got.type == MsgType.PORT and got.sender == "sim" and _eq(got.payload, msg)
    bad = bytearray(frame)
    bad[30] ^= 0x01
    with pytest.raises(DecodeError):
        Codec("spot", keys).decode(bytes(bad))


def test_a_report_carries_the_maps_bit_packed() -> None:
    mask = np.random.default_rng(1).random((7, 9)) < 0.5
    rep = AgentReport("r", 0.0, observed=np.packbits(mask.ravel()), observed_shape=(7, 9))
    np.testing.assert_array_equal(from_wire(to_wire(rep)).observed_mask(), mask)
    assert AgentReport("r", 0.0).observed_mask() is None


def test_types_outside_the_port_are_refused() -> None:
    class Foreign:
        pass

    with pytest.raises(WireError):
        to_wire(Foreign())
    with pytest.raises(WireError):
        from_wire(b"\x00\x00\x00\x10" + b'{"__t":"Popen"}' + b" ")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_garbage_never_decodes_to_anything_but_a_wire_error(data: bytes) -> None:
    try:
        from_wire(data)
    except WireError:
        pass


def test_a_task_node_counts_and_drops_a_port_frame() -> None:
    net = SimNetwork(np.random.default_rng(0), LinkParams(latency_s=0.0))
    a = TaskNode("a", RobotProfile("a", {}), None, net.add_node("a", (0.0, 0.0)))
    b = TaskNode("b", RobotProfile("b", {}), None, net.add_node("b", (1.0, 0.0)))
    a.transport.send("b", a.codec.encode_port(Command(1.0)), 0)
    net.advance(0.1)
    b.tick(0.1, __import__("autonomy.agent_sync", fromlist=["RobotState"]).RobotState(1.0, 0.0))
    assert b.decode_errors["port"] == 1 and len(b.db) == 0


def test_a_lost_reports_news_is_carried_by_the_next_one() -> None:
    import dataclasses

    fields = {f.name for f in dataclasses.fields(AgentReport)}
    assert set(AgentReport.NEWS) <= fields
    old = AgentReport("r", 1.0, created=("r:1",), events=(Event(1.0, "r", "x", "a"),),
                      closeups=("c1",))
    new = AgentReport("r", 2.0, created=("r:2",), closeups=("c2",), executing="r:2")
    both = new.after(old)
    assert both.created == ("r:1", "r:2") and both.closeups == ("c1", "c2")
    assert len(both.events) == 1 and both.time == 2.0 and both.executing == "r:2"
