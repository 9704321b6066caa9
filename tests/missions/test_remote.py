"""One process per robot (missions/remote.py): the port's protocol, lock-step equality with
in-process runs, missed ticks, the zenoh transport, crash and rejoin."""

from __future__ import annotations

import importlib.util
import queue
import sys
import threading

import pytest

from autonomy.agent import RobotAgent
from autonomy.codec import Keyring
from autonomy.messages import AgentReport, Command, Event, Observation, ReportRequest, to_wire
from autonomy.network import SimNetwork
from missions.remote import (
    AgentServer,
    BufferTransport,
    RemoteAgent,
    merge_reports,
    read_counters,
    restore_counters,
)
from missions.runner import Mission, RunOptions
from missions.scenario import load_scenario

HAVE_ZENOH = importlib.util.find_spec("zenoh") is not None
needs_zenoh = pytest.mark.skipif(not HAVE_ZENOH, reason="eclipse-zenoh not installed")


class ThreadServer:
    """An agent server in a thread of this process: requests and replies through queues."""

    def __init__(self, server: AgentServer) -> None:
        self.server = server
        self.requests: queue.Queue = queue.Queue()
        self.replies: queue.Queue = queue.Queue()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while (data := self.requests.get()) is not None:
            self.replies.put(self.server.handle(data))

    def link(self, data: bytes, timeout: float) -> bytes | None:
        self.requests.put(data)
        try:
            return self.replies.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        self.requests.put(None)
        self.thread.join(5.0)


def _threaded(mission: Mission, servers: list):
    """A Mission agent factory: each robot's RobotAgent behind a RemoteAgent and a thread."""
    def make(name, acfg, tr):
        buf = BufferTransport(name)
        agent = RobotAgent(acfg, buf, mission.keyring, set(mission.keys_ids), None)
        srv = ThreadServer(AgentServer(name, agent, buf, mission.keyring))
        servers.append(srv)
        return RemoteAgent(name, tr, srv.link, mission.keyring, explorer=acfg.explorer)
    return make


def _record(mission: Mission, log: list) -> None:
    """Log every Command and AgentReport the mission gets, in order (as wire bytes)."""
    for r in mission.robots:
        agent = r.agent
        decide, report = agent.decide, agent.report

        def dec(obs, decide=decide, name=r.name):
            cmd = decide(obs)
            log.append((name, "cmd", to_wire(cmd)))
            return cmd

        def rep(req=None, report=report, name=r.name):
            out = report(req)
            log.append((name, "rep", to_wire(out)))
            return out

        agent.decide, agent.report = dec, rep


def _strip(summary: dict) -> dict:
    return {k: v for k, v in summary.items()
            if k not in ("wall_s", "real_time_factor", "timing", "transport")}


def test_proxy_gives_the_same_commands_and_reports_as_a_local_agent(monkeypatch):
    scn = load_scenario("esric", ["seed=1"])
    opts = RunOptions(duration_s=12.0, record=False)
    local_log: list = []
    local = Mission(scn, opts)
    _record(local, local_log)
    s_local = local.run()

    servers: list = []
    monkeypatch.setattr(Mission, "_agent_factory",
                        lambda self: (setattr(self, "fleet", None), _threaded(self, servers))[1])
    remote_log: list = []
    remote = Mission(scn, opts)
    assert all(isinstance(r.agent, RemoteAgent) for r in remote.robots)
    _record(remote, remote_log)
    try:
        s_remote = remote.run()
    finally:
        for srv in servers:
            srv.close()
    assert len(remote_log) == len(local_log) > 100
    for i, (a, b) in enumerate(zip(local_log, remote_log, strict=True)):
        assert a == b, f"call {i} ({a[0]} {a[1]}) differs"
    assert _strip(s_remote) == _strip(s_local)
    assert sum(r.agent.missed_ticks for r in remote.robots) == 0


class _Stub:
    """Stands in for a RobotAgent: sends one frame per decide, creates a report each time."""

    def __init__(self, tr: BufferTransport) -> None:
        self.tr = tr
        self.received: list = []
        self.n = 0

        self.nvm = {"codec": 7, "task": 3}

    def counters(self) -> dict[str, int]:
        return dict(self.nvm)

    def restore_counters(self, nvm, codec_margin=0, task_margin=0) -> None:
        self.nvm = {"codec": nvm["codec"] + codec_margin, "task": nvm["task"] + task_margin}

    def decide(self, obs: Observation) -> Command:
        self.received += self.tr.receive()
        self.n += 1
        self.tr.send("b", b"frame%d" % self.n, 2)
        return Command(vx=0.5)

    def report(self, req):
        return AgentReport(robot="a", time=0.0, alive=True,
                           events=(Event(float(self.n), "a", "log", f"r{self.n}"),))


def test_buffer_transport_reproduces_send_receive_peers_and_the_frames_reach_the_network():
    import numpy as np

    net = SimNetwork(np.random.default_rng(0))
    tr_a, tr_b = net.add_node("a"), net.add_node("b")
    net.add_node("mc")
    buf = BufferTransport("a")
    stub = _Stub(buf)
    srv = AgentServer("a", stub, buf, None)
    proxy = RemoteAgent("a", tr_a, lambda d, t: srv.handle(d), None)
    tr_b.send("a", b"hello", 1)
    net.advance(1.0)
    cmd = proxy.decide(Observation(1.0, 0.0, 0.0, 0.0))
    assert cmd == Command(vx=0.5)
    assert stub.received == [("b", b"hello")]
    assert buf.peers() == tr_a.peers() == ["b", "mc"]
    net.advance(2.0)
    assert tr_b.receive() == [("a", b"frame1")]
    assert net.link_stats("a", "b").bytes_sent == len(b"frame1")
    assert proxy.nvm == {"codec": 7, "task": 3}


def test_a_missed_tick_is_a_zero_command_and_its_frames_and_news_come_with_the_next_reply():
    import numpy as np

    net = SimNetwork(np.random.default_rng(0))
    tr_a, tr_b = net.add_node("a"), net.add_node("b")
    buf = BufferTransport("a")
    stub = _Stub(buf)
    srv = AgentServer("a", stub, buf, None)
    drop = {"next": False}

    def link(data, timeout):
        out = srv.handle(data)
        if drop["next"]:
            drop["next"] = False
            return None  # the answer came too late
        return out

    proxy = RemoteAgent("a", tr_a, link, None)
    drop["next"] = True
    assert proxy.decide(Observation(1.0, 0.0, 0.0, 0.0)) == Command()
    assert proxy.missed_ticks == 1
    drop["next"] = True
    rep = proxy.report(ReportRequest())
    assert rep.events == ()  # a silent report
    assert proxy.decide(Observation(1.25, 0.0, 0.0, 0.0)) == Command(vx=0.5)
    net.advance(5.0)
    assert [d for _, d in tr_b.receive()] == [b"frame1", b"frame2"]
    rep = proxy.report(ReportRequest())
    assert [e.text for e in rep.events] == ["r1", "r2"]  # the lost report's news, then this one's
    assert proxy.missed_ticks == 1 and proxy.missed_calls == 2


def test_merge_reports_keeps_the_news_of_both():
    a = AgentReport(robot="x", time=1.0, alive=True, created=("t1",), events=(Event(1.0, "x", "k", "a"),))
    b = AgentReport(robot="x", time=2.0, alive=True, created=("t2",), executing="t2")
    m = merge_reports(a, b)
    assert m.created == ("t1", "t2") and m.executing == "t2" and m.time == 2.0
    assert [e.text for e in m.events] == ["a"]


def test_counters_survive_a_crash_with_a_margin():
    scn = load_scenario("esric", ["seed=1", "duration_s=5"])
    m = Mission(scn, RunOptions(record=False))
    r = m.robots[0]
    acfg = m.configs[r.name]
    old = RobotAgent(acfg, BufferTransport(r.name), m.keyring, set(m.keys_ids))
    old.node.create_task("exploration", (10.0, 10.0))
    old.node.codec.encode_app("x", b"y")
    nvm = read_counters(old)
    new = RobotAgent(acfg, BufferTransport(r.name), m.keyring, set(m.keys_ids))
    restore_counters(new, nvm)
    assert read_counters(new)["codec"] > nvm["codec"]
    t = new.node.create_task("exploration", (12.0, 12.0))
    assert t.id not in {x.id for x in old.node.db.tasks}


def test_port_frames_are_signed_a_forged_request_is_refused():
    keys = Keyring({"a": b"k" * 32, "b": b"j" * 32})
    buf = BufferTransport("a")
    srv = AgentServer("a", _Stub(buf), buf, keys)
    from autonomy.codec import Codec

    forged = Codec("a.sim", Keyring({"a.sim": b"z" * 32})).encode_port(
        {"seq": 1, "op": "decide", "arg": Observation(0.0, 0.0, 0.0, 0.0)})
    reply = Codec("a.sim", Keyring({"a": b"k" * 32, "a.sim": b"k" * 32})).decode(srv.handle(forged))
    assert "error" in reply.payload and "signature" in reply.payload["error"]


def test_zenoh_missing_is_a_one_line_error(monkeypatch, capsys):
    from missions.cli import main

    monkeypatch.setitem(sys.modules, "zenoh", None)  # import zenoh raises ImportError
    assert main(["run", "esric", "--transport", "zenoh", "--duration", "1", "--no-record"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pip install" in err


@needs_zenoh
def test_oracle_is_refused_in_zenoh_mode(capsys):
    from missions.cli import main

    assert main(["run", "esric", "--transport", "zenoh", "--planner", "oracle",
                 "--duration", "1", "--no-record", "--quiet"]) == 2
    assert "centralized" in capsys.readouterr().err


def _no_process_left(mission: Mission) -> bool:
    return bool(mission.fleet.procs) and all(p.poll() is not None for p in mission.fleet.procs.values())


@needs_zenoh
@pytest.mark.slow
def test_zenoh_run_equals_in_process_and_leaves_no_process():
    scn = load_scenario("esric", ["seed=1"])
    s_local = Mission(scn, RunOptions(duration_s=30.0, record=False)).run()
    zm = Mission(scn, RunOptions(duration_s=30.0, record=False, transport="zenoh"))
    s_zenoh = zm.run()
    assert s_zenoh["transport"]["missed_ticks"] == 0
    assert s_zenoh["transport"]["calls"] > 500
    assert _strip(s_zenoh) == _strip(s_local)
    assert _no_process_left(zm)


@needs_zenoh
@pytest.mark.slow
def test_a_killed_agent_process_rejoins_and_refills_its_replica():
    """Spot's agent process killed at 100 s, restarted at 160 s: nothing lost, nothing
    double-owned, its replica equal to another robot's within 30 s of the restart."""
    scn = load_scenario("esric", ["seed=1"])
    m = Mission(scn, RunOptions(duration_s=195.0, record=False, transport="zenoh"))
    victim = "spot"
    seen: dict = {"killed": False, "back": False, "equal_s": None}

    def states(name):
        r = next(r for r in m.robots if r.name == name)
        return {t.id: (int(t.stage), t.epoch, t.version, t.owner)
                for t in m._pull(r, ReportRequest(tasks=True)).tasks}

    def job(t):
        if not seen["killed"] and t >= 100.0:
            seen["killed"] = True
            m.fleet.kill_agent(victim)
        elif not seen["back"] and t >= 160.0:
            seen["back"] = True
            m.fleet.start_agent(victim, wait=True)
        elif seen["back"] and seen["equal_s"] is None:
            mine = states(victim)
            if any(mine == states(r.name) for r in m.robots if r.name != victim):
                seen["equal_s"] = t - 160.0

    m.runner.every("crash_test", 0.5, job, phase=0.05)
    s = m.run()
    rel, tr = s["reliability"], s["transport"]
    assert [e["robot"] for e in tr["agents_lost"]] == [victim]
    assert [e["robot"] for e in tr["agents_rejoined"]] == [victim]
    assert tr["missed_ticks"] == 0  # a silent robot is not called: nothing waits on it
    assert rel["lost"] == 0 and rel["double_owned"] == 0
    assert s["tasks"]["lost"] == 0
    assert seen["equal_s"] is not None and seen["equal_s"] <= 30.0
    assert _no_process_left(m)


@needs_zenoh
def test_an_agent_of_another_scenario_is_refused_in_one_line():
    import subprocess
    import time

    m = Mission(load_scenario("esric", ["seed=1"]),
                RunOptions(duration_s=5.0, record=False, transport="zenoh"))
    cmd = m.fleet.command("spot")
    cmd[cmd.index("--scenario") + 1] = "esric"
    proc = subprocess.Popen([*cmd, "--seed", "2"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while proc.poll() is None and time.monotonic() < deadline:
            m.fleet.poll()
            time.sleep(0.05)
        err = proc.stderr.read()
        assert proc.returncode == 2, err
        assert "scenario differs" in err and err.count("\n") == 1
        assert not m.fleet.proxies["spot"].presence.joined
    finally:
        if proc.poll() is None:
            proc.kill()
        m.fleet.close()
