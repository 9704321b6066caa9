"""Issue 12's health floors in physics: a leg with 60 % torque loss reads ≤ 0.7 within 30 s,
while the healthy robots beside it read healthy (≥ 0.9) for ≥ 95 % of the run; and the
handover (paper §2.5): with that damage on Spot, ANYmal maps more of what is mapped after it
than it does in the same run undamaged."""

from __future__ import annotations

import pytest

from missions.runner import Mission, RunOptions
from missions.scenario import FaultSpec, load_scenario

DAMAGE_S = 30.0  # Spot walks by then: standing still is not scored
END_S = DAMAGE_S + 31.0


@pytest.fixture(scope="module")
def damaged():
    scn = load_scenario("esric", ["seed=1"])
    scn = scn.model_copy(update={"faults": [
        FaultSpec(kind="actuator_damage", at_s=DAMAGE_S, robot="spot", severity=0.6)]})
    m = Mission(scn, RunOptions(duration_s=END_S, record=False))
    trace: list[tuple[float, float]] = []
    m.runner.every("health_trace", 1.0, lambda t: trace.append((t, m.robots[0].sim.health.health)),
                   phase=0.05)
    return m.run(), trace


def test_a_weakened_leg_reads_as_damage_within_30_s(damaged) -> None:
    _, trace = damaged
    before = [h for t, h in trace if t < DAMAGE_S]
    after = [h for t, h in trace if DAMAGE_S < t <= DAMAGE_S + 30.0]
    assert min(before) >= 0.9
    assert min(after) <= 0.7


def test_the_healthy_robots_beside_it_read_healthy(damaged) -> None:
    summary, _ = damaged
    for name in ("anymal", "husky"):
        r = summary["robots"][name]
        assert r["healthy_fraction"] >= 0.95, (name, r["healthy_fraction"])
    assert summary["robots"]["spot"]["healthy_fraction"] < 0.95


# The handover (paper §2.5), side by side: the same seed with and without the damage. The
# hurt Spot expects less of itself (autonomy.health.expected_performance): it walks slower
# and its paths cost it more, so ANYmal wins frontiers Spot would have taken.
HANDOVER_DAMAGE_S = 30.0
HANDOVER_END_S = 150.0


def _share_after(damage: bool) -> dict[str, float]:
    """Each robot's share of the arena cells first seen after ``HANDOVER_DAMAGE_S``."""
    scn = load_scenario("esric", ["seed=1"])
    faults = [FaultSpec(kind="actuator_damage", at_s=HANDOVER_DAMAGE_S, robot="spot",
                        severity=0.6)] if damage else []
    m = Mission(scn.model_copy(update={"faults": faults}),
                RunOptions(duration_s=HANDOVER_END_S, record=False))
    m.run()
    cov = m.coverage
    after = cov.arena_mask & (cov.first_seen_t >= HANDOVER_DAMAGE_S)
    n = max(int(after.sum()), 1)
    return {r.name: int((after & (cov.first_seen == i)).sum()) / n for i, r in enumerate(m.robots)}


@pytest.mark.slow
def test_anymal_takes_over_exploration_from_the_damaged_spot() -> None:
    healthy, hurt = _share_after(False), _share_after(True)
    assert hurt["anymal"] > healthy["anymal"] + 0.05, (healthy, hurt)
    assert hurt["spot"] < healthy["spot"], (healthy, hurt)
