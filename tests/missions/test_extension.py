"""A new robot kind, planner and task kind (with its behaviour, a mission-control task source
and an evaluation term), each defined in this file alone, registered at run time and run in a
short mission: what the mission engine promises an addition takes (issue 11)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from autonomy import baselines
from autonomy.behaviours.base import (
    RESULT_CHANNEL,
    Behaviour,
    GoTo,
    Measure,
    Wait,
    register_behaviour,
    unregister_behaviour,
)
from autonomy.messages import GroundSample
from autonomy.planner import _Cands, candidates, select_plan
from autonomy.tasks import register_kind, unregister_kind
from missions import control, evaluation
from missions.runner import Mission, RunOptions
from missions.scenario import Scenario, load_raw, resolve
from robots import registry
from robots.registry import RobotDefinition

# ---------------------------------------------------------------------- a robot kind


def _rover() -> RobotDefinition:
    """A slower surveying rover on the Husky's chassis: its own kind and capabilities."""
    husky = registry.load("husky")
    caps = dataclasses.replace(husky.capabilities, kind="rover", top_speed=0.8,
                               task_kinds=("survey", "exploration", "recharge"), arm=False,
                               color=(20, 200, 200), role="surveyor")
    return RobotDefinition("rover", caps, husky.build_spec, husky.make_controller)


# ---------------------------------------------------------------------- a planner


class KindFirst:
    """Only the candidates of the kinds it values most, best utility among them."""

    name = "kind_first"
    respects_claims = True
    cycles = 0

    def __init__(self, path=None, depth: int = 3, coordinator=None) -> None:
        self.path = path or baselines.EuclideanPathCost()

    def plan(self, ctx):
        KindFirst.cycles += 1
        c = candidates(ctx, respect_claims=True, use_bids=False, floor="zero", contest_margin=None)
        if len(c.slot):
            keep = c.type_u == c.type_u.max()
            c = _Cands(*(getattr(c, f.name)[keep] for f in dataclasses.fields(_Cands)))
        return select_plan(ctx, c, 1, self.path, 2.0)


# ---------------------------------------------------------------------- a task kind


class SurveyStop(Behaviour):
    """Drive onto the marker, settle, measure the soil, report to mission control."""

    def build(self, task, obs, config):
        def report(ctx, result, now):
            value = result.tio2 if isinstance(result, GroundSample) else None
            ctx.send_to_mission_control(RESULT_CHANNEL, json.dumps(
                {"task": task.id, "kind": "survey", "TiO2": value}).encode())

        return [GoTo((task.x, task.y), tol=0.5), Wait(task.duration),
                Measure("xrf_ground", (task.x, task.y, 0.0), on_result=report)]


class SurveyMarkers:
    """Mission control lays three survey markers near the rover's start."""

    def start(self, mc) -> None:
        for dx in (2.0, 3.0, 4.0):
            mc.create_task("survey", (8.0 + dx, 8.0), {}, 2.0)

    def on_message(self, mc, t, src, channel, payload) -> bool:
        return False

    def tick(self, mc, t) -> None:
        pass


def survey_term(rec) -> dict:
    """Survey results that reached mission control."""
    got = [r for r in rec.mc.results if r.get("kind") == "survey"]
    return {"results_at_mc": len(got), "values": [r["TiO2"] for r in got]}


@pytest.fixture()
def extended():
    registry.register("rover", _rover())
    baselines.register_planner("kind_first", KindFirst)
    register_kind("survey", 2.0, "stand on a survey marker and measure the soil", color=(250, 250, 0))
    register_behaviour("survey_stop", SurveyStop)
    control.register_mc_source("survey_markers", SurveyMarkers)
    evaluation.register_term("survey", survey_term)
    try:
        yield
    finally:
        registry.unregister("rover")
        baselines.unregister_planner("kind_first")
        unregister_behaviour("survey_stop")
        unregister_kind("survey")
        control.unregister_mc_source("survey_markers")
        evaluation.unregister_term("survey")


def _scenario() -> Scenario:
    raw = load_raw(resolve("esric"))
    spot = raw["team"][0]
    raw["team"] = [spot, {"name": "rover", "kind": "rover", "start": {"x": 8.0, "y": 8.0, "yaw": 0.0},
                          "type_values": {"survey": 50.0, "exploration": 1.0}}]
    raw["security"] = {"keyring": {}}
    raw["planner"]["name"] = "kind_first"
    raw["mission"] = {
        "task_sources": ["survey_markers", "frontiers"],
        "behaviours": {"exploration": "explore", "survey": "survey_stop"},
        "evaluation": ["coverage", "robots", "tasks", "survey"],
        "recording": ["robots", "tasks", "log"],
    }
    return Scenario.model_validate(raw)


def test_a_robot_planner_and_task_kind_added_at_run_time_run_a_mission(extended) -> None:
    KindFirst.cycles = 0
    summary = Mission(_scenario(), RunOptions(duration_s=60.0, record=False)).run()
    assert summary["planner"] == "kind_first" and KindFirst.cycles > 10
    rover = summary["robots"]["rover"]
    assert rover["kind"] == "rover" and rover["distance_m"] > 2.0 and rover["falls"] == 0
    # The rover surveyed the markers through its behaviour; mission control got the results.
    assert rover["tasks_done"].get("survey", 0) >= 2
    assert summary["tasks"]["created"]["survey"] == 3
    assert summary["survey"]["results_at_mc"] >= 1
    assert all(v is not None and np.isfinite(v) for v in summary["survey"]["values"])
    # The sections the scenario did not name are not computed.
    assert "science" not in summary and "comms" not in summary
    # Spot still explored with the shipped parts.
    assert summary["robots"]["spot"]["tasks_done"].get("exploration", 0) > 0


def test_the_schema_names_what_exists_for_a_part_that_does_not(extended) -> None:
    from pydantic import ValidationError

    from missions.scenario import ScenarioError, format_validation_error

    raw = _scenario().model_dump()
    raw["mission"]["behaviours"]["survey"] = "survey_stopp"
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate(raw)
    msg = format_validation_error(err.value, "x.yaml")
    assert "mission.behaviours.survey" in msg and "survey_stop" in msg and "visit" in msg
    raw["mission"]["behaviours"]["survey"] = "survey_stop"
    raw["mission"]["task_sources"] = ["survey_marker"]
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate(raw)
    assert "mission.task_sources[0]" in format_validation_error(err.value, "x.yaml")
    assert ScenarioError  # the loader turns these into ScenarioError (tested in test_scenario)
