"""Each link fault kind in a short run of the simulated network, with its effect asserted.

Three robots and mission control send a small stamped frame to each other every 0.1 s
while the fault injector runs one fault; the deliveries say what the fault did, and that
the network is back to normal after it ends.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from autonomy.network import MC, LinkParams, SimNetwork
from missions.scenario import FaultSpec
from sim.faults import FaultInjector

NODES = ("a", "b", "c", MC)
AT, DUR, END = 5.0, 10.0, 25.0
LATENCY = 0.05


def _run(fault: FaultSpec, seed: int = 0, pad: int = 0
         ) -> tuple[list[tuple[float, float, str, str]], SimNetwork]:
    """Deliveries (t_sent, t_received, src, dst) of a 25 s run with ``fault``; frames carry
    ``pad`` bytes beyond their 8-byte stamp."""
    net = SimNetwork(np.random.default_rng(seed), LinkParams(latency_s=LATENCY),
                     LinkParams(latency_s=LATENCY))
    tr = {n: net.add_node(n) for n in NODES}
    log: list[str] = []
    inj = FaultInjector([fault], net, np.random.default_rng(seed + 1), {"log": log.append})
    out = []
    for k in range(int(END / 0.1)):
        t = round(k * 0.1, 6)
        inj.tick(t)
        for src in NODES:
            for dst in NODES:
                if src != dst:
                    tr[src].send(dst, struct.pack("<d", t) + bytes(pad))
        net.advance(t)
        for dst in NODES:
            for src, data in tr[dst].receive():
                out.append((struct.unpack_from("<d", data)[0], t, src, dst))
    assert any(text.startswith("fault ends") for text in log)
    return out, net


def _sent_in(rows, lo: float, hi: float, pair=None):
    return [r for r in rows if lo <= r[0] < hi and (pair is None or (r[2], r[3]) == pair)]


def test_partition_cuts_between_groups_only_and_heals() -> None:
    rows, _ = _run(FaultSpec(kind="partition", at_s=AT, duration_s=DUR, groups=[["a"], ["b", "c"]]))
    during = _sent_in(rows, AT + 0.2, AT + DUR - 0.2)
    assert not [r for r in during if {r[2], r[3]} == {"a", "b"} or {r[2], r[3]} == {"a", "c"}]
    assert _sent_in(during, 0, END, ("b", "c")) and _sent_in(during, 0, END, ("c", "b"))
    # Mission control is not a robot group member: its links stay up.
    assert _sent_in(during, 0, END, ("a", MC)) and _sent_in(during, 0, END, (MC, "b"))
    assert _sent_in(rows, AT + DUR + 0.5, END, ("a", "b"))


def test_isolated_robot_neither_sends_nor_receives() -> None:
    rows, _ = _run(FaultSpec(kind="isolate", at_s=AT, duration_s=DUR, robot="b"))
    during = _sent_in(rows, AT + 0.2, AT + DUR - 0.2)
    assert not [r for r in during if "b" in (r[2], r[3])]
    assert _sent_in(during, 0, END, ("a", "c"))
    assert _sent_in(rows, AT + DUR + 0.5, END, ("b", "a"))


def test_extra_delay_adds_its_latency_while_it_lasts() -> None:
    rows, _ = _run(FaultSpec(kind="extra_delay", at_s=AT, duration_s=DUR, severity=0.5))
    lag = lambda rs: np.array([r[1] - r[0] for r in rs])  # noqa: E731
    before = lag(_sent_in(rows, 1.0, AT - 0.5))
    during = lag(_sent_in(rows, AT + 0.5, AT + DUR - 0.5))
    after = lag(_sent_in(rows, AT + DUR + 0.5, END - 0.5))
    assert before.max() <= LATENCY + 0.1 + 1e-9
    # 10 s per unit severity; a frame is stamped at the network's last tick (0.1 s).
    assert during.min() >= LATENCY + 10.0 * 0.5 - 0.1 - 1e-9
    assert after.max() <= LATENCY + 0.1 + 1e-9


def test_bandwidth_collapse_throttles_then_restores() -> None:
    # 250 kB/s collapses to 250 kB/s × 0.1 × 0.05 = 1.25 kB/s; 508-byte frames at 10 Hz per
    # link need 5 kB/s, so during the collapse a link delivers at most ~2.5 frames a second
    # and the rest queue; afterwards the backlog drains at full rate.
    fault = FaultSpec(kind="bandwidth_collapse", at_s=AT, duration_s=DUR, severity=0.9)
    rows, net = _run(fault, pad=500)
    recv = lambda lo, hi: [r for r in rows if lo <= r[1] < hi and (r[2], r[3]) == ("a", "b")]  # noqa: E731
    assert len(recv(1.0, AT)) >= 0.95 * (AT - 1.0) * 10
    during = recv(AT + 1.0, AT + DUR)
    assert len(during) <= 1250 / 508 * (DUR - 1.0) + 2
    assert max(r[1] - r[0] for r in during) > 2.0  # queued behind the narrow link
    late = recv(AT + DUR + 2.0, END)
    assert max(r[1] - r[0] for r in late) <= LATENCY + 0.1 + 1e-9
    assert net.params("a", "b").bandwidth_Bps == pytest.approx(250_000.0)


def test_duplication_storm_delivers_copies() -> None:
    rows, net = _run(FaultSpec(kind="duplication", at_s=AT, duration_s=DUR, severity=0.5))
    def dups(lo, hi):
        rs = _sent_in(rows, lo, hi)
        keys = [(r[0], r[2], r[3]) for r in rs]
        return len(keys) - len(set(keys)), len(set(keys))
    extra, unique = dups(AT + 0.5, AT + DUR - 0.5)
    assert 0.4 * unique < extra < 0.6 * unique
    assert dups(1.0, AT - 0.5)[0] == 0 and dups(AT + DUR + 0.5, END)[0] == 0
    assert net.stats()["duplicated"] == extra + dups(AT - 0.5, AT + 0.5)[0] + dups(
        AT + DUR - 0.5, AT + DUR + 0.5)[0]


def test_blackout_storm_cuts_every_link_in_bursts() -> None:
    rows, _ = _run(FaultSpec(kind="blackout_storm", at_s=AT, duration_s=DUR))
    sent_times = np.round(np.arange(AT, AT + DUR, 0.1), 6)
    got = {round(r[0], 6) for r in _sent_in(rows, AT, AT + DUR, ("a", "b"))}
    cut = [t for t in sent_times if t not in got]
    # The storm starts with a 2–10 s blackout, and every link is cut at once.
    assert 2.0 <= len(cut) * 0.1 <= DUR + 1e-9
    assert min(cut) <= AT + 0.1 + 1e-9  # frames are stamped at the network's last tick
    mc_got = {round(r[0], 6) for r in _sent_in(rows, AT, AT + DUR, (MC, "c"))}
    assert mc_got == got
    assert len(_sent_in(rows, AT + DUR + 0.5, END, ("a", "b"))) >= 90
