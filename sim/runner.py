"""The physics loop: fixed physics, control and observation rates on sim time.

Only this module calls ``mj_step``. Everything else happens in periodic jobs that the loop
runs when sim time reaches them, in a fixed order, so a run is the same whatever the
machine's speed. The wall clock is read only to report where the time went.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco

from sim.scene import Scene

CONTROL_HZ = 100.0


class PhysicsDiverged(RuntimeError):
    """The physics state blew up (NaN/inf/huge accelerations).

    MuJoCo would by default reset the whole state to the model's initial pose and go on —
    every robot back at its start, sim time back to 0, silently. The loop turns that off
    and stops with this error instead, naming where it happened.

    Attributes:
        time: Sim time of the step that diverged, seconds.
        dof: The index MuJoCo flagged in ``what``.
        robot: The robot that owns it (None: not a robot's).
        what: Which array went bad: ``qpos``, ``qvel``, ``qacc`` or ``ctrl``.
    """

    def __init__(self, time_s: float, dof: int, robot: str | None, what: str = "qacc") -> None:
        self.time = time_s
        self.dof = dof
        self.robot = robot
        self.what = what
        where = f"robot {robot!r}" if robot else "the scene"
        super().__init__(f"physics diverged at sim time {time_s:.2f} s in {where} "
                         f"(bad {what}[{dof}])")


@dataclass
class Job:
    """A periodic job on sim time.

    Attributes:
        name: Shown in timing reports; jobs of one name share one timer.
        period: Seconds of sim time between calls (a multiple of the control period).
        fn: Called with the sim time.
        next_t: Sim time of the next call.
    """

    name: str
    period: float
    fn: Callable[[float], None]
    next_t: float = 0.0


@dataclass
class WallTimers:
    """Wall-clock seconds spent per category (reporting only, never logic)."""

    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))

    def fractions(self) -> dict[str, float]:
        """Each category's share of the total."""
        total = sum(self.seconds.values()) or 1.0
        return {k: v / total for k, v in sorted(self.seconds.items())}


class Runner:
    """Steps a scene: controllers at ``control_hz``, physics in between, jobs on their periods.

    Args:
        scene: The compiled scene.
        control_hz: Rate of the locomotion controllers.
    """

    def __init__(self, scene: Scene, control_hz: float = CONTROL_HZ) -> None:
        self.scene = scene
        dt = scene.model.opt.timestep
        self.substeps = max(1, int(round(1.0 / (control_hz * dt))))
        self.control_dt = self.substeps * dt
        self.jobs: list[Job] = []
        self.timers = WallTimers()
        self.stopped = False
        scene.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        W = mujoco.mjtWarning
        self._bad = {W.mjWARN_BADQPOS: "qpos", W.mjWARN_BADQVEL: "qvel",
                     W.mjWARN_BADQACC: "qacc", W.mjWARN_BADCTRL: "ctrl"}
        self._bad_seen = {k: int(scene.data.warning[k].number) for k in self._bad}
        self._bind_warnings(scene.data)

    def _bind_warnings(self, data: mujoco.MjData) -> None:
        # The warning records of ``data`` (live views: reading one costs a fifth of
        # indexing ``data.warning`` anew, and the loop reads four every tick).
        self._warn_data = data
        self._warn = [(data.warning[k], k, what) for k, what in self._bad.items()]

    @property
    def time(self) -> float:
        """Current sim time, seconds."""
        return float(self.scene.data.time)

    def every(self, name: str, period: float, fn: Callable[[float], None], phase: float = 0.0) -> Job:
        """Run ``fn(t)`` every ``period`` seconds of sim time, starting at ``phase``."""
        job = Job(name, max(period, self.control_dt), fn, self.time + phase)
        self.jobs.append(job)
        return job

    def stop(self) -> None:
        """Ask the loop to end after the current tick."""
        self.stopped = True

    def tick(self) -> None:
        """One control period: due jobs, then controllers, then physics."""
        m, d = self.scene.model, self.scene.data
        timers = self.timers.seconds
        now = float(d.time)
        for job in self.jobs:
            # Small epsilon: sim time is a sum of float steps.
            if now + 1e-9 >= job.next_t:
                t0 = time.perf_counter()
                job.fn(now)
                timers[job.name] += time.perf_counter() - t0
                job.next_t += job.period
        t0 = time.perf_counter()
        for r in self.scene.robots:
            if r.controller is not None:
                r.controller.step(m, d)
        t1 = time.perf_counter()
        mujoco.mj_step(m, d, self.substeps)
        t2 = time.perf_counter()
        timers["control"] += t1 - t0
        timers["physics"] += t2 - t1
        if d is not self._warn_data:
            self._bind_warnings(d)
        for w, kind, what in self._warn:
            if w.number != self._bad_seen[kind]:
                self._bad_seen[kind] = int(w.number)
                self.stopped = True
                i = int(w.lastinfo)
                raise PhysicsDiverged(now, i, self._owner(what, i), what)

    def _owner(self, what: str, index: int) -> str | None:
        """The robot that owns entry ``index`` of ``qpos``, ``qvel``/``qacc`` or ``ctrl``."""
        if what == "ctrl":
            name = mujoco.mj_id2name(self.scene.model, mujoco.mjtObj.mjOBJ_ACTUATOR, index) or ""
            return next((r.name for r in self.scene.robots if name.startswith(r.prefix)), None)
        key = (lambda r: r.qpos_adr) if what == "qpos" else (lambda r: r.qvel_adr)
        owner = None
        for r in sorted(self.scene.robots, key=key):
            if index >= key(r):
                owner = r.name
        return owner

    def run(self, duration: float, progress: Callable[[float], None] | None = None) -> float:
        """Run for ``duration`` seconds of sim time (or until :meth:`stop`).

        Returns:
            Wall seconds the run took.
        """
        start = time.perf_counter()
        end_t = self.time + duration - 1e-9
        self.stopped = False
        next_progress = self.time
        while self.time < end_t and not self.stopped:
            self.tick()
            if progress is not None and self.time >= next_progress:
                progress(self.time)
                next_progress += 1.0
        return time.perf_counter() - start
