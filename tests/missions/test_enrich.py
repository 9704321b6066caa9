"""The ENRICH scenario: it loads, its parts are registered, and a short run indoors gives
the indoor terms (floor mapped, the radiation map, dead-zone messages) with the sensors on."""

from __future__ import annotations

import pytest

from missions.runner import RunOptions, run_scenario
from missions.scenario import load_scenario


def test_enrich_loads_with_its_indoor_parts() -> None:
    scn = load_scenario("enrich")
    assert scn.world.generator == "indoor" and scn.floor_plan is not None
    assert {"outbox_receiver", "radiation_desk", "radiation_survey", "return_to_comm"} <= set(
        scn.mission.task_sources)
    assert {"floor", "radiation", "dead_zones"} <= set(scn.mission.evaluation)
    dead = [r.name for r in scn.floor_plan.rooms if r.dead_zone]
    assert dead == ["vault", "shielded_lab"] and scn.floor_plan.mc_rooms() == ["entry"]
    # The panels carry valves and buttons; mission control makes them tasks.
    assert [[v.kind for v in p.valves] for p in scn.floor_plan.panels] == [
        ["handwheel", "button"], ["handwheel", "button"]]
    assert "fixture_desk" in scn.mission.task_sources and "fixtures" in scn.mission.evaluation
    # Spot carries the arm; both arms value the fixtures.
    kinds = {r.name: r.kind for r in scn.team}
    assert kinds["spot"] == "spot_arm"
    for r in scn.team:
        if r.name in ("spot", "husky"):
            assert {"valve", "button"} <= set(r.type_values)


def test_esric_has_no_indoor_parts() -> None:
    scn = load_scenario("esric")
    assert scn.floor_plan is None and scn.indoor is None


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> dict:
    """ENRICH seed 1, 90 s and the end-of-mission drain (one run for the tests below)."""
    scn = load_scenario("enrich")
    return run_scenario(scn, RunOptions(duration_s=90.0, record=False,
                                        out_dir=tmp_path_factory.mktemp("enrich")))


@pytest.mark.slow
def test_a_short_enrich_run_maps_counts_and_keeps_every_message(short_run) -> None:
    s = short_run
    assert s["floor"]["floor_mapped_fraction"] > 0.2
    # Seed 1's Spot once fell here from contact with another robot in the crowded entry
    # hall; the navigator's close-quarters rules (docs/design.md §2.1) keep it up now.
    assert all(r["falls"] == 0 for r in s["robots"].values())
    rad = s["radiation"]
    assert rad["visited_cells"] > 0 and rad["batches"] > 0
    assert all(v["dose_usv"] > 0 for v in rad["robots"].values())
    dz = s["dead_zones"]
    assert dz["messages"] > 0
    # The outbox drops nothing: what mission control has not got is still waiting.
    assert dz["received"] + dz["undelivered_at_end"] == dz["messages"]
    assert dz["lost"] == 0
    assert s["reliability"]["lost"] == 0 and s["reliability"]["unexpected"] == 0


@pytest.mark.slow
def test_the_drain_brings_every_message_back(short_run) -> None:
    dz = short_run["dead_zones"]
    assert dz["queued_at_end"] == 0 and dz["undelivered_at_end"] == 0


def test_lost_counts_messages_by_identity_not_by_totals() -> None:
    """A message mission control received while its ack was still on the way is in both the
    receipts and the outbox: counted by totals it read as "lost −1" (seed 1 read −2)."""
    from missions.indoor_eval import _lost

    missing = [("spot", 4), ("anymal", 2)]  # made, not received
    left = {"spot": [3, 4], "anymal": [2], "husky": []}  # spot 3 was received, ack pending
    assert _lost(missing, 3, left) == 0
    assert _lost(missing, 3, None) == -1  # the old count, kept where outboxes are not read
    assert _lost([("spot", 4), ("husky", 9)], 2, left) == 1  # husky 9: gone from both


def test_enrich_slows_the_robots_at_every_sill_and_ramp_and_guards_their_turns() -> None:
    from missions.build import build_world, slow_zones

    scn = load_scenario("enrich")
    world = build_world(scn)
    zones = slow_zones(scn, world)
    plan = world.plan
    n_sills = sum(1 for d in plan.doorways if d.threshold_m > 0)
    assert len(zones) == n_sills + len(plan.ramps) and all(z[4] == 0.5 for z in zones)
    # The lab's 3 cm sill (x = 24, y = 10.5) lies inside one.
    assert any(z[0] < 24.0 < z[2] and z[1] < 10.5 < z[3] for z in zones)
    assert scn.indoor.turn_guard_m == 1.0
    esric = load_scenario("esric")
    assert slow_zones(esric, build_world(esric)) == () and esric.indoor is None


def test_the_enrich_floor_is_one_connected_region() -> None:
    # Every floor cell can be reached from the entry hall through the doorways, so the
    # "floor" term's share is a share of the reachable floor.
    import numpy as np
    from scipy import ndimage

    from missions.build import build_world

    world = build_world(load_scenario("enrich"))
    floor = world.fields["floor"]
    mask = np.asarray(floor.values) >= 0.5
    _lab, n = ndimage.label(mask)
    assert n == 1


@pytest.mark.slow
def test_enrich_seed_4_meets_the_issue_floors(tmp_path) -> None:
    """The whole mission (720 s and the drain) on the seed of the last faults: Spot tipped
    over standing idle (a creeping stance, now re-planted), and a given-up trip back to
    coverage kept ANYmal's messages in the vault past the drain (now replaced at once)."""
    s = run_scenario(load_scenario("enrich", ["seed=4"]),
                     RunOptions(record=False, out_dir=tmp_path))
    assert {k: r["falls"] for k, r in s["robots"].items()} == {"spot": 0, "anymal": 0, "husky": 0}
    fx = s["fixtures"]
    assert fx["verified_by_robots"] == fx["fixtures"] == 4
    assert all(v["joint_done"] is not False for v in fx["by_fixture"].values())
    dz = s["dead_zones"]
    assert dz["lost"] == 0 and dz["queued_at_end"] == 0 and dz["undelivered_at_end"] == 0
    assert dz["received_made_without_link"] == dz["made_without_link"] > 0
    assert all(src["error_m"] <= 1.0 for src in s["radiation"]["sources"])
    assert s["floor"]["floor_mapped_fraction"] >= 0.99
    rel = s["reliability"]
    assert (rel["lost"], rel["unexpected"], rel["regressed"], rel["double_owned"]) == (0, 0, 0, 0)
