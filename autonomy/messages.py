"""The agent's port: the three typed messages between a robot's body and its autonomy.

A robot's autonomy (:class:`autonomy.agent.RobotAgent`) talks to whatever carries it — the
simulator, a second process, a real robot — through these messages only:

* :class:`Observation` in: what the robot's own sensors and instruments said this tick;
* :class:`Command` out: the velocity goal and typed requests (an image, an instrument
  reading, an arm pose, docking);
* :class:`AgentReport` out, on request (:class:`ReportRequest`): what an evaluation needs
  to know of the robot's mind — tasks it created and completed, its executions, events, its
  plan with each step's utility terms, a digest of its map and, when asked, a snapshot of
  its task database for the invariant checker.

Results of requests come back typed in the next observation (:class:`ImageResult`,
:class:`RockComposition`, :class:`GroundSample`).

Every message is a frozen-or-plain dataclass of numbers, strings, bytes, numpy arrays,
tuples, dicts and other port types, so :func:`to_wire` / :func:`from_wire` carry it across a
process boundary unchanged (the codec signs it as a ``PORT`` frame:
:meth:`autonomy.codec.Codec.encode_port`). Nothing here imports MuJoCo or Rerun.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autonomy.tasks import Stage, Task

# ---------------------------------------------------------------------- requests and results


@dataclass(frozen=True)
class ImageRequest:
    """Take an image of ``target`` with the robot's context camera.

    The camera frame: the image is rendered from the robot's camera mount (its
    ``Capabilities.camera``) looking at ``target``'s ground point raised 0.2 m, so the
    rock and its surroundings fill the frame (one definition, in the simulator's
    ``RobotSim``).
    """

    id: int
    target: tuple[float, float, float]


@dataclass(frozen=True)
class InstrumentRequest:
    """Read an instrument at ``target``: ``xrf_rock`` (a rock's composition) or
    ``xrf_ground`` (the soil's titanium-oxide mass fraction)."""

    id: int
    instrument: str
    target: tuple[float, float, float]


Request = ImageRequest | InstrumentRequest


@dataclass(frozen=True)
class ArmPose:
    """Move the arm to a named pose (``stowed``, ``grind``, ``closeup``), aiming at the
    surface (a rock's top, else the ground) under ``point`` = (x, y) when given."""

    pose: str
    point: tuple[float, float] | None = None


@dataclass(frozen=True)
class ImageResult:
    """An encoded image (PNG bytes; empty when no camera could render)."""

    id: int
    data: bytes = b""


@dataclass(frozen=True)
class RockComposition:
    """A rock's composition, mass fractions by oxide."""

    id: int
    composition: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class GroundSample:
    """The soil's titanium-oxide mass fraction."""

    id: int
    tio2: float = 0.0


Result = ImageResult | RockComposition | GroundSample


# ---------------------------------------------------------------------- observation / command


@dataclass
class Observation:
    """What the robot's own sensors and instruments tell its autonomy this tick.

    Attributes:
        now: Sim time.
        x: Position x (odometry / localization), metres.
        y: Position y, metres.
        yaw: Heading, radians.
        speed: Achieved planar speed, m/s.
        battery: Charge fraction.
        health: Assessed health in [0, 1] (what the robot plans with, autonomy.health).
        scan_points: World-frame lidar points since the last tick (N, 3), or None.
        sensor_origin: Lidar origin of that scan, (3,).
        arm_reached: Whether the arm has reached its last commanded pose.
        results: Results of earlier requests, by request id.
        movers: Lidar returns from moving things (other robots) near the robot, (N, 2).
        tracks: Other robots the obstacle-avoidance perception tracks now, rows (x, y, vx,
            vy) in the world frame; None without such a tracker (decisions only).
        link: What the radio reports of its link to mission control, quality in [0, 1]
            (0: none); None on a robot whose radio reports nothing (indoor missions only).
        dose: The dosimeter's (counts, counting time in s) since the last decision's
            observation; None without a dosimeter.
        ground_labels: The terrain classifier's ground type per scan point (N,) int8, -1
            for a point that is not ground (:mod:`autonomy.ground_classifier`), or None.
    """

    now: float
    x: float
    y: float
    yaw: float
    speed: float = 0.0
    battery: float = 1.0
    health: float = 1.0
    scan_points: np.ndarray | None = None
    sensor_origin: np.ndarray | None = None
    arm_reached: bool = True
    results: dict[int, Result] = field(default_factory=dict)
    movers: np.ndarray | None = None
    tracks: np.ndarray | None = None
    link: float | None = None
    dose: tuple[int, float] | None = None
    ground_labels: np.ndarray | None = None


@dataclass
class Command:
    """What the agent asks of its robot until the next one.

    Attributes:
        vx: Forward velocity goal, m/s.
        vy: Lateral velocity goal, m/s.
        wz: Yaw-rate goal, rad/s.
        arm: An arm pose, or None to leave the arm where it is.
        requests: Image and instrument requests.
        charging: Whether it is docked and charging.
    """

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0
    arm: ArmPose | None = None
    requests: list[Request] = field(default_factory=list)
    charging: bool = False


# ---------------------------------------------------------------------- report


@dataclass(frozen=True)
class Event:
    """Something worth a line in the mission log."""

    time: float
    robot: str
    kind: str
    text: str


@dataclass(frozen=True)
class PlanStep:
    """One step of the robot's latest plan (paper Alg. 1), with its utility terms.

    Attributes:
        task_id: The planned task.
        utility: Its utility at the estimated state the robot will be in (paper Eq. 1).
        selection_optimality: Utility minus the best utility another robot bid (Eq. 2).
        terms: The weighted terms of the utility by name (``type``, ``path``, ``battery``,
            ``health``), empty where the planner does not report them.
    """

    task_id: str
    utility: float
    selection_optimality: float
    terms: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class MapLayers:
    """A robot's own elevation and traversability map (for a recording, on request).

    Attributes:
        version: The map's version (grows with every change; equal versions, same map).
        origin: World (x, y) of cell (0, 0)'s corner.
        resolution: Cell size (m).
        elevation: (ny, nx) float32 elevation (m), NaN where unobserved; rows are y.
        traversability: (ny, nx) uint8: 0 unobserved, 1 traversable, 2 traversable at a cost
            (cost ≥ 1.5, slope, steps or roughness), 3 obstacle.
    """

    version: int
    origin: tuple[float, float]
    resolution: float
    elevation: np.ndarray
    traversability: np.ndarray


@dataclass(frozen=True)
class Candidates:
    """The candidate tasks of the robot's latest plan (paper Fig. 3), at depth 1.

    Each array is per candidate. The terms are the weighted utility terms at the state the
    robot planned from, with the straight-line path length (the bound the planner's filter
    ranks by; the plan's own steps carry their exact terms in :class:`PlanStep`).

    Attributes:
        time: Sim time of the plan.
        task_ids: The candidates.
        xy: (N, 2) positions.
        type, path, battery, health, total: Weighted terms and their sum.
        bid: The best bid of another robot on each (−inf: none), what Eq. 2 subtracts.
    """

    time: float
    task_ids: tuple[str, ...]
    xy: np.ndarray
    type: np.ndarray
    path: np.ndarray
    battery: np.ndarray
    health: np.ndarray
    total: np.ndarray
    bid: np.ndarray


@dataclass(frozen=True)
class Closeup:
    """A close-up image the robot took during a task (a rock analysis's Capture step)."""

    time: float
    task_id: str
    data: bytes


@dataclass(frozen=True)
class ReportRequest:
    """Which optional parts an :class:`AgentReport` carries.

    Attributes:
        tasks: A snapshot of the whole task database (the checker's view of the replica).
        task_ids: The current state of just these tasks (cheap, for frequent checks).
        maps: The map digest (observed cells of the own map).
        merged: The observed cells of the robot's merged view of the team's maps.
        layers: Its own elevation and traversability map (:class:`MapLayers`).
        candidates: The latest plan's candidates with their utility terms.
        closeups: The close-up images taken since the last report that asked.
    """

    tasks: bool = False
    task_ids: tuple[str, ...] = ()
    maps: bool = False
    merged: bool = False
    layers: bool = False
    candidates: bool = False
    closeups: bool = False


@dataclass
class AgentReport:
    """What the robot's autonomy tells an evaluation about itself.

    The lists of creations, completions, executions, events and science results hold what
    is new since the previous report; the rest is the state now.

    Attributes:
        robot: Its id.
        time: Sim time of its last observation.
        alive: False once the robot is lost.
        created: Ids of the tasks it created (its own writes, never what it received).
        completed: (time, task id, kind) of the tasks it completed.
        executions: (task id, start, end) of work at tasks (arrival to end).
        events: Log lines.
        ground_samples: (x, y, TiO2) measured.
        analysed_rocks: (task id, composition) of analysed rocks.
        executing: The task it is working at (arrived and busy), or None.
        plan: Its latest plan, step by step.
        path: The path it follows (N, 2), or None.
        map_bytes_sent: Map-tile bytes sent so far.
        rejected: Rejected frames and payloads so far, by reason.
        explorer: Whether it turns frontiers into exploration tasks.
        tasks: Snapshot of its task database (when requested).
        task_states: The requested tasks' states (those it knows).
        observed: Observed cells of its own map, bit-packed (when requested).
        observed_shape: Shape of the unpacked map.
        merged_observed: Observed cells of its merged view, bit-packed (when requested).
        layers: Its own elevation and traversability map (when requested).
        candidates: The latest plan's candidates and their terms (when requested; None
            when the planner reports none).
        closeups: Close-up images since the last report that asked (when requested).
    """

    robot: str
    time: float
    alive: bool = True
    created: tuple[str, ...] = ()
    completed: tuple[tuple[float, str, str], ...] = ()
    executions: tuple[tuple[str, float, float], ...] = ()
    events: tuple[Event, ...] = ()
    ground_samples: tuple[tuple[float, float, float], ...] = ()
    analysed_rocks: tuple[tuple[str, dict], ...] = ()
    executing: str | None = None
    plan: tuple[PlanStep, ...] = ()
    path: np.ndarray | None = None
    map_bytes_sent: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    explorer: bool = False
    tasks: tuple[Task, ...] | None = None
    task_states: tuple[Task, ...] = ()
    observed: np.ndarray | None = None
    observed_shape: tuple[int, int] | None = None
    merged_observed: np.ndarray | None = None
    layers: MapLayers | None = None
    candidates: Candidates | None = None
    closeups: tuple[Closeup, ...] = ()

    #: The parts that hold what is new since the previous report (the rest is state now).
    NEWS = ("created", "completed", "executions", "events", "ground_samples", "analysed_rocks",
            "closeups")

    def after(self, earlier: AgentReport) -> AgentReport:
        """This report with the news of an ``earlier`` one that never reached its reader."""
        return dataclasses.replace(
            self, **{f: tuple(getattr(earlier, f)) + tuple(getattr(self, f)) for f in self.NEWS})

    def observed_mask(self) -> np.ndarray | None:
        """The own map's observed cells as a boolean grid (None when not in the report)."""
        return self._unpack(self.observed)

    def merged_mask(self) -> np.ndarray | None:
        """The merged view's observed cells as a boolean grid (None when not in the report)."""
        return self._unpack(self.merged_observed)

    def _unpack(self, bits: np.ndarray | None) -> np.ndarray | None:
        if bits is None or self.observed_shape is None:
            return None
        n = self.observed_shape[0] * self.observed_shape[1]
        return np.unpackbits(bits, count=n).astype(bool).reshape(self.observed_shape)


# ---------------------------------------------------------------------- wire form

#: Every type the wire form can carry, by name (the tag in the JSON head).
PORT_TYPES: dict[str, type] = {
    c.__name__: c
    for c in (ImageRequest, InstrumentRequest, ArmPose, ImageResult, RockComposition,
              GroundSample, Observation, Command, Event, PlanStep, ReportRequest, AgentReport,
              MapLayers, Candidates, Closeup, Task)
}
_ENUMS: dict[str, type[enum.Enum]] = {"Stage": Stage}
_LEN = struct.Struct("!I")


class WireError(ValueError):
    """A port message that cannot be decoded (malformed, or a type not in the port)."""


def to_wire(obj: Any) -> bytes:
    """Encode a port message: a JSON head with numpy arrays and bytes as trailing blobs."""
    blobs: list[bytes] = []

    def enc(v: Any) -> Any:
        if isinstance(v, enum.Enum):
            return {"__e": type(v).__name__, "v": v.value}
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            name = type(v).__name__
            if name not in PORT_TYPES:
                raise WireError(f"{name} is not a port type")
            return {"__t": name, **{f.name: enc(getattr(v, f.name)) for f in dataclasses.fields(v)}}
        if isinstance(v, np.ndarray):
            blobs.append(np.ascontiguousarray(v).tobytes())
            return {"__a": len(blobs) - 1, "dtype": v.dtype.str, "shape": list(v.shape)}
        if isinstance(v, bytes | bytearray):
            blobs.append(bytes(v))
            return {"__b": len(blobs) - 1}
        if isinstance(v, float):
            return v if math.isfinite(v) else {"__f": repr(v)}
        if isinstance(v, np.floating | np.integer | np.bool_):
            return enc(v.item())
        if isinstance(v, tuple):
            return {"__u": [enc(x) for x in v]}
        if isinstance(v, list):
            return [enc(x) for x in v]
        if isinstance(v, dict):
            # Keys keep their type (request ids are ints): pairs, not a JSON object.
            return {"__d": [[enc(k), enc(x)] for k, x in v.items()]}
        if v is None or isinstance(v, bool | int | str):
            return v
        raise WireError(f"cannot encode a {type(v).__name__}")

    head = json.dumps(enc(obj), separators=(",", ":")).encode()
    return _LEN.pack(len(head)) + head + b"".join(_LEN.pack(len(b)) + b for b in blobs)


def from_wire(data: bytes) -> Any:
    """Decode what :func:`to_wire` made.

    Raises:
        WireError: Malformed data or a type that is not part of the port.
    """
    try:
        (n,) = _LEN.unpack_from(data, 0)
        head = json.loads(data[4: 4 + n])
        blobs = []
        off = 4 + n
        while off < len(data):
            (m,) = _LEN.unpack_from(data, off)
            if off + 4 + m > len(data):
                raise WireError("truncated blob")
            blobs.append(data[off + 4: off + 4 + m])
            off += 4 + m
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        raise WireError(f"malformed port message: {exc}") from None

    def dec(v: Any) -> Any:
        if isinstance(v, list):
            return [dec(x) for x in v]
        if not isinstance(v, dict):
            return v
        if "__t" in v:
            cls = PORT_TYPES.get(v["__t"])
            if cls is None:
                raise WireError(f"unknown port type {v['__t']!r}")
            kw = {k: dec(x) for k, x in v.items() if k != "__t"}
            try:
                return cls(**kw)
            except TypeError as exc:
                raise WireError(f"bad {v['__t']}: {exc}") from None
        if "__a" in v:
            try:
                raw = blobs[v["__a"]]
                return np.frombuffer(raw, dtype=np.dtype(v["dtype"])).reshape(v["shape"]).copy()
            except (IndexError, ValueError, TypeError) as exc:
                raise WireError(f"bad array: {exc}") from None
        if "__b" in v:
            try:
                return bytes(blobs[v["__b"]])
            except IndexError:
                raise WireError("missing blob") from None
        if "__e" in v:
            cls = _ENUMS.get(v["__e"])
            if cls is None:
                raise WireError(f"unknown enum {v['__e']!r}")
            return cls(v["v"])
        if "__f" in v:
            return float(v["__f"])
        if "__u" in v:
            return tuple(dec(x) for x in v["__u"])
        if "__d" in v:
            return {_hashable(dec(k)): dec(x) for k, x in v["__d"]}
        raise WireError("untagged mapping in a port message")

    try:
        return dec(head)
    except WireError:
        raise
    except (KeyError, ValueError, TypeError, IndexError, AttributeError) as exc:
        raise WireError(f"malformed port message: {exc!r}") from None


def _hashable(k: Any) -> Any:
    return tuple(k) if isinstance(k, list) else k
