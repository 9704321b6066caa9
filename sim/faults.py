"""Fault injection on sim time: robots die, weaken, lose charge or sight; links fail.

Each fault is a real change in the simulation, never a flag the autonomy can read:

* ``robot_death``: the robot stops (zero velocity goal), its autonomy halts and its radio
  goes silent;
* ``actuator_damage``: one leg's (or one side's wheels') torque limit is cut by
  ``severity`` in the compiled model, so the robot tracks worse and strains harder — its
  health estimate must notice from its own signals;
* ``battery_drop``: a sudden loss of ``severity`` of the charge;
* ``lidar_dropout`` / ``lidar_noise``: no returns, or 30× range noise, for ``duration_s``;
* ``partition`` / ``isolate``: links between groups (or to one robot) cut for a while;
* ``extra_delay`` / ``bandwidth_collapse`` / ``duplication``: link parameters degraded;
* ``blackout_storm``: the whole network flickers off and on;
* ``reboot``: the robot's task node restarts with an empty (or stale) database.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from autonomy.network import MC, SimNetwork

#: The one list of fault kinds (the scenario schema and the chaos nemesis read it), in a
#: fixed order (chaos draws from it): kind → what it acts on, ``"robot"`` or ``"network"``.
FAULT_KINDS: dict[str, str] = {
    "robot_death": "robot",
    "actuator_damage": "robot",
    "battery_drop": "robot",
    "lidar_dropout": "robot",
    "lidar_noise": "robot",
    "reboot": "robot",
    "partition": "network",
    "isolate": "network",
    "extra_delay": "network",
    "bandwidth_collapse": "network",
    "duplication": "network",
    "blackout_storm": "network",
}
#: Faults on one robot (``FaultSpec.robot`` names it; ``isolate`` names one too).
ROBOT_FAULTS: tuple[str, ...] = tuple(k for k, v in FAULT_KINDS.items() if v == "robot")
#: Faults on the network's links.
NETWORK_FAULTS: tuple[str, ...] = tuple(k for k, v in FAULT_KINDS.items() if v == "network")


def fault_names() -> list[str]:
    """Every fault kind, in :data:`FAULT_KINDS` order."""
    return list(FAULT_KINDS)


@dataclass
class ActiveFault:
    """A fault that has started and maybe ends."""

    kind: str
    start: float
    end: float | None
    robot: str | None = None
    detail: dict = field(default_factory=dict)


@dataclass
class LinkFaults:
    """Link-level faults in force, consulted by the network's link filter."""

    partitions: list[tuple[float, float, list[set[str]]]] = field(default_factory=list)
    isolated: list[tuple[float, float, str]] = field(default_factory=list)
    storms: list[tuple[float, float, list[tuple[float, float]]]] = field(default_factory=list)

    def allows(self, a: str, b: str, t: float) -> bool:
        """Whether faults leave the link a → b up at ``t``."""
        for s, e, groups in self.partitions:
            if s <= t < e and MC not in (a, b):
                ga = next((i for i, g in enumerate(groups) if a in g), -1)
                gb = next((i for i, g in enumerate(groups) if b in g), -1)
                if ga != gb:
                    return False
        for s, e, r in self.isolated:
            if s <= t < e and r in (a, b):
                return False
        for s, e, windows in self.storms:
            if s <= t < e and any(ws <= t < we for ws, we in windows):
                return False
        return True

    def last_heal(self) -> float:
        """Latest end of any link fault so far."""
        ends = [e for _, e, _ in self.partitions] + [e for _, e, _ in self.isolated]
        ends += [e for _, e, _ in self.storms]
        return max(ends, default=0.0)


def weaken_actuators(model: mujoco.MjModel, prefix: str, part: str, severity: float) -> list[int]:
    """Cut the torque limit of the actuators whose names start with ``prefix + part``.

    Position servos are ``kp·(target − q)`` clipped to the force range, so a lower limit is
    a weaker joint; velocity servos on wheels likewise. Returns the actuator ids changed.
    """
    ids = []
    for a in range(model.nu):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or ""
        if name.startswith(prefix) and part in name[len(prefix):]:
            model.actuator_forcerange[a] *= 1.0 - severity
            model.actuator_forcelimited[a] = 1
            ids.append(a)
    return ids


def storm_windows(rng: np.random.Generator, start: float, end: float) -> list[tuple[float, float]]:
    """Short random blackouts (2–10 s off, 3–20 s on) filling [start, end)."""
    out, t = [], start
    while t < end:
        off = float(rng.uniform(2.0, 10.0))
        out.append((t, min(t + off, end)))
        t += off + float(rng.uniform(3.0, 20.0))
    return out


class FaultInjector:
    """Starts and ends the scenario's faults at their sim times.

    Args:
        faults: The scenario's fault list (``missions.scenario.FaultSpec``-like objects).
        network: The simulated network (link faults act on it).
        rng: Randomness for storms.
        hooks: Callbacks into the mission for robot-level faults: ``kill(robot)``,
            ``damage(robot, severity)``, ``battery(robot, fraction)``,
            ``lidar(robot, mode or None)``, ``reboot(robot, wipe)``, ``log(text)``.
    """

    def __init__(self, faults, network: SimNetwork, rng: np.random.Generator,
                 hooks: dict[str, Callable]) -> None:
        self.pending = sorted(faults, key=lambda f: f.at_s)
        self.net = network
        self.rng = rng
        self.hooks = hooks
        self.links = LinkFaults()
        self.active: list[ActiveFault] = []
        self.history: list[dict] = []
        self._restore: list[tuple[float, Callable[[], None], str]] = []
        network.link_filter = self.links.allows

    def tick(self, now: float) -> None:
        """Start due faults and end expired ones."""
        while self.pending and self.pending[0].at_s <= now:
            self._start(self.pending.pop(0), now)
        keep = []
        for t_end, undo, text in self._restore:
            if t_end <= now:
                undo()
                self.hooks["log"](f"fault ends: {text}")
            else:
                keep.append((t_end, undo, text))
        self._restore = keep

    def _start(self, f, now: float) -> None:
        end = now + f.duration_s if f.duration_s else None
        text = f"{f.kind}" + (f" on {f.robot}" if f.robot else "") + (
            f" for {f.duration_s:.0f} s" if f.duration_s else "")
        self.history.append({"kind": f.kind, "at_s": now, "robot": f.robot,
                             "duration_s": f.duration_s, "severity": f.severity})
        self.hooks["log"](f"fault: {text}")
        h = self.hooks
        if f.kind == "robot_death":
            h["kill"](f.robot)
        elif f.kind == "actuator_damage":
            h["damage"](f.robot, f.severity)
        elif f.kind == "battery_drop":
            h["battery"](f.robot, f.severity)
        elif f.kind in ("lidar_dropout", "lidar_noise"):
            h["lidar"](f.robot, f.kind)
            self._restore.append((end or now + 60.0, lambda r=f.robot: h["lidar"](r, None), text))
        elif f.kind == "reboot":
            h["reboot"](f.robot, f.wipe)
        elif f.kind in ("partition", "isolate", "blackout_storm"):
            # The link filter reads these windows itself; the restore entry only logs the
            # heal, so the event log shows when the team could talk again.
            e = end or now + 60.0
            if f.kind == "partition":
                self.links.partitions.append((now, e, [set(g) for g in (f.groups or [])]))
            elif f.kind == "isolate":
                self.links.isolated.append((now, e, f.robot))
            else:
                self.links.storms.append((now, e, storm_windows(self.rng, now, e)))
            self._restore.append((e, lambda: None, text))
        elif f.kind in ("extra_delay", "bandwidth_collapse", "duplication"):
            self._degrade(f, now, end or now + 60.0, text)

    def _degrade(self, f, now: float, end: float, text: str) -> None:
        net = self.net
        saved = (net.robot_link, net.mc_link)

        def change(p):
            if f.kind == "extra_delay":
                return dataclasses.replace(p, latency_s=p.latency_s + 10.0 * f.severity)
            if f.kind == "bandwidth_collapse":
                return dataclasses.replace(p, bandwidth_Bps=p.bandwidth_Bps * (1 - f.severity) * 0.05)
            return dataclasses.replace(p, duplicate=max(p.duplicate, f.severity))

        net.robot_link, net.mc_link = change(net.robot_link), change(net.mc_link)
        net.refresh_links()

        def undo() -> None:
            net.robot_link, net.mc_link = saved
            net.refresh_links()

        self._restore.append((end, undo, text))

    @property
    def link_heal_times(self) -> list[float]:
        """When each link fault ended (or will end)."""
        ends = [e for _, e, _ in self.links.partitions] + [e for _, e, _ in self.links.isolated]
        ends += [e for _, e, _ in self.links.storms]
        ends += [t for t, _, text in self._restore]
        return ends
