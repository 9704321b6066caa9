"""Scenario loading: the shipped missions validate; every kind of mistake names its field."""

import math
import re

import pytest

from autonomy.baselines import planner_names
from autonomy.tasks import kind_names
from missions.scenario import SEED_MAX, ScenarioError, available, check_positive, load_scenario
from robots import registry
from sim.faults import FAULT_KINDS
from worlds.generators import world_names


def test_esric_ships_and_validates():
    assert "esric" in available()
    s = load_scenario("esric")
    assert s.duration_s == 4 * 3600
    assert {r.kind for r in s.team} == {"spot", "anymal", "husky"}
    assert s.comms.mission_control.latency_s >= 1.0
    assert s.comms.blackouts, "ESRIC has sudden full blackouts"


def test_override_changes_value():
    s = load_scenario("esric", ["planner.depth=2", "team[1].weights.path=2.5", "seed=7"])
    assert s.planner.depth == 2 and s.team[1].weights.path == 2.5 and s.seed == 7


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("team[1].weights.path=fast", r"team\[1\]\.weights\.path: expected a number, got 'fast'"),
        ("planner.depth=0", r"planner\.depth: expected a value greater than or equal to 1"),
        ("team[0].kind=rover",
         r"team\[0\]\.kind: unknown robot 'rover'; expected one of: anymal, hexapod, husky, spot"),
        ("comms.robots.losss=0.1", r"comms\.robots\.losss: unknown field"),
        ("comms.robots.loss=1.5", r"comms\.robots\.loss: expected a value less than or equal to 1"),
        ("comms.blackouts[0].end_s=10", r"end_s \(10\.0\) must be after start_s"),
        ("team[9].name=x", r"team\[9\] does not exist"),
        ("seed", r"expected key=value"),
        ("faults[0]={kind: robot_death, at_s: 600, robot: bob}", r"'bob' is not in the team"),
        ("faults[0]={kind: meteor, at_s: 1}",
         r"faults\[0\]\.kind: unknown fault kind 'meteor'; expected one of: robot_death, "),
        ("duration_s=-5", r"duration_s: expected a positive finite number, got -5"),
        ("planner.name=papr", r"planner\.name: unknown planner 'papr'; expected one of: greedy, "),
        ("world.generator=mars", r"world\.generator: unknown world 'mars'; expected one of: .*lunar"),
        ("comms.map_uplink.max_bytes=100",
         r"comms\.map_uplink\.max_bytes: expected a value greater than or equal to 600"),
    ],
)
def test_bad_values_name_the_field(override, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario("esric", [override])


def test_unknown_scenario_lists_shipped(tmp_path):
    with pytest.raises(ScenarioError, match=r"not a shipped mission \(.*esric"):
        load_scenario("moonbase")


def test_broken_yaml_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\nteam: [\n  - {kind: spot\n")
    with pytest.raises(ScenarioError, match=r"not valid YAML at line"):
        load_scenario(str(p))
    p.write_text("- just\n- a list\n")
    with pytest.raises(ScenarioError, match="expected a mapping at the top level"):
        load_scenario(str(p))


# ---------------------------------------------------------------------------- non-finite numbers


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("duration_s=.inf", r"duration_s"),  # `fieldsim run esric --duration inf` never ended
        ("duration_s=.nan", r"duration_s"),
        ("team[1].weights.path=1e309", r"team\[1\]\.weights\.path"),  # a string YAML leaves
        ("team[1].weights.path=1.0e+309", r"team\[1\]\.weights\.path"),  # YAML's own inf
        ("team[0].type_values.exploration=.inf", r"team\[0\]\.type_values\.exploration"),
        ("team[0].start.x=.nan", r"team\[0\]\.start\.x"),
        ("team[0].lidar.vfov_deg=[-25, .inf]", r"team\[0\]\.lidar\.vfov_deg\[1\]"),
        ("team[0].battery_start=.nan", r"team\[0\]\.battery_start"),
        ("arena=[[0, 0], [10, .inf], [0, 10]]", r"arena\[1\]\[1\]"),
        ("base=[.inf, 0]", r"base\[0\]"),
        ("comms.robots.latency_s=.inf", r"comms\.robots\.latency_s"),
        ("comms.blackouts[0].end_s=.inf", r"comms\.blackouts\[0\]\.end_s"),
        ("faults[0]={kind: battery_drop, at_s: .inf, robot: spot}", r"faults\[0\]\.at_s"),
        ("task_times.recharge_s=.inf", r"task_times\.recharge_s"),
        ("stop_at_coverage=.nan", r"stop_at_coverage"),
    ],
)
def test_non_finite_numbers_are_rejected_with_the_field(override, field):
    with pytest.raises(ScenarioError, match=rf"esric\.yaml: {field}: expected a "):
        load_scenario("esric", [override])


def test_every_float_field_rejects_inf():
    # Walk the schema: every float field anywhere (nested models included) refuses inf.
    from missions import scenario as sc

    def floats(model, prefix=""):
        for name, f in model.model_fields.items():
            ann = f.annotation
            sub = next((a for a in getattr(ann, "__args__", (ann,))
                        if isinstance(a, type) and issubclass(a, sc._Strict)), None)
            if sub is not None:
                yield from floats(sub, f"{prefix}{name}.")
            elif float in getattr(ann, "__args__", (ann,)):
                yield f"{prefix}{name}"

    fields = [f for f in floats(sc.Scenario) if not f.startswith(
        ("team.", "faults.", "comms.blackouts.", "mission.swaps.", "operators.actions."))]
    assert "duration_s" in fields and "comms.robots.loss" in fields and len(fields) > 20
    for f in fields:
        with pytest.raises(ScenarioError, match=rf"{re.escape(f)}: expected a finite number"):
            load_scenario("esric", [f"{f}=.inf"])


@pytest.mark.parametrize("value", [1.0, 0.5, 1e300])
def test_check_positive_accepts(value):
    assert check_positive(value) == value


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, -math.inf, math.nan])
def test_check_positive_rejects(value):
    with pytest.raises(ValueError, match="expected a positive finite number"):
        check_positive(value)


# ---------------------------------------------------------------------------- seeds


@pytest.mark.parametrize("override", ["seed=-1", f"seed={SEED_MAX + 1}", "world.seed=-1",
                                      f"world.seed={2**40}"])
def test_out_of_range_seeds_are_rejected(override):
    # -1 used to run as 4294967295 (masked to 32 bits).
    field = override.split("=")[0].replace(".", r"\.")
    with pytest.raises(ScenarioError, match=rf"{field}: expected a seed in 0\.\.4294967295, got "):
        load_scenario("esric", [override])


def test_seed_bounds_are_accepted():
    assert load_scenario("esric", ["seed=0"]).seed == 0
    assert load_scenario("esric", [f"seed={SEED_MAX}", f"world.seed={SEED_MAX}"]).world.seed == SEED_MAX


# ---------------------------------------------------------------------------- task kinds


def test_misspelled_task_kind_is_an_error():
    # Used to be dropped silently (the robot then never explored).
    with pytest.raises(ScenarioError, match=r"team\[0\]\.type_values: unknown task kind "
                       r"'explortion'; expected one of: exploration, rock_candidate"):
        load_scenario("esric", ["team[0].type_values={explortion: 30.0}"])


def test_task_kind_the_robot_cannot_do_is_an_error():
    with pytest.raises(ScenarioError, match=r"team\[0\]\.type_values: a spot cannot do task "
                       r"kind 'rock_analysis'; it can do: exploration"):
        load_scenario("esric", ["team[0].type_values.rock_analysis=10"])


# ---------------------------------------------------------------------------- registries


def test_the_schema_accepts_every_registered_name():
    for kind in registry.names():
        assert load_scenario("esric", [f"team[0].kind={kind}", "team[0].type_values={}"]).team[0].kind == kind
    for p in planner_names():
        assert load_scenario("esric", [f"planner.name={p}"]).planner.name == p
    for w in world_names():
        assert load_scenario("esric", [f"world.generator={w}"]).world.generator == w
    for f in FAULT_KINDS:
        s = load_scenario("esric", [f"faults[0]={{kind: {f}, at_s: 5, robot: spot}}"])
        assert s.faults[0].kind == f


def test_error_lists_every_registered_robot():
    with pytest.raises(ScenarioError, match=rf"expected one of: {', '.join(registry.names())}$"):
        load_scenario("esric", ["team[1].kind=spott"])


def test_a_robot_task_kind_and_planner_registered_at_run_time_validate(monkeypatch):
    import dataclasses

    from autonomy.baselines import register_planner, unregister_planner
    from autonomy.tasks import register_kind, unregister_kind
    from worlds.generators import flat, register_world, unregister_world

    spot = registry.load("spot")
    cap = dataclasses.replace(spot.capabilities, kind="rover",
                              task_kinds=(*spot.capabilities.task_kinds, "sample_ice"))
    register_kind("sample_ice", 12.0, "drill into ice", (10, 20, 30))
    registry.register("rover", dataclasses.replace(spot, name="rover", capabilities=cap))
    register_planner("lazy", lambda *, path=None, depth=3, coordinator=None: None)
    register_world("ice", flat)
    try:
        s = load_scenario("esric", ["team[0].kind=rover", "team[0].type_values.sample_ice=5",
                                    "planner.name=lazy", "world.generator=ice"])
        assert s.team[0].kind == "rover" and s.team[0].type_values["sample_ice"] == 5
        assert "sample_ice" in kind_names()
        with pytest.raises(ScenarioError, match=r"a spot cannot do task kind 'sample_ice'"):
            load_scenario("esric", ["team[0].type_values.sample_ice=5"])
    finally:
        registry.unregister("rover")
        unregister_kind("sample_ice")
        unregister_planner("lazy")
        unregister_world("ice")
    with pytest.raises(ScenarioError, match=r"unknown robot 'rover'"):
        load_scenario("esric", ["team[0].kind=rover"])
    assert "sample_ice" not in kind_names()
