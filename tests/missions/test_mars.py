"""The Mars analogue: parts named in the scenario, swapped while running, bad input refused."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from missions.runner import Mission, RunOptions
from missions.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _trace(overrides: list[str], duration: float) -> tuple[Mission, list[tuple[float, tuple]]]:
    """Run ``mars`` briefly; every robot's base pose (to the bit) each 0.5 s."""
    m = Mission(load_scenario("mars", overrides), RunOptions(duration_s=duration, record=False))
    trace: list[tuple[float, tuple]] = []

    def sample(t: float) -> None:
        d = m.scene.data
        trace.append((round(t, 6), tuple(d.xpos[r.base_body].tobytes() for r in m.scene.robots)))

    m.runner.every("metrics", 0.5, sample)
    m.run()
    return m, trace


def test_a_run_that_swaps_at_t_equals_the_run_that_does_not_until_t() -> None:
    swap = "mission.swaps=[{at_s: 6.0, part: path_cost, to: shortest}, {at_s: 6.0, part: targets, to: frontier}]"
    base = ["mission.path_cost=risk_aware", "mission.targets=novelty"]
    plain, a = _trace(base, 10.0)
    swapped, b = _trace([*base, swap], 10.0)
    t = 6.0 - 1e-6  # sim time is a float sum: the swap's tick reads 5.99999...
    before = [s for s in a if s[0] < t]
    assert len(before) >= 10
    assert before == [s for s in b if s[0] < t]
    assert [e for e in plain.events if e[0] < t] == [e for e in swapped.events if e[0] < t]
    # Both swaps happened, to every robot (one line each in the mission log, one per robot).
    swaps = [e for e in swapped.events if e[1] == "swap"]
    assert len(swaps) == 2 + 2 * len(swapped.robots)
    assert all(abs(e[0] - 6.0) < 0.01 for e in swaps)
    reps = {r.name: r.agent.parts for r in swapped.robots}
    assert all(p == {"path_cost": "shortest", "targets": "frontier"} for p in reps.values())
    assert all(p == {"path_cost": "risk_aware", "targets": "novelty"}
               for p in (r.agent.parts for r in plain.robots))


@pytest.mark.parametrize("part, start, to", [
    ("path_cost", "risk_aware", "shortest"), ("targets", "novelty", "frontier"), ("caution", "off", "on")])
def test_each_part_swapped_alone_leaves_the_run_as_it_was_until_the_swap(part: str, start: str, to: str) -> None:
    base = [] if part == "caution" else [f"mission.{part}={start}"]
    swap = f"mission.swaps=[{{at_s: 6.0, part: {part}, to: {to}}}]"
    plain, a = _trace(base, 9.0)
    swapped, b = _trace([*base, swap], 9.0)
    t = 6.0 - 1e-6
    before = [s for s in a if s[0] < t]
    assert len(before) >= 10 and before == [s for s in b if s[0] < t]
    assert [e for e in plain.events if e[0] < t] == [e for e in swapped.events if e[0] < t]
    swaps = [e for e in swapped.events if e[1] == "swap"]
    # One line per robot that has the part (the hexapod has no caution), one for the schedule.
    assert len(swaps) == 1 + (2 if part == "caution" else len(swapped.robots))
    if part == "caution":
        assert [getattr(r.sim.handle.controller, "caution", None) is not None
                for r in swapped.robots] == [True, True, False]
    else:
        assert all(r.agent.parts[part] == to for r in swapped.robots)
    rel = swapped.checker.report(swapped.runner.time)
    assert rel["lost"] == 0 and rel["double_owned"] == 0


def test_the_team_stands_on_the_landing_zone_and_classifies_its_ground() -> None:
    m, trace = _trace([], 4.0)
    assert not [e for e in m.events if e[1] == "fall"]
    z = [np.frombuffer(b)[2] for b in trace[-1][1]]
    assert min(z) > 0.3  # standing bodies, not on the ground
    # Each robot's own layer: labels from its classifier, mostly right, with its mistakes.
    gm = m.world.ground
    cx, cy = m.spec.centers()
    for r in m.robots:
        layer = r.agent.ground
        lab = layer.labels
        seen = lab >= 0
        assert seen.sum() > 200
        truth = gm.type_at(cx[seen], cy[seen])
        assert np.mean(lab[seen] == truth) > 0.9
        votes = layer.votes.reshape(-1, layer.votes.shape[-1])[seen.ravel()]
        wrong = votes.sum() - votes[np.arange(len(truth)), truth].sum()
        assert 0.03 < wrong / votes.sum() < 0.2  # ground_confusion 0.1


@pytest.mark.parametrize("override, message", [
    ("mission.path_cost=fastest",
     "mission.path_cost: unknown path cost 'fastest'; expected one of: risk_aware, shortest"),
    ("mission.targets=curiosity",
     "mission.targets: unknown target generator 'curiosity'; expected one of: frontier, novelty"),
    ("mission.swaps=[{at_s: 10, part: planner, to: greedy}]",
     "mission.swaps[0]: part: unknown part 'planner'; expected one of: path_cost, targets, caution"),
    ("mission.swaps=[{at_s: 10, part: caution, to: maybe}]",
     "mission.swaps[0]: to: unknown caution setting 'maybe'; expected one of: on, off"),
    ("mission.swaps=[{at_s: 10, part: caution, to: on, robot: walker}]",
     "mission.swaps[0].robot: 'walker' (a hexapod) has no cautious slowdown"),
    ("team[2].caution=true", "team[2].caution: a hexapod has no cautious slowdown; kinds with one: anymal, spot"),
    ("mission.swaps=[{at_s: 10, part: path_cost, to: fastest}]",
     "mission.swaps[0]: to: unknown path cost 'fastest'"),
    ("mission.swaps=[{at_s: 99999, part: path_cost, to: risk_aware}]",
     "mission.swaps[0].at_s: 99999 s is not before the mission's end (9000 s)"),
    ("mission.swaps=[{at_s: .inf, part: path_cost, to: risk_aware}]",
     "mission.swaps[0].at_s: expected a finite number"),
    ("mission.swaps=[{at_s: 10, part: path_cost, to: risk_aware, robot: rover}]",
     "mission.swaps[0].robot: 'rover' is not in the team"),
    ("team[0].ground_confusion=1.5", "team[0].ground_confusion: expected a value less than"),
])
def test_bad_parts_are_refused_with_the_field(override: str, message: str) -> None:
    with pytest.raises(ScenarioError) as e:
        load_scenario("mars", [override])
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_cli_exits_2_with_one_line_for_a_swap_after_the_run() -> None:
    # The schema allows 600 s in a 9000 s mission; --duration 100 ends the run before it.
    p = subprocess.run(
        [sys.executable, "-m", "missions.cli", "run", "mars", "--duration", "100",
         "--set", "mission.swaps=[{at_s: 600, part: path_cost, to: risk_aware}]"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "mission.swaps[0].at_s: 600 s is not before" in lines[0]
    assert "Traceback" not in p.stderr
    p = subprocess.run(
        [sys.executable, "-m", "missions.cli", "run", "mars", "--duration", "100",
         "--set", "mission.path_cost=fastest"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "unknown path cost 'fastest'" in p.stderr
    assert len([ln for ln in p.stderr.splitlines() if ln.strip()]) == 1


def test_a_remote_agent_swaps_through_the_port() -> None:
    from autonomy.network import SimNetwork
    from missions.remote import AgentServer, BufferTransport, RemoteAgent

    class Stub:
        def __init__(self) -> None:
            self.swaps: list[tuple] = []

        def counters(self) -> dict[str, int]:
            return {"codec": 0, "task": 0}

        def swap(self, part: str, name: str, now: float) -> None:
            self.swaps.append((part, name, now))

    net = SimNetwork(np.random.default_rng(0))
    tr = net.add_node("a")
    stub = Stub()
    srv = AgentServer("a", stub, BufferTransport("a"), None)
    proxy = RemoteAgent("a", tr, lambda d, t: srv.handle(d), None)
    proxy.swap("path_cost", "risk_aware", 12.0)
    assert stub.swaps == [("path_cost", "risk_aware", 12.0)]


def test_an_agent_refuses_an_unknown_part_or_name_and_keeps_its_parts() -> None:
    m = Mission(load_scenario("mars"), RunOptions(duration_s=1.0, record=False))
    agent = m.robots[0].agent
    with pytest.raises(ValueError, match="unknown part 'planner'"):
        agent.swap("planner", "greedy")
    with pytest.raises(ValueError, match="unknown path cost 'fastest'"):
        agent.swap("path_cost", "fastest")
    assert agent.parts == {"path_cost": "risk_aware", "targets": "novelty"}
