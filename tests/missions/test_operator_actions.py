"""Scheduled operator actions (levels of autonomy): the schema's one-line errors, ESRIC
without any, and an assignment honoured in a run of the ENRICH mission."""

from __future__ import annotations

import json

import pytest

from missions.runner import Mission, RunOptions
from missions.scenario import ScenarioError, load_scenario


@pytest.mark.parametrize("override, message", [
    ("operators.actions=[{at_s: 5, assign: {task: mc:1, robot: rover}}]",
     "operators.actions[0].assign.robot: 'rover' is not in the team"),
    ("operators.actions=[{at_s: 5, drive: {robot: anymal, vx: 0.3, until_s: 4}}]",
     "operators.actions[0]: drive.until_s: 4 s is not after at_s (5 s)"),
    ("operators.actions=[{at_s: 5}]",
     "operators.actions[0]: expected exactly one of assign: {task, robot} or drive"),
    ("operators.actions=[{at_s: 5, drive: {robot: anymal, vx: 3.0, until_s: 9}}]",
     "operators.actions[0].drive.vx: expected a value less than or equal to 1.5"),
    ("operators.actions=[{at_s: -1, assign: {task: mc:1, robot: spot}}]",
     "operators.actions[0].at_s: expected a value greater than or equal to 0"),
    ("operators.actions=[{at_s: .inf, assign: {task: mc:1, robot: spot}}]",
     "operators.actions[0].at_s: expected a finite number"),
])
def test_bad_operator_actions_fail_with_one_line_naming_the_field(override: str, message: str
                                                                  ) -> None:
    with pytest.raises(ScenarioError) as e:
        load_scenario("enrich", [override])
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("enrich.yaml: ") and message in msg, msg


def test_esric_has_no_operator_actions() -> None:
    assert load_scenario("esric").operators.actions == []


@pytest.mark.slow
def test_an_operator_assignment_is_honoured_in_the_mission(tmp_path) -> None:
    # The pump-room button may go to either arm (the Husky did every fixture in the runs
    # without assignments); the operator gives it to Spot. From then on no replica shows
    # anyone but Spot holding it, Spot takes it, and the Husky never does it; Spot's press
    # is verified by the button's joint (its arm planned the stand-off from a body still
    # turning in from its Face step and held 21-31 cm aside until the work re-plans it).
    key = "pump_panel/button/pump_stop"
    scn = load_scenario("enrich", [
        f"operators.actions=[{{at_s: 2, assign: {{task: {key}, robot: spot}}}}]",
        "indoor.drain_s=0"])
    # 260 s: Spot closes the drain valve at the same panel first and takes the button after
    # (session 8: valve 70.8-127 s; session 9, robots standing in close quarters instead of
    # passing: valve 117.5-211 s, button taken at 211.5 s and pressed by 235.5 s).
    m = Mission(scn, RunOptions(duration_s=260.0, record=False, out_dir=tmp_path))
    owners: set[str | None] = set()

    def sample(t: float) -> None:
        reps = [list(m.mc.db.tasks)] + [list(m.ledgers[r.name].tasks) for r in m.robots]
        for rep in reps:
            for tk in rep:
                if tk.params.get("fixture") == key and tk.params.get("robot") == "spot":
                    owners.add(tk.owner)

    m.runner.every("owners", 2.0, sample, phase=0.1)
    s = m.run()
    fx = s["fixtures"]["by_fixture"][key]
    assert fx["assigned_to"] == "spot", json.dumps(fx)
    assert "spot" in owners, owners  # Spot took the assigned task
    assert owners <= {None, "", "spot"}, owners  # nobody else ever held it
    assert fx["by"] == "spot" and fx["stage_at_mc"] == "done", json.dumps(fx)
    assert fx["verified_at_s"] is not None and fx["verified_at_s"] < 260.0, json.dumps(fx)
