"""Behaviours and task sources: the registries, the steps each behaviour builds, and a
behaviour and a task source defined here alone driving a point robot through a task.

The point robot integrates the agent's velocity goals on a flat, fully observed square (no
physics: the point is the decision), as in ``test_navigation.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.agent import AgentConfig, Observation, RobotAgent
from autonomy.behaviours import (
    DEFAULT_BEHAVIOURS,
    FALLBACK_BEHAVIOUR,
    ArmTo,
    Behaviour,
    Capture,
    Charge,
    Face,
    GoTo,
    Measure,
    Step,
    Wait,
    behaviour_names,
    make_behaviour,
    register_behaviour,
    unregister_behaviour,
)
from autonomy.network import LinkParams, SimNetwork
from autonomy.task_sources import (
    DEFAULT_TASK_SOURCES,
    TaskSource,
    make_task_source,
    register_task_source,
    task_source_names,
    unregister_task_source,
)
from autonomy.tasks import Task, register_kind, unregister_kind
from autonomy.utility import Weights

ARENA = np.array([(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)])


def _config(**kw) -> AgentConfig:
    base = dict(top_speed=1.0, top_yaw_rate=1.0, type_values={"exploration": 30.0},
                weights=Weights(), base=(1.0, 1.0), arena=ARENA, map_bounds=(0, 0, 20, 20),
                explorer=False, detect_rocks=False, arm=True)
    base.update(kw)
    return AgentConfig("husky", **base)


def _agent(**kw) -> RobotAgent:
    net = SimNetwork(LinkParams(), np.random.default_rng(0))
    return RobotAgent(_config(**kw), net.add_node("husky", (2.0, 10.0)))


def _flat_scan() -> np.ndarray:
    g = np.arange(0.1, 20.0, 0.1)
    xx, yy = np.meshgrid(g, g)
    return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


# ---------------------------------------------------------------------- registries


def test_the_shipped_behaviours_and_sources_are_registered() -> None:
    assert set(DEFAULT_BEHAVIOURS.values()) | {FALLBACK_BEHAVIOUR} <= set(behaviour_names())
    assert {"explore", "context_image", "rock_analysis", "ground_analysis", "recharge",
            "visit"} <= set(behaviour_names())
    assert set(DEFAULT_TASK_SOURCES) == {"frontiers", "rock_candidates", "dense_ground_samples"}
    assert set(DEFAULT_TASK_SOURCES) <= set(task_source_names())
    cfg = _config()
    assert cfg.behaviours == DEFAULT_BEHAVIOURS and cfg.behaviours is not DEFAULT_BEHAVIOURS
    assert cfg.task_sources == DEFAULT_TASK_SOURCES


#: What each shipped behaviour does, as step classes in order (arm steps included).
EXPECTED_STEPS = {
    "exploration": [GoTo],
    "rock_candidate": [GoTo, Face, Wait, Capture],
    "rock_analysis": [ArmTo, GoTo, Face, ArmTo, Wait, ArmTo, Wait, Capture, ArmTo, Wait,
                      Measure, ArmTo],
    "ground_analysis": [ArmTo, GoTo, Face, ArmTo, Wait, Measure, ArmTo],
    "recharge": [GoTo, Charge],
    "survey": [GoTo, Wait],  # no behaviour of its own: ``visit``
}


@pytest.mark.parametrize("kind", sorted(EXPECTED_STEPS))
def test_every_behaviour_builds_steps_for_a_task_of_its_kind(kind: str) -> None:
    cfg = _config()
    name = cfg.behaviours.get(kind, FALLBACK_BEHAVIOUR)
    task = Task("mc:1", kind, 8.0, 10.0, "mc", {"size": 0.4}, duration=3.0)
    obs = Observation(0.0, 2.0, 10.0, 0.0)
    steps = make_behaviour(name).build(task, obs, cfg)
    assert all(isinstance(s, Step) for s in steps)
    assert all(isinstance(s, c) for s, c in zip(steps, EXPECTED_STEPS[kind], strict=True))
    goto = next(s for s in steps if isinstance(s, GoTo))
    # The stand-off lies between the robot and the task, within a few metres of the task.
    assert 2.0 <= goto.goal[0] <= 8.0 and goto.goal[1] == pytest.approx(10.0)
    measures = [s.instrument for s in steps if isinstance(s, Measure)]
    assert measures == {"rock_analysis": ["xrf_rock"], "ground_analysis": ["xrf_ground"]}.get(kind, [])


def test_unknown_names_list_what_exists() -> None:
    with pytest.raises(ValueError, match="unknown behaviour 'hover'; expected one of: .*explore.*visit"):
        make_behaviour("hover")
    with pytest.raises(ValueError, match="unknown task source 'craters'; expected one of: .*frontiers"):
        make_task_source("craters")
    with pytest.raises(ValueError, match="unknown behaviour 'hover'.*context_image"):
        _agent(behaviours={"exploration": "hover"})
    with pytest.raises(ValueError, match="unknown task source 'craters'.*rock_candidates"):
        _agent(task_sources=("frontiers", "craters"))
    with pytest.raises(ValueError, match="ships with fieldsim"):
        unregister_behaviour("visit")
    with pytest.raises(ValueError, match="ships with fieldsim"):
        unregister_task_source("frontiers")


# ---------------------------------------------------------------------- one defined here


class Survey(Behaviour):
    """Go within 0.3 m of the task, wait 2 s there, done."""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        return [GoTo((task.x, task.y), tol=0.3), Wait(2.0)]


class OneSurvey(TaskSource):
    """Proposes one survey task at (12, 10) at the first decision."""

    def __init__(self) -> None:
        self.created: list[str] = []

    def on_decide(self, ctx, now: float) -> None:
        if not self.created:
            t = ctx.create_task("survey", (12.0, 10.0), {"by": self.name}, now, duration=1.0)
            self.created.append(t.id)


@pytest.fixture
def survey_kind():
    register_kind("survey", 1.0, "test: go and look")
    register_behaviour("test_survey", Survey)
    register_task_source("test_one_survey", OneSurvey)
    yield
    unregister_task_source("test_one_survey")
    unregister_behaviour("test_survey")
    unregister_kind("survey")


def _drive(a: RobotAgent, seconds: float) -> list[tuple[float, str | None, str | None, str | None]]:
    """Run the point robot until a task is completed; returns (time, executing task,
    behaviour, step class) per cycle."""
    x, y, yaw, dt = 2.0, 10.0, 0.0, 0.25
    pts = _flat_scan()
    trace = []
    for k in range(int(seconds / dt)):
        now = k * dt
        obs = Observation(now, x, y, yaw, scan_points=pts if k == 0 else None,
                          sensor_origin=np.array([x, y, 0.5]) if k == 0 else None)
        a.perceive(obs)
        if k == 0:
            a.share.refresh_local()
        cmd = a.decide(obs)
        ex = a.execution
        step = ex.current if ex is not None else None
        trace.append((now, a.executing_task_id, ex.behaviour.name if ex is not None else None,
                      type(step).__name__ if step is not None else None))
        if a.completed:
            break
        yaw += cmd.wz * dt
        x += (cmd.vx * math.cos(yaw) - cmd.vy * math.sin(yaw)) * dt
        y += (cmd.vx * math.sin(yaw) + cmd.vy * math.cos(yaw)) * dt
    return trace


@pytest.mark.parametrize("behaviours, behaviour, wait_s", [
    ({"survey": "test_survey"}, "test_survey", 2.0),
    ({}, "visit", 1.0),  # no entry for the kind: go there, wait the task's duration
])
def test_a_behaviour_and_source_defined_here_drive_a_robot_through_a_task(
        survey_kind, behaviours: dict, behaviour: str, wait_s: float) -> None:
    a = _agent(type_values={"survey": 30.0}, behaviours=behaviours,
               task_sources=("test_one_survey",))
    (src,) = a.sources
    assert isinstance(src, OneSurvey) and src.name == "test_one_survey"
    trace = _drive(a, 40.0)
    assert {b for _t, _e, b, _s in trace if b is not None} == {behaviour}
    (tid,) = src.created
    steps = [s for _t, _e, _b, s in trace if s is not None]
    assert steps[0] == "GoTo" and "Wait" in steps and steps.index("Wait") > steps.index("GoTo")
    # Arrived, then waited: the work (from the end of the GoTo to the finish) took the wait.
    report = a.report()
    assert [(t, k) for _now, t, k in report.completed] == [(tid, "survey")]
    ((etid, t0, t1),) = report.executions
    assert etid == tid and wait_s <= t1 - t0 <= wait_s + 0.5
    kinds = [e.kind for e in report.events]
    assert kinds[:2] == ["create", "start"] and kinds[-1] == "done"
    task = a.node.db.get(tid)
    assert task.stage.name == "DONE"
    assert math.hypot(task.x - 12.0, task.y - 10.0) < 1e-9


# ---------------------------------------------------------------------- the shipped sources


def _seen_agent(**kw) -> RobotAgent:
    a = _agent(**kw)
    obs = Observation(0.0, 10.0, 10.0, 0.0, scan_points=_flat_scan(), sensor_origin=np.array([10.0, 10.0, 0.5]))
    a.perceive(obs)
    a.share.refresh_local()
    return a


def test_frontiers_off_still_closes_seen_exploration_tasks() -> None:
    # explorer=False: no frontier tasks of its own, but an exploration task whose area is
    # seen (here: the whole square) is closed, as before the split.
    a = _seen_agent(explorer=False)
    t = a.node.create_task("exploration", (10.0, 10.0), {}, 0.5)
    a.decide(Observation(0.5, 10.0, 10.0, 0.0))
    assert a.node.db.get(t.id).stage.name == "CANCELLED"
    assert [x.kind for x in a.node.db.tasks] == ["exploration"]


def test_without_the_frontier_source_nothing_is_closed() -> None:
    a = _seen_agent(explorer=False, task_sources=("rock_candidates", "dense_ground_samples"))
    t = a.node.create_task("exploration", (10.0, 10.0), {}, 0.5)
    a.node.stop_planning()  # keep the node from picking the task up: only sources act
    a.decide(Observation(0.5, 10.0, 10.0, 0.0))
    assert a.node.db.get(t.id).stage.name == "LIVE"


def test_a_positive_ground_sample_proposes_dense_samples_through_its_source() -> None:
    a = _seen_agent(science=((10.0, 10.0), 2.0, 0.04))
    assert a._record_ground_sample((10.0, 10.0), 0.1, 1.0)
    dense = [t for t in a.node.db.tasks if t.kind == "ground_analysis"]
    assert len(dense) == 8 and all(t.params == {"dense": True} for t in dense)
    b = _seen_agent(science=((10.0, 10.0), 2.0, 0.04), task_sources=("frontiers",))
    assert b._record_ground_sample((10.0, 10.0), 0.1, 1.0)
    assert not [t for t in b.node.db.tasks if t.kind == "ground_analysis"]
    assert b.ground_samples == [(10.0, 10.0, 0.1)] and b.deposit.positives == 1
