"""The ESRIC mission end to end, in short physics runs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from missions.cli import main
from missions.runner import Mission, RunOptions, run_scenario
from missions.scenario import ScenarioError, load_scenario

SUMMARY_KEYS = {"mission", "seed", "planner", "sim_s", "wall_s", "real_time_factor", "coverage",
                "robots", "tasks", "science", "comms", "reliability"}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("esric")
    scn = load_scenario("esric", ["seed=3"])
    summary = run_scenario(scn, RunOptions(duration_s=90.0, out_dir=out, record=True))
    return out, summary


def test_summary_has_every_figure(short_run):
    out, s = short_run
    assert SUMMARY_KEYS <= set(s)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["sim_s"] == s["sim_s"] == pytest.approx(90.0, abs=0.1)
    c = s["coverage"]
    for k in ("area_m2", "curve", "t90_s", "t95_s", "t99_s", "sweep_bound_s"):
        assert k in c
    assert 2300 < c["area_m2"] < 2500
    # The team maps ground from the start: coverage grows and is a fraction.
    fr = [f for _, f in c["curve"]]
    assert fr == sorted(fr) and 0.05 < fr[-1] < 1.0
    for name in ("spot", "anymal", "husky"):
        r = s["robots"][name]
        assert {"distance_m", "area_share", "tasks_done", "battery_min", "falls"} <= set(r)
        assert r["distance_m"] > 5.0, f"{name} barely moved"
        # Issue 12's floor: no robot lost to a fall; a fall (if any) is got up from in 20 s.
        assert r["recoveries"] == r["falls"] and r["time_down_s"] <= 20.0 * r["falls"]
    assert s["tasks"]["created"].get("exploration", 0) > 0
    assert s["tasks"]["created"].get("ground_analysis", 0) >= 30  # the rough grid
    for k in ("ground_samples", "ground_grid_fraction_at_35min", "deposit_iou", "rocks_found",
              "rocks_confirmed", "rocks_analysed"):
        assert k in s["science"]
    for k in ("messages", "bytes", "dropped", "blackout_s"):
        assert k in s["comms"]
    assert s["comms"]["messages"] > 0 and s["comms"]["bytes"] > 0


def test_replicas_converge_and_nothing_is_lost(short_run):
    _, s = short_run
    rel = s["reliability"]
    assert rel["lost"] == 0
    assert rel["unexpected"] == 0
    assert rel["regressed"] == 0
    assert rel["double_owned"] == 0
    assert rel["converge_s"] is not None and rel["converge_s"] <= 60.0


def test_mission_control_holds_only_what_its_link_delivered(short_run):
    _, s = short_run
    held = s["comms"]["mission_control_map"]
    # Its map lags the team's (a narrow link) but holds something after 90 s.
    assert 0.0 < held["arena_fraction"] < s["coverage"]["final"]
    assert held["bytes_received"] > 0


def test_recording_opens_and_holds_the_entities(short_run):
    out, _ = short_run
    rrd = out / "recording.rrd"
    assert rrd.is_file() and not (out / "recording.rrd.partial").exists()
    reader = RrdReader(str(rrd))
    assert reader.blueprints(), "a default layout is stored in the file"
    paths = set(reader.store().schema().entity_paths())
    for p in ("/world/terrain", "/world/rocks", "/metrics/coverage", "/log",
              "/world/lidar/spot", "/maps/team/coverage"):
        assert p in paths, f"{p} missing from the recording"
    # Each task is its own entity under its kind (written when it changes).
    assert any(q.startswith("/world/tasks/exploration/") for q in paths)
    for robot in ("spot", "anymal", "husky"):
        assert any(q.startswith(f"/world/robots/{robot}/") for q in paths)
        assert f"/world/trails/{robot}" in paths
        assert f"/metrics/battery/{robot}" in paths
    assert any(q.startswith("/utility/spot/") for q in paths)
    rerun = Path(sys.executable).with_name("rerun")
    if rerun.exists():
        res = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr


def _figures(s: dict) -> dict:
    return {k: v for k, v in s.items() if k not in ("wall_s", "real_time_factor", "timing")}


def test_same_seed_same_run():
    scn = load_scenario("esric", ["seed=5"])
    a = run_scenario(scn, RunOptions(duration_s=20.0, record=False))
    b = run_scenario(scn, RunOptions(duration_s=20.0, record=False))
    assert _figures(a) == _figures(b)


def test_start_outside_the_world_is_a_clear_error():
    scn = load_scenario("esric", ["team[1].start.x=500"])
    with pytest.raises(ScenarioError, match=r"team\[1\]\.start: \(500\.0, 8\.5\) is outside the world"):
        Mission(scn, RunOptions(record=False))


def test_cli_run_and_its_errors(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "esric", "--duration", "5", "--no-record", "--quiet", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["sim_s"] == pytest.approx(5.0, abs=0.05)
    assert main(["run", "moonbase", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'moonbase'" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
    assert main(["run", "esric", "--set", "planner.depth=zero", "--out", str(tmp_path / "y")]) == 2
    assert "planner.depth: expected a whole number" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["run", "esric", "--stop-at-coverage", "2"])
    assert e.value.code == 2
