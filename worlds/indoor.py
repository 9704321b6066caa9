"""An indoor world from a floor plan: rooms, doorways, walls, equipment, thresholds, ramps.

A floor plan (the scenario's ``floor_plan:``) is a set of named, axis-aligned rooms that may
share edges but not overlap, doorways cut into their edges, equipment along the walls
(pipe racks, panels — panels carry a ``valves:`` list that is validated here and used by
the manipulation work), small floor features (door thresholds, cable ramps), the radiation
sources and the radio's figures. :func:`build_indoor` turns it into a
:class:`~worlds.terrain.World`:

* the floor is a flat heightfield with the thresholds and cable ramps raised in it (a few
  centimetres, walkable);
* walls are the union of the rooms' edges, each edge line merged once and cut at its
  doorways, then thickened into boxes (:class:`~worlds.terrain.Structure`): MuJoCo
  collides with them and the lidar hits them analytically (``sim/lidar.py`` ray-boxes
  every structure), so the elevation map marks them as obstacles (hits metres above a flat
  floor are steps far beyond the 0.15 m limit). Pipe racks and panels stand on the floor
  (no overhangs), so the 2.5-D elevation map stays right about them.

Every rule is checked when the scenario loads, with a one-line error naming the field:
overlapping rooms, a doorway that is not on a wall, a panel beyond its wall or across a
doorway, a valve outside its panel, a source or start outside every room.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from worlds.terrain import HeightGrid, ScalarField, Structure, World

#: Two coordinates closer than this are the same line (m).
EPS = 1e-6
Side = Literal["north", "south", "east", "west"]
PosF = Annotated[float, Field(gt=0)]
NonNegF = Annotated[float, Field(ge=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True, allow_inf_nan=False)


class Room(_Strict):
    """An axis-aligned room: ``(x, y)`` its south-west corner, ``w`` along x, ``h`` along y.

    ``kind`` is descriptive (``entry``, ``corridor``, ``reactor_hall``, ``room``);
    ``dead_zone`` rooms have no radio link at all while a robot is inside (shielded).
    """

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    x: float
    y: float
    w: PosF
    h: PosF
    kind: Literal["entry", "corridor", "reactor_hall", "room"] = "room"
    dead_zone: bool = False

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax)."""
        return (self.x, self.y, self.x + self.w, self.y + self.h)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside, at least ``margin`` from the edges."""
        x0, y0, x1, y1 = self.bounds
        return x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin

    def wall(self, side: Side) -> tuple[str, float, float, float]:
        """The edge on ``side`` as (axis of the line, its coordinate, start, end)."""
        x0, y0, x1, y1 = self.bounds
        return {"south": ("h", y0, x0, x1), "north": ("h", y1, x0, x1),
                "west": ("v", x0, y0, y1), "east": ("v", x1, y0, y1)}[side]


class Doorway(_Strict):
    """An opening of ``width_m`` centred at ``(x, y)`` on a wall; ``threshold_m`` is the
    height of the sill strip across it (0: none). The path planner keeps 0.45 m from
    obstacles and maps at 0.2 m, so an opening narrower than ~2.2 m is closed to it
    (plant doors for vehicles are 2–3 m)."""

    x: float
    y: float
    width_m: PosF = 2.4
    threshold_m: Annotated[float, Field(ge=0, le=0.05)] = 0.02


class Valve(_Strict):
    """A fixture on a panel: ``at_m`` along the panel from its wall-start end (the same
    direction as the panel's own ``at_m``), ``height_m`` of its centre above the floor.

    ``kind``: ``handwheel`` (a gate valve, ``turns`` full turns to close against
    ``torque_nm`` of running torque), ``ball`` (a quarter-turn valve: ``turns`` 0.25 unless
    given) or ``button`` (a push button; turns and torque do not apply). Unset figures are
    those of :mod:`worlds.valves` (a 1/2" gate valve: 4 turns, 6 N m).
    """

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    at_m: NonNegF
    height_m: PosF = 0.8
    kind: Literal["handwheel", "ball", "button"] = "handwheel"
    turns: PosF | None = None
    torque_nm: PosF | None = None

    def figures(self) -> tuple[float, float]:
        """(turns, running torque N m) of a valve, defaults filled in."""
        from worlds import valves as V

        turns = self.turns if self.turns is not None else (0.25 if self.kind == "ball"
                                                             else V.TURNS)
        return float(turns), float(self.torque_nm if self.torque_nm is not None
                                   else V.RUN_TORQUE)


class Panel(_Strict):
    """A control panel against a room's wall: ``at_m`` (its centre) from the wall's start
    corner (south-west end), ``width_m`` wide, ``height_m`` tall, ``depth_m`` deep."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    room: str
    wall: Side
    at_m: NonNegF
    width_m: PosF = 1.0
    height_m: PosF = 1.6
    depth_m: PosF = 0.25
    valves: list[Valve] = Field(default_factory=list)


class PipeRack(_Strict):
    """Pipes along a room's wall from ``from_m`` to ``to_m`` (from the wall's start
    corner), on a rack standing on the floor (no overhang)."""

    room: str
    wall: Side
    from_m: NonNegF
    to_m: PosF
    height_m: PosF = 0.8
    depth_m: PosF = 0.35


class Ramp(_Strict):
    """A cable ramp (protector) centred at ``(x, y)``: ``length_m`` along ``axis``,
    ``width_m`` across it, ``height_m`` at its crest (a tent profile)."""

    x: float
    y: float
    axis: Literal["x", "y"] = "y"
    length_m: PosF = 2.0
    width_m: PosF = 0.4
    height_m: Annotated[float, Field(gt=0, le=0.06)] = 0.04


class Source(_Strict):
    """A radioactive point source: ``activity_mbq`` of ``isotope`` at ``(x, y, z)``."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    x: float
    y: float
    z: NonNegF = 0.5
    isotope: Literal["cs137", "co60"] = "cs137"
    activity_mbq: PosF = 1000.0


class RadioSpec(_Strict):
    """The radio's link budget (docs: research-wave2 §E; defaults in ``sim/radio.py``).

    ``mc_rooms``: rooms from which mission control is reachable (its access point stands
    in the entry hall); empty: the rooms of kind ``entry``.
    """

    tx_power_dbm: float = 20.0
    sensitivity_dbm: float = -82.0
    frequency_mhz: PosF = 2400.0
    distance_exponent: PosF = 30.0
    wall_db: NonNegF = 12.0
    shadow_margin_db: NonNegF = 20.0
    mc_rooms: list[str] = Field(default_factory=list)


class FloorPlan(_Strict):
    """A building's floor plan; validated whole (see the module docstring)."""

    wall_thickness_m: Annotated[float, Field(gt=0.05, le=2.0)] = 0.3
    wall_height_m: Annotated[float, Field(gt=0.5, le=10.0)] = 2.5
    margin_m: Annotated[float, Field(ge=1.0, le=20.0)] = 1.5
    rooms: Annotated[list[Room], Field(min_length=1)]
    doorways: list[Doorway] = Field(default_factory=list)
    panels: list[Panel] = Field(default_factory=list)
    pipes: list[PipeRack] = Field(default_factory=list)
    ramps: list[Ramp] = Field(default_factory=list)
    sources: list[Source] = Field(default_factory=list)
    radio: RadioSpec = RadioSpec()

    @model_validator(mode="after")
    def _geometry(self) -> FloorPlan:
        check_plan(self)
        return self

    def room(self, name: str) -> Room:
        """The room called ``name``."""
        for r in self.rooms:
            if r.name == name:
                return r
        raise KeyError(name)

    def room_at(self, x: float, y: float) -> Room | None:
        """The room whose inside holds (x, y) (walls' half-thickness excluded), or None."""
        m = self.wall_thickness_m / 2
        for r in self.rooms:
            if r.contains(x, y, m):
                return r
        return None

    def mc_rooms(self) -> list[str]:
        """Rooms with a mission-control link."""
        return list(self.radio.mc_rooms) or [r.name for r in self.rooms if r.kind == "entry"]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Outer bounds of the rooms (xmin, ymin, xmax, ymax)."""
        b = np.array([r.bounds for r in self.rooms])
        return (float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()),
                float(b[:, 3].max()))


# ---------------------------------------------------------------------- validation


def _on_wall(plan: FloorPlan, x: float, y: float) -> list[tuple[Room, Side]]:
    """The room edges that pass through (x, y)."""
    out = []
    for r in plan.rooms:
        for side in ("south", "north", "west", "east"):
            axis, c, lo, hi = r.wall(side)  # type: ignore[arg-type]
            u, v = (x, y) if axis == "h" else (y, x)
            if abs(v - c) < 1e-3 and lo - EPS <= u <= hi + EPS:
                out.append((r, side))
    return out


def check_plan(plan: FloorPlan) -> None:
    """Check a floor plan's geometry.

    Raises:
        ValueError: One line naming the field, e.g. ``rooms[2] 'lab' overlaps rooms[0]
            'hall'`` or ``doorways[1]: (4.0, 2.5) is not on a wall``.
    """
    names = [r.name for r in plan.rooms]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise ValueError(f"rooms[{i}].name: {n!r} is used twice")
    for i, a in enumerate(plan.rooms):
        ax0, ay0, ax1, ay1 = a.bounds
        for j, b in enumerate(plan.rooms[:i]):
            bx0, by0, bx1, by1 = b.bounds
            if min(ax1, bx1) - max(ax0, bx0) > EPS and min(ay1, by1) - max(ay0, by0) > EPS:
                raise ValueError(f"rooms[{i}] {a.name!r} overlaps rooms[{j}] {b.name!r}")
    t = plan.wall_thickness_m
    for i, d in enumerate(plan.doorways):
        edges = _on_wall(plan, d.x, d.y)
        if not edges:
            raise ValueError(f"doorways[{i}]: ({d.x}, {d.y}) is not on a wall of any room")
        r, side = edges[0]
        axis, _c, lo, hi = r.wall(side)
        u = d.x if axis == "h" else d.y
        # The opening must leave wall on both sides of it (a door frame), or the wall's
        # corner would be cut away.
        if u - d.width_m / 2 < lo + t / 2 - EPS or u + d.width_m / 2 > hi - t / 2 + EPS:
            raise ValueError(f"doorways[{i}]: a {d.width_m} m opening at ({d.x}, {d.y}) does not "
                             f"fit in the {side} wall of {r.name!r}")
    for i, p in enumerate(plan.panels):
        where = f"panels[{i}]"
        lo, hi = _along_wall(plan, where, p.room, p.wall, p.at_m - p.width_m / 2,
                             p.at_m + p.width_m / 2)
        _clear_of_doors(plan, where, p.room, p.wall, lo, hi)
        _check_fixtures(where, p)
    for i, pr in enumerate(plan.pipes):
        where = f"pipes[{i}]"
        if pr.to_m <= pr.from_m:
            raise ValueError(f"{where}.to_m: expected more than from_m ({pr.from_m})")
        lo, hi = _along_wall(plan, where, pr.room, pr.wall, pr.from_m, pr.to_m)
        _clear_of_doors(plan, where, pr.room, pr.wall, lo, hi)
    for i, rp in enumerate(plan.ramps):
        if plan.room_at(rp.x, rp.y) is None and not _on_wall(plan, rp.x, rp.y):
            raise ValueError(f"ramps[{i}]: ({rp.x}, {rp.y}) is not inside any room")
    for i, s in enumerate(plan.sources):
        if plan.room_at(s.x, s.y) is None:
            raise ValueError(f"sources[{i}] {s.name!r}: ({s.x}, {s.y}) is not inside any room")
    for i, n in enumerate(plan.radio.mc_rooms):
        if n not in names:
            raise ValueError(f"radio.mc_rooms[{i}]: unknown room {n!r}; rooms: {', '.join(names)}")
    if not plan.mc_rooms():
        raise ValueError("radio.mc_rooms: no room has a mission-control link (name one, or "
                         "give a room kind: entry)")


def _check_fixtures(where: str, p: Panel) -> None:
    """A panel's valves and buttons: each on its plate, none overlapping another."""
    for k, v in enumerate(p.valves):
        r = fixture_model(v).footprint
        if v.kind == "button" and (v.turns is not None or v.torque_nm is not None):
            raise ValueError(f"{where}.valves[{k}] {v.name!r}: a button has no turns or "
                             "torque_nm (its force is the standard 5 N)")
        if (v.at_m - r < -EPS or v.at_m + r > p.width_m + EPS or v.height_m - r < -EPS
                or v.height_m + r > p.height_m + EPS):
            raise ValueError(f"{where}.valves[{k}] {v.name!r}: outside its panel (at_m "
                             f"{v.at_m}, height_m {v.height_m}, radius {r:.3f} m on a "
                             f"{p.width_m} m wide, {p.height_m} m tall panel)")
    if not p.valves:
        return
    try:
        fixture_panel(p).validate()
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def fixture_model(v: Valve):
    """The :mod:`worlds.valves` fixture of a plan's valve entry (u, v still zero)."""
    from worlds import valves as V

    if v.kind == "button":
        return V.Button(v.name)
    turns, torque = v.figures()
    return V.Valve(v.name, turns=turns, torque=torque)


def fixture_panel(p: Panel):
    """The :class:`worlds.valves.Panel` of a plan's panel: its plate is the panel's front
    (``width_m`` x ``height_m``), each fixture at ``u`` (to the left seen from the front)
    and ``v`` (up from the plate's centre)."""
    import dataclasses

    from worlds import valves as V

    # The plate's left (y = z x its outward normal) points along the wall, away from its
    # start, for the north and west walls (the face looks south / east), back otherwise.
    sign = 1.0 if p.wall in ("north", "west") else -1.0
    valves, buttons = [], []
    for v in p.valves:
        f = dataclasses.replace(fixture_model(v), u=sign * (v.at_m - p.width_m / 2),
                                v=v.height_m - p.height_m / 2)
        (buttons if v.kind == "button" else valves).append(f)
    return V.Panel(p.name, p.width_m, p.height_m, tuple(valves), tuple(buttons))


def _along_wall(plan: FloorPlan, where: str, room: str, side: Side, a: float, b: float
                ) -> tuple[float, float]:
    """World interval (along the wall line) of [a, b] measured from the wall's start."""
    try:
        r = plan.room(room)
    except KeyError:
        raise ValueError(f"{where}.room: unknown room {room!r}; rooms: "
                         f"{', '.join(x.name for x in plan.rooms)}") from None
    _axis, _c, lo, hi = r.wall(side)
    t = plan.wall_thickness_m
    if a < t / 2 - EPS or lo + b > hi - t / 2 + EPS:
        raise ValueError(f"{where}: {a:g}..{b:g} m is outside the {side} wall of {room!r} "
                         f"(length {hi - lo:g} m)")
    return lo + a, lo + b


def _clear_of_doors(plan: FloorPlan, where: str, room: str, side: Side, lo: float, hi: float
                    ) -> None:
    axis, c, _lo, _hi = plan.room(room).wall(side)
    for j, d in enumerate(plan.doorways):
        u, v = (d.x, d.y) if axis == "h" else (d.y, d.x)
        if abs(v - c) < 1e-3 and min(hi, u + d.width_m / 2) - max(lo, u - d.width_m / 2) > EPS:
            raise ValueError(f"{where}: stands across doorways[{j}]")


# ---------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class WallBox:
    """A wall piece as an axis-aligned box in plan: (xmin, ymin, xmax, ymax)."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float


def _union(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1] + EPS:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _cut(intervals: list[tuple[float, float]], holes: list[tuple[float, float]]
         ) -> list[tuple[float, float]]:
    out = list(intervals)
    for h0, h1 in holes:
        nxt = []
        for a, b in out:
            if h1 <= a or h0 >= b:
                nxt.append((a, b))
                continue
            if h0 > a:
                nxt.append((a, h0))
            if h1 < b:
                nxt.append((h1, b))
        out = nxt
    return [(a, b) for a, b in out if b - a > EPS]


def wall_boxes(plan: FloorPlan) -> list[WallBox]:
    """The walls: every edge line merged once, cut at its doorways, thickened.

    Each piece is extended by half a thickness past its ends so corners and T-junctions
    close, except at a doorway's side, where the opening keeps its full width.
    """
    lines: dict[tuple[str, float], list[tuple[float, float]]] = {}
    for r in plan.rooms:
        for side in ("south", "north", "west", "east"):
            axis, c, lo, hi = r.wall(side)  # type: ignore[arg-type]
            key = (axis, round(c, 6))
            lines.setdefault(key, []).append((lo, hi))
    t = plan.wall_thickness_m
    out: list[WallBox] = []
    for (axis, c), ivs in sorted(lines.items()):
        holes = []
        for d in plan.doorways:
            u, v = (d.x, d.y) if axis == "h" else (d.y, d.x)
            if abs(v - c) < 1e-3:
                holes.append((u - d.width_m / 2, u + d.width_m / 2))
        merged = _union(ivs)
        for a, b in _cut(merged, holes):
            at_door_a = any(abs(a - h1) < EPS for _h0, h1 in holes)
            at_door_b = any(abs(b - h0) < EPS for h0, _h1 in holes)
            a2 = a if at_door_a else a - t / 2
            b2 = b if at_door_b else b + t / 2
            if axis == "h":
                out.append(WallBox(a2, c - t / 2, b2, c + t / 2))
            else:
                out.append(WallBox(c - t / 2, a2, c + t / 2, b2))
    return out


def _against_wall(plan: FloorPlan, room: str, side: Side, lo: float, hi: float, depth: float
                  ) -> WallBox:
    """The footprint of equipment against a wall, on the room's side of it."""
    axis, c, _lo, _hi = plan.room(room).wall(side)
    t = plan.wall_thickness_m / 2
    inward = 1.0 if side in ("south", "west") else -1.0
    v0, v1 = sorted((c + inward * t, c + inward * (t + depth)))
    return WallBox(lo, v0, hi, v1) if axis == "h" else WallBox(v0, lo, v1, hi)


@dataclass(frozen=True)
class Equipment:
    """A piece of equipment: its kind (``panel``, ``pipes``), name, footprint and height."""

    kind: str
    name: str
    box: WallBox
    height: float
    panel: Panel | None = None


def equipment(plan: FloorPlan) -> list[Equipment]:
    """Panels and pipe racks as boxes standing on the floor."""
    out = []
    for p in plan.panels:
        lo, hi = _along_wall(plan, "panels", p.room, p.wall, p.at_m - p.width_m / 2,
                             p.at_m + p.width_m / 2)
        out.append(Equipment("panel", p.name, _against_wall(plan, p.room, p.wall, lo, hi, p.depth_m),
                             p.height_m, p))
    for i, pr in enumerate(plan.pipes):
        lo, hi = _along_wall(plan, "pipes", pr.room, pr.wall, pr.from_m, pr.to_m)
        out.append(Equipment("pipes", f"pipes_{i}",
                             _against_wall(plan, pr.room, pr.wall, lo, hi, pr.depth_m), pr.height_m))
    return out


#: Yaw (rad) a panel's face looks toward, by the wall it stands against (into the room).
_FACING = {"south": math.pi / 2, "north": -math.pi / 2, "west": 0.0, "east": math.pi}


@dataclass(frozen=True)
class FixtureSpot:
    """Where one valve or button of the plan is, for the task that works it.

    Attributes:
        key: Its joint's name in the compiled model (``panel/valve/name``).
        kind: ``valve`` or ``button`` (the task kind).
        x: Plan position of the wheel's centre / the cap (m).
        y: Plan position (m).
        z: Height of its centre above the floor (m).
        normal: Yaw the panel's face looks toward (rad): the worker stands on that side.
        proud: How far it stands out of the plate's face (m).
        turns: Full turns to close (valves; 0 for buttons).
        torque: Running torque to turn it (N m; 0 for buttons).
    """

    key: str
    kind: str
    x: float
    y: float
    z: float
    normal: float
    proud: float
    turns: float = 0.0
    torque: float = 0.0


@dataclass(frozen=True)
class PanelMount:
    """A plan panel's plate as :func:`worlds.valves.add_panel` builds it, and its fixtures."""

    panel: object  # worlds.valves.Panel (imported lazily: mujoco)
    pos: tuple[float, float, float]
    yaw: float
    fixtures: tuple[FixtureSpot, ...]


def panel_mounts(plan: FloorPlan) -> list[PanelMount]:
    """Every panel with fixtures: its plate on the front face of the panel's cabinet."""
    from worlds import valves as V

    out = []
    for p in plan.panels:
        if not p.valves:
            continue
        lo, hi = _along_wall(plan, "panels", p.room, p.wall, p.at_m - p.width_m / 2,
                             p.at_m + p.width_m / 2)
        axis, c, _lo, _hi = plan.room(p.room).wall(p.wall)
        inward = 1.0 if p.wall in ("south", "west") else -1.0
        face = c + inward * (plan.wall_thickness_m / 2 + p.depth_m)
        mid = (lo + hi) / 2
        pos = (mid, face, p.height_m / 2) if axis == "h" else (face, mid, p.height_m / 2)
        yaw = _FACING[p.wall]
        n = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-n[1], n[0]])
        panel = fixture_panel(p)
        spots = []
        for f in (*panel.valves, *panel.buttons):
            valve = isinstance(f, V.Valve)
            proud = V.STEM_LENGTH if valve else V.BUTTON_PROUD
            xy = np.array(pos[:2]) + f.u * left + proud * n
            spots.append(FixtureSpot(
                f"{p.name}/{'valve' if valve else 'button'}/{f.name}",
                "valve" if valve else "button", round(float(xy[0]), 4), round(float(xy[1]), 4),
                p.height_m / 2 + f.v, yaw, proud, f.turns if valve else 0.0,
                f.torque if valve else 0.0))
        out.append(PanelMount(panel, pos, yaw, tuple(spots)))
    return out


@dataclass(frozen=True)
class IndoorWorld(World):
    """A :class:`World` built from a floor plan; keeps the plan and its wall pieces.

    Attributes:
        plan: The validated floor plan.
        walls: The wall pieces (plan boxes), in the order of the wall structures.
        floor: Mask of floor cells (rooms' insides, less walls and equipment) on the
            terrain grid's cells, as a 0/1 :class:`ScalarField` (also in ``fields``).
    """

    plan: FloorPlan | None = None
    walls: tuple[WallBox, ...] = field(default_factory=tuple)

    def fixtures(self) -> list[FixtureSpot]:
        """Every valve and button of the plan (where, which way it faces, how stiff)."""
        return [f for m in panel_mounts(self.plan) for f in m.fixtures] if self.plan else []

    def add_fixtures(self, spec) -> None:
        """Build the plan's panels with their valves and buttons into a scene's spec
        (``sim/scene.py`` calls it after the terrain; a plan without fixtures adds nothing).
        """
        if self.plan is None:
            return
        from worlds.valves import add_panel

        for m in panel_mounts(self.plan):
            add_panel(spec, m.panel, m.pos, m.yaw)


def _raise_floor(z: np.ndarray, res: float, origin: tuple[float, float], box: WallBox,
                 height: float, profile: str = "flat", axis: str = "x") -> None:
    """Raise the samples inside ``box`` to ``height`` (for ramps a tent across ``axis``:
    the crest in the middle, zero at the edges)."""
    ny, nx = z.shape
    xs = origin[0] + np.arange(nx) * res
    ys = origin[1] + np.arange(ny) * res
    ix = (xs >= box.xmin - EPS) & (xs <= box.xmax + EPS)
    iy = (ys >= box.ymin - EPS) & (ys <= box.ymax + EPS)
    if not ix.any() or not iy.any():
        return
    if profile == "flat":
        z[np.ix_(iy, ix)] = np.maximum(z[np.ix_(iy, ix)], height)
        return
    # A tent profile across the ramp: a 4 cm crest over 0.4 m rises at ~11°, like a cable
    # protector's ramps, well under the map's 22° slope limit.
    if axis == "x":  # profile across x (the ramp runs along y)
        u = (xs[ix] - box.xmin) / max(box.xmax - box.xmin, EPS)
        h = height * np.clip(1.0 - np.abs(2.0 * u - 1.0), 0, 1)
        z[np.ix_(iy, ix)] = np.maximum(z[np.ix_(iy, ix)], h[None, :])
    else:
        u = (ys[iy] - box.ymin) / max(box.ymax - box.ymin, EPS)
        h = height * np.clip(1.0 - np.abs(2.0 * u - 1.0), 0, 1)
        z[np.ix_(iy, ix)] = np.maximum(z[np.ix_(iy, ix)], h[:, None])


def build_indoor(plan: FloorPlan, seed: int = 0, resolution: float = 0.05) -> IndoorWorld:
    """The world of a floor plan (deterministic: the plan fixes everything).

    Args:
        plan: A validated floor plan.
        seed: Recorded in the world (nothing is drawn).
        resolution: Heightfield spacing (m); 0.05 m draws a 2 cm threshold as a strip.
    """
    x0, y0, x1, y1 = plan.bounds
    m = plan.margin_m
    origin = (x0 - m, y0 - m)
    nx = int(math.ceil((x1 - x0 + 2 * m) / resolution)) + 1
    ny = int(math.ceil((y1 - y0 + 2 * m) / resolution)) + 1
    z = np.zeros((ny, nx))
    for box, height, shape in floor_features(plan):
        _raise_floor(z, resolution, origin, box, height, *shape)
    grid = HeightGrid(z, resolution, origin)
    walls = wall_boxes(plan)
    hz = plan.wall_height_m / 2
    structures = [
        Structure(f"wall_{i}", ((w.xmin + w.xmax) / 2, (w.ymin + w.ymax) / 2, hz),
                  ((w.xmax - w.xmin) / 2, (w.ymax - w.ymin) / 2, hz))
        for i, w in enumerate(walls)
    ]
    equip = equipment(plan)
    for e in equip:
        b = e.box
        structures.append(Structure(f"{e.kind}_{e.name}", ((b.xmin + b.xmax) / 2,
                                                             (b.ymin + b.ymax) / 2, e.height / 2),
                                    ((b.xmax - b.xmin) / 2, (b.ymax - b.ymin) / 2, e.height / 2)))
    floor = floor_mask(plan, 0.2, origin, (int(math.ceil((nx - 1) * resolution / 0.2)) + 1,
                                           int(math.ceil((ny - 1) * resolution / 0.2)) + 1),
                       walls, equip)
    arena = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    entry = plan.room(plan.mc_rooms()[0])
    base = (entry.x + entry.w / 2, entry.y + entry.h / 2)
    return IndoorWorld("indoor", seed, grid, (), tuple(structures), arena,
                       {"floor": ScalarField(floor, 0.2, origin)}, base, plan=plan,
                       walls=tuple(walls))


def floor_features(plan: FloorPlan) -> list[tuple[WallBox, float, tuple[str, ...]]]:
    """The raised strips of the floor: each door sill (``shape`` ``()``) and cable ramp
    (``("ramp", axis of its slope)``) as (plan-view box, height, shape)."""
    out: list[tuple[WallBox, float, tuple[str, ...]]] = []
    t = plan.wall_thickness_m
    for d in plan.doorways:
        if d.threshold_m <= 0:
            continue
        (r, side), *_ = _on_wall(plan, d.x, d.y)
        axis = r.wall(side)[0]
        half_w, half_t = d.width_m / 2, t / 2
        box = (WallBox(d.x - half_w, d.y - half_t, d.x + half_w, d.y + half_t) if axis == "h"
               else WallBox(d.x - half_t, d.y - half_w, d.x + half_t, d.y + half_w))
        out.append((box, d.threshold_m, ()))
    for rp in plan.ramps:
        hl, hw = rp.length_m / 2, rp.width_m / 2
        if rp.axis == "y":
            out.append((WallBox(rp.x - hw, rp.y - hl, rp.x + hw, rp.y + hl), rp.height_m,
                        ("ramp", "x")))
        else:
            out.append((WallBox(rp.x - hl, rp.y - hw, rp.x + hl, rp.y + hw), rp.height_m,
                        ("ramp", "y")))
    return out


def floor_mask(plan: FloorPlan, res: float, origin: tuple[float, float], size: tuple[int, int],
               walls: list[WallBox] | None = None, equip: list[Equipment] | None = None
               ) -> np.ndarray:
    """1.0 at sample points on the floor (inside a room, off walls and equipment), else 0."""
    nx, ny = size
    xs = origin[0] + np.arange(nx) * res
    ys = origin[1] + np.arange(ny) * res
    gx, gy = np.meshgrid(xs, ys)
    inside = np.zeros(gx.shape, bool)
    for r in plan.rooms:
        rx0, ry0, rx1, ry1 = r.bounds
        inside |= (gx > rx0) & (gx < rx1) & (gy > ry0) & (gy < ry1)
    boxes = list(walls if walls is not None else wall_boxes(plan))
    boxes += [e.box for e in (equip if equip is not None else equipment(plan))]
    for b in boxes:
        inside &= ~((gx >= b.xmin) & (gx <= b.xmax) & (gy >= b.ymin) & (gy <= b.ymax))
    return inside.astype(np.float64)


def segment_crossings(walls: list[WallBox] | tuple[WallBox, ...], a: tuple[float, float],
                      b: tuple[float, float]) -> int:
    """How many wall pieces the straight segment a → b passes through (slab test)."""
    if not walls:
        return 0
    w = np.array([(p.xmin, p.ymin, p.xmax, p.ymax) for p in walls])
    return int(crossings_many(w, np.asarray(a, float)[None], np.asarray(b, float)[None])[0])


def crossings_many(w: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Wall pieces crossed by each segment ``a[k] → b[k]``; ``w`` (M, 4) boxes."""
    d = b - a  # (K, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        tx0 = (w[None, :, 0] - a[:, None, 0]) * inv[:, None, 0]
        tx1 = (w[None, :, 2] - a[:, None, 0]) * inv[:, None, 0]
        ty0 = (w[None, :, 1] - a[:, None, 1]) * inv[:, None, 1]
        ty1 = (w[None, :, 3] - a[:, None, 1]) * inv[:, None, 1]
    # A segment parallel to an axis: inside that slab for all t, or never.
    par_x = np.abs(d[:, 0]) < 1e-12
    par_y = np.abs(d[:, 1]) < 1e-12
    in_x = (a[:, None, 0] >= w[None, :, 0]) & (a[:, None, 0] <= w[None, :, 2])
    in_y = (a[:, None, 1] >= w[None, :, 1]) & (a[:, None, 1] <= w[None, :, 3])
    lo_x = np.where(par_x[:, None], np.where(in_x, -np.inf, np.inf), np.minimum(tx0, tx1))
    hi_x = np.where(par_x[:, None], np.where(in_x, np.inf, -np.inf), np.maximum(tx0, tx1))
    lo_y = np.where(par_y[:, None], np.where(in_y, -np.inf, np.inf), np.minimum(ty0, ty1))
    hi_y = np.where(par_y[:, None], np.where(in_y, np.inf, -np.inf), np.maximum(ty0, ty1))
    lo = np.maximum(np.maximum(lo_x, lo_y), 0.0)
    hi = np.minimum(np.minimum(hi_x, hi_y), 1.0)
    return (hi > lo).sum(axis=1)


#: The floor plan of the registered ``indoor`` world (a small plant: an entry hall, a
#: corridor, the reactor hall, a shielded room) — the same as ``enrich.yaml``'s.
DEFAULT_PLAN: dict = {
    "rooms": [
        {"name": "entry", "x": 0.0, "y": 0.0, "w": 8.0, "h": 8.0, "kind": "entry"},
        {"name": "corridor", "x": 8.0, "y": 0.0, "w": 14.0, "h": 3.0, "kind": "corridor"},
        {"name": "reactor_hall", "x": 8.0, "y": 3.0, "w": 14.0, "h": 11.0,
         "kind": "reactor_hall"},
        {"name": "vault", "x": 0.0, "y": 8.0, "w": 8.0, "h": 6.0, "dead_zone": True},
    ],
    "doorways": [
        {"x": 8.0, "y": 1.5, "width_m": 2.4},
        {"x": 15.0, "y": 3.0, "width_m": 2.4},
        {"x": 4.0, "y": 8.0, "width_m": 2.4},
    ],
}


def default_world(seed: int = 0) -> IndoorWorld:
    """The registered ``indoor`` world: :data:`DEFAULT_PLAN`."""
    return build_indoor(FloorPlan.model_validate(DEFAULT_PLAN), seed)
