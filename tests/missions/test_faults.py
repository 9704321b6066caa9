"""Every robot-level fault kind in one short ESRIC physics run, each with its effect asserted.

The faults are staggered so that their effects can be told apart: ANYmal dies, Spot's left
front leg is weakened, the Husky loses battery, Spot's lidar drops out and the Husky's gets
noisy for a while, and the Husky reboots with an empty database. Link faults have their
own tests on the network (``tests/sim/test_link_faults.py``).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from autonomy.messages import ReportRequest
from missions.runner import Mission, RunOptions
from missions.scenario import FaultSpec, load_scenario

# ANYmal may turn in place for its first seconds (it did for ~3 s with its own lidar noise
# stream), so it dies at 6 s, after it has walked.
DEATH_S, DAMAGE_S, BATTERY_S = 6.0, 2.0, 6.0
DROPOUT = (12.0, 10.0)  # (start, duration) of Spot's lidar dropout
NOISE = (12.0, 10.0)  # the Husky's noise burst
REBOOT_S = 30.0
END_S = 50.0


@pytest.fixture(scope="module")
def faulted(tmp_path_factory):
    scn = load_scenario("esric")
    faults = [
        FaultSpec(kind="robot_death", at_s=DEATH_S, robot="anymal"),
        FaultSpec(kind="actuator_damage", at_s=DAMAGE_S, robot="spot", severity=0.6),
        FaultSpec(kind="battery_drop", at_s=BATTERY_S, robot="husky", severity=0.4),
        FaultSpec(kind="lidar_dropout", at_s=DROPOUT[0], robot="spot", duration_s=DROPOUT[1]),
        FaultSpec(kind="lidar_noise", at_s=NOISE[0], robot="husky", duration_s=NOISE[1]),
        FaultSpec(kind="reboot", at_s=REBOOT_S, robot="husky", wipe=True),
    ]
    scn = scn.model_copy(update={"faults": faults})
    m = Mission(scn, RunOptions(duration_s=END_S, record=False,
                                out_dir=tmp_path_factory.mktemp("faults")))
    spot_lf = [a for a in range(m.scene.model.nu)
               if (mujoco.mj_id2name(m.scene.model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or ""
                   ).startswith("spot/LF_")]
    before = m.scene.model.actuator_forcerange[spot_lf].copy()
    trace: list[dict] = []

    def sample(t: float) -> None:
        d = m.scene.data
        row = {"t": t}
        for r in m.robots:
            h = m.scene.robot(r.name)
            # Through the port, as the mission itself does (the ledger keeps what it drains).
            rep = m._pull(r, ReportRequest(tasks=True, maps=True))
            row[r.name] = {
                "xy": d.xpos[h.base_body, :2].copy(),
                "battery": r.sim.battery.charge,
                "health": r.sim.health.health,
                "tasks": len(rep.tasks),
                "observed": int(rep.observed_mask().sum()),
                "noise": r.sim.lidar.pattern.range_noise,
            }
        row["anymal_sent"] = sum(m.net.link_stats("anymal", p).sent for p in m.net.nodes
                                 if p != "anymal")
        row["mc_tasks"] = len(m.mc.db.tasks)
        trace.append(row)

    m.runner.every("test_trace", 0.5, sample, phase=0.05)
    summary = m.run()
    after = m.scene.model.actuator_forcerange[spot_lf].copy()
    return {"m": m, "trace": trace, "summary": summary, "before": before, "after": after}


def _at(trace: list[dict], t: float) -> dict:
    return min(trace, key=lambda row: abs(row["t"] - t))


def test_dead_robot_stops_and_falls_silent(faulted) -> None:
    tr = faulted["trace"]
    settle = DEATH_S + 3.0  # it stops trotting within a few strides
    rows = [row for row in tr if row["t"] >= settle]
    xy = np.array([row["anymal"]["xy"] for row in rows])
    # It stands where it died (walking, 43 s would take it metres away); another robot
    # brushing past may shove it a few decimetres, so the bound is not zero.
    assert np.linalg.norm(xy - xy[0], axis=1).max() < 1.0
    assert faulted["m"].scene.robot("anymal").controller._goal == (0.0, 0.0, 0.0)
    # Before death it was moving and talking; after it, not one frame more.
    moved = np.linalg.norm(_at(tr, DEATH_S - 0.5)["anymal"]["xy"] - tr[0]["anymal"]["xy"])
    assert moved > 0.3
    assert _at(tr, DEATH_S + 1.0)["anymal_sent"] == tr[-1]["anymal_sent"]
    assert _at(tr, DEATH_S - 0.5)["anymal_sent"] > 0
    assert "anymal" in faulted["m"].net.down


def test_actuator_damage_weakens_the_leg_in_physics(faulted) -> None:
    before, after = faulted["before"], faulted["after"]
    assert len(before) == 3  # hip abduction, hip flexion, knee
    np.testing.assert_allclose(after, before * 0.4, rtol=1e-6)
    # Spot keeps walking on the weakened leg (it is not a death).
    tr = faulted["trace"]
    late = np.linalg.norm(tr[-1]["spot"]["xy"] - _at(tr, DAMAGE_S + 5.0)["spot"]["xy"])
    assert late > 2.0


def test_battery_drop_takes_the_charge_at_once(faulted) -> None:
    tr = faulted["trace"]
    pre = _at(tr, BATTERY_S - 0.5)["husky"]["battery"]
    post = _at(tr, BATTERY_S + 0.5)["husky"]["battery"]
    assert pre - post == pytest.approx(0.4, abs=0.02)


def test_lidar_dropout_stops_mapping_and_it_resumes(faulted) -> None:
    tr = faulted["trace"]
    t0, dur = DROPOUT
    # The mapping lidar and the body cameras are both out: the own map stops growing
    # (after the last scan already taken is inserted), and grows again after.
    inside = [row["spot"]["observed"] for row in tr if t0 + 1.5 <= row["t"] <= t0 + dur]
    assert max(inside) == min(inside)
    grew = _at(tr, t0 + dur + 5.0)["spot"]["observed"] - _at(tr, t0 + dur)["spot"]["observed"]
    assert grew > 100


def test_lidar_noise_burst_raises_range_noise_for_its_duration(faulted) -> None:
    tr = faulted["trace"]
    t0, dur = NOISE
    base = tr[0]["husky"]["noise"]
    assert _at(tr, t0 + 0.5 * dur)["husky"]["noise"] >= base * 30
    # Faults start and end on mission control's 1 Hz tick: within a second of schedule.
    assert _at(tr, t0 + dur + 1.5)["husky"]["noise"] == base
    assert _at(tr, t0 + 0.5 * dur)["spot"]["noise"] == tr[0]["spot"]["noise"]


def test_reboot_wipes_the_database_and_sync_refills_it(faulted) -> None:
    tr = faulted["trace"]
    pre = _at(tr, REBOOT_S - 0.5)
    post = _at(tr, REBOOT_S + 0.5)
    assert pre["husky"]["tasks"] >= 30  # the rough ground grid at least
    assert post["husky"]["tasks"] < 0.5 * pre["husky"]["tasks"]
    # Within the run's remaining 20 s it has learned every task mission control holds.
    assert tr[-1]["husky"]["tasks"] >= tr[-1]["mc_tasks"]


def test_faults_are_logged_and_nothing_is_lost(faulted) -> None:
    s = faulted["summary"]
    kinds = [f["kind"] for f in s["faults"]]
    assert sorted(kinds) == sorted(["robot_death", "actuator_damage", "battery_drop",
                                    "lidar_dropout", "lidar_noise", "reboot"])
    rel = s["reliability"]
    assert rel["lost"] == 0 and rel["double_owned"] == 0 and rel["regressed"] == 0
    texts = [text for _, kind, text in faulted["m"].events if kind == "fault"]
    assert any("weakened by 60%" in t for t in texts)
    assert any(t.startswith("fault ends: lidar_dropout") for t in texts)
    assert math.isfinite(s["robots"]["spot"]["battery_min"])


def test_a_physics_blow_up_ends_the_run_with_its_summary(tmp_path) -> None:
    m = Mission(load_scenario("esric"), RunOptions(duration_s=5.0, record=False, out_dir=tmp_path))
    spot = m.scene.robot("spot")

    def blow_up(t: float) -> None:
        if t >= 1.0:
            m.scene.data.qvel[spot.qvel_adr] = 1e12

    m.runner.every("blow_up", 0.5, blow_up)
    s = m.run()
    bad = s["physics_diverged"]
    assert bad is not None and bad["robot"] == "spot" and 1.0 <= bad["t_s"] < 1.5
    assert s["sim_s"] < 2.0  # stopped there, not reset to 0 and run on
    assert any("physics diverged" in text for _, kind, text in m.events if kind == "fault")


def test_area_shares_after_the_first_fault_count_only_what_was_mapped_after_it(faulted) -> None:
    s = faulted["summary"]
    m = faulted["m"]
    robots = s["robots"]
    after = [robots[r.name]["area_share_after_fault"] for r in m.robots]
    assert all(a is not None for a in after)
    assert sum(after) == pytest.approx(1.0, abs=1e-3)  # every cell mapped after it, once
    # ANYmal died at 6 s, right after the first fault (2 s): it mapped little after it, and
    # less of the after-fault area than of the whole run's.
    anymal = robots["anymal"]
    assert anymal["area_share_after_fault"] < max(after)
    cov = m.coverage
    seen = cov.first_seen >= 0
    assert np.isfinite(cov.first_seen_t[seen]).all() and np.isnan(cov.first_seen_t[~seen]).all()
    assert cov.first_seen_t[seen].max() <= END_S + 1e-6



def test_the_summary_says_how_long_a_damaged_robot_read_healthy(faulted) -> None:
    spot = faulted["summary"]["robots"]["spot"]
    assert spot["health_min"] < 0.9
    assert spot["healthy_fraction"] is not None and spot["healthy_fraction"] < 1.0
