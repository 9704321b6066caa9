"""Random fault schedules for ``fieldsim chaos`` (the nemesis), drawn from a seed.

Each seed draws a handful of faults over the mission: at most one robot death (never the
last explorer), partial damage, battery and lidar faults, and network faults (partitions,
isolation, delay, bandwidth collapse, duplication storms, blackout storms, reboots). Every
network fault has a duration, so the network always heals before the end and the checker
can measure convergence.
"""

from __future__ import annotations

from autonomy.seeding import stream
from missions.scenario import FaultSpec, Scenario
from robots.registry import capabilities
from sim.faults import NETWORK_FAULTS, ROBOT_FAULTS

#: The network faults the nemesis draws from (all of them, in ``sim.faults`` order).
NETWORK_KINDS = NETWORK_FAULTS
#: The robot faults it draws from; a death is drawn apart (at most one, never the last
#: explorer).
ROBOT_KINDS = tuple(k for k in ROBOT_FAULTS if k != "robot_death")


def _is_explorer(kind: str) -> bool:
    """Whether a robot kind is an explorer the nemesis may kill.

    An explorer explores and carries no arm: the arm robot (the husky) also explores, but
    its instruments are the only ones, so the nemesis never kills it.
    """
    cap = capabilities(kind)
    return "exploration" in cap.task_kinds and not cap.arm


def random_faults(scenario: Scenario, seed: int, duration_s: float) -> list[FaultSpec]:
    """A random fault schedule for one chaos run.

    Args:
        scenario: The mission (its team names the robots).
        seed: The chaos seed (independent of the mission's own seed stream).
        duration_s: Length of the run; faults start in its first 70 % and heal by 85 %.
    """
    rng = stream(seed, "chaos")
    names = [r.name for r in scenario.team]
    explorers = [r.name for r in scenario.team if _is_explorer(r.kind)]
    latest_end = 0.85 * duration_s
    faults: list[FaultSpec] = []

    def window(min_s: float, max_s: float) -> tuple[float, float]:
        at = float(rng.uniform(0.05, 0.7) * duration_s)
        dur = float(min(rng.uniform(min_s, max_s), max(latest_end - at, 1.0)))
        return round(at, 1), round(dur, 1)

    for kind in rng.choice(NETWORK_KINDS, size=int(rng.integers(2, 4)), replace=False):
        at, dur = window(20.0, 120.0)
        f = {"kind": str(kind), "at_s": at, "duration_s": dur}
        if kind == "partition":
            perm = list(rng.permutation(names))
            cut = int(rng.integers(1, len(perm)))
            f["groups"] = [perm[:cut], perm[cut:]]
        elif kind == "isolate":
            f["robot"] = str(rng.choice(names))
        else:
            f["severity"] = round(float(rng.uniform(0.3, 0.9)), 2)
        faults.append(FaultSpec(**f))
    for kind in rng.choice(ROBOT_KINDS, size=int(rng.integers(1, 3)), replace=False):
        at, dur = window(30.0, 120.0)
        f = {"kind": str(kind), "at_s": at, "robot": str(rng.choice(names))}
        if kind in ("lidar_dropout", "lidar_noise"):
            f["duration_s"] = dur
        f["severity"] = round(float(rng.uniform(0.3, 0.7)), 2)
        faults.append(FaultSpec(**f))
    if len(explorers) > 1 and rng.random() < 0.6:
        at = round(float(rng.uniform(0.1, 0.6) * duration_s), 1)
        faults.append(FaultSpec(kind="robot_death", at_s=at, robot=str(rng.choice(explorers))))
    return sorted(faults, key=lambda f: f.at_s)
