"""Connectivity mapping and the outbox: a robot's own record of where its radio worked,
and the messages that wait for a link.

* :class:`ConnectivityMap` — the link quality to mission control the robot's radio
  reported, per cell of a coarse grid, from the robot's own observations only (each robot
  keeps its own: decentralized). :meth:`ConnectivityMap.nearest_good` is the nearest place
  (by the planner's path costs) it has measured good.
* :class:`Outbox` — messages for mission control (results, images, requests) are kept until
  mission control acknowledges them: sent while the link is up, sent again every
  ``resend_s`` until acknowledged, never dropped. A robot in a dead zone loses nothing; its
  messages leave when it reconnects (task updates need no outbox: the task database's
  sync heals them, docs/design.md §3.8).
* :class:`Comms` — the two together, fed by each observation's ``link`` reading.

Wire form of an outbox message (channel ``outbox``): a 2-byte header length, a JSON header
``{"seq", "ch", "t", "dead", "urgent"}``, the payload. Mission control answers on ``ack``
with the JSON list of sequence numbers it holds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from autonomy.mapping import points_in_boxes

OUTBOX_CHANNEL = "outbox"
ACK_CHANNEL = "ack"
#: Mission control → a robot: an operator's velocity goal (assisted teleoperation), JSON
#: ``{vx, vy, wz, until}`` in the robot's body frame, held until ``until`` (mission time).
TELEOP_CHANNEL = "teleop"


@dataclass(frozen=True)
class CommsConfig:
    """When a robot sends, and when it goes back to good coverage.

    Attributes:
        good_quality: A cell measured at least this good is a place to send from.
        send_quality: The robot sends while its link quality is at least this.
        max_wait_s: A message waiting longer than this (and any urgent one) makes the robot
            plan a trip back to good coverage.
        resend_s: An unacknowledged message is sent again after this long.
        cell_m: Cell size of the connectivity map.
        interior_m: The comm point is a good cell with good cells all round it this far
            (inside the covered room: a robot holding in the doorway blocked the others).
    """

    good_quality: float = 0.3
    send_quality: float = 0.05
    max_wait_s: float = 180.0
    resend_s: float = 12.0
    cell_m: float = 1.0
    interior_m: float = 2.0


class ConnectivityMap:
    """Measured link quality per cell (the running mean of the readings taken there).

    Args:
        bounds: (xmin, ymin, xmax, ymax) of the map.
        cell: Cell size, metres.
    """

    def __init__(self, bounds: tuple[float, float, float, float], cell: float = 1.0) -> None:
        self.origin = (float(bounds[0]), float(bounds[1]))
        self.cell = float(cell)
        nx = max(int(math.ceil((bounds[2] - bounds[0]) / cell)), 1)
        ny = max(int(math.ceil((bounds[3] - bounds[1]) / cell)), 1)
        self.sum = np.zeros((ny, nx))
        self.n = np.zeros((ny, nx), np.int32)
        # Quality-weighted sums of the reading positions: a cell's comm point is where in
        # it the link was good, not its centre (a cell across a doorway averaged good from
        # the readings on the covered side, and its centre, in the doorway, had no link: a
        # robot went there and held without a link, trip after trip).
        self.qx = np.zeros((ny, nx))
        self.qy = np.zeros((ny, nx))

    def _cell(self, x: float, y: float) -> tuple[int, int] | None:
        ix = int((x - self.origin[0]) // self.cell)
        iy = int((y - self.origin[1]) // self.cell)
        ny, nx = self.n.shape
        return (iy, ix) if 0 <= ix < nx and 0 <= iy < ny else None

    def record(self, x: float, y: float, quality: float) -> None:
        """A reading of the radio at (x, y)."""
        c = self._cell(x, y)
        if c is not None:
            self.sum[c] += quality
            self.n[c] += 1
            self.qx[c] += quality * x
            self.qy[c] += quality * y

    def quality_at(self, x: float, y: float) -> float:
        """Mean quality measured in the cell of (x, y); NaN where never measured."""
        c = self._cell(x, y)
        if c is None or self.n[c] == 0:
            return math.nan
        return float(self.sum[c] / self.n[c])

    def measured(self) -> np.ndarray:
        """Mask of the cells with a reading."""
        return self.n > 0

    def good_points(self, threshold: float, interior_m: float = 0.0) -> np.ndarray:
        """Comm points (K, 2) of the cells whose mean quality is at least ``threshold`` (each
        the quality-weighted mean of the positions its readings were taken at); with
        ``interior_m``, only those whose every cell within it is measured good too (a
        place inside the covered room, not in its doorway) when there are any; else those
        at least ``interior_m`` from every cell measured bad (a robot that has only driven
        through the room measured a strip of it: the strip's far end, not its doorway end)
        when there are any; else the good cells farthest from the bad ones."""
        with np.errstate(invalid="ignore", divide="ignore"):
            q = self.sum / self.n
        good = (self.n > 0) & (q >= threshold)
        r = int(round(interior_m / self.cell))
        if r > 0 and good.any():
            inner = ndimage.binary_erosion(good, np.ones((2 * r + 1, 2 * r + 1), bool),
                                           border_value=0)
            if inner.any():
                good = inner
            else:
                bad = (self.n > 0) & ~good
                if bad.any():
                    dist = ndimage.distance_transform_edt(~bad) * self.cell
                    far = good & (dist >= interior_m)
                    good = far if far.any() else good & (dist >= float(dist[good].max()) - 1e-9)
        iy, ix = np.nonzero(good)
        w = np.maximum(self.sum[iy, ix], 1e-12)
        return np.stack([self.qx[iy, ix] / w, self.qy[iy, ix] / w], axis=1)

    def nearest_good(self, x: float, y: float, threshold: float,
                     distances: Callable[[tuple[float, float], np.ndarray], np.ndarray] | None = None,
                     interior_m: float = 0.0, avoid: list[tuple[float, float]] | None = None,
                     avoid_m: float = 1.5, keep_clear: np.ndarray | None = None
                     ) -> tuple[float, float] | None:
        """The good place nearest to (x, y): by ``distances(start, goals)`` (the planner's
        path costs; inf: unreachable) when given, else straight-line; None if none.

        ``interior_m``: see :meth:`good_points`. ``avoid``: places others already go to
        (their return-to-comm tasks); good places within ``avoid_m`` of them are left to
        them while others remain. ``keep_clear``: boxes (K, 4) of (xmin, ymin, xmax, ymax)
        where no robot should park (doorways); points in them are left out while others
        remain.
        """
        pts = self.good_points(threshold, interior_m)
        if keep_clear is not None and len(keep_clear) and len(pts):
            inside = points_in_boxes(pts, keep_clear).any(axis=1)
            if (~inside).any():
                pts = pts[~inside]
        if avoid and len(pts):
            a = np.asarray(avoid, float).reshape(-1, 2)
            far = np.min(np.hypot(pts[:, None, 0] - a[None, :, 0],
                                  pts[:, None, 1] - a[None, :, 1]), axis=1) >= avoid_m
            if far.any():
                pts = pts[far]
        if not len(pts):
            return None
        d = (np.asarray(distances((x, y), pts), float) if distances is not None
             else np.hypot(pts[:, 0] - x, pts[:, 1] - y))
        if not np.isfinite(d).any():
            return None
        i = int(np.argmin(d))
        return (float(pts[i, 0]), float(pts[i, 1]))


@dataclass
class OutMsg:
    """A message waiting for mission control's acknowledgement."""

    seq: int
    channel: str
    payload: bytes
    created: float
    dead: bool
    urgent: bool = False
    sent_at: float | None = None
    sends: int = 0


@dataclass
class Outbox:
    """Messages for mission control, kept until acknowledged."""

    msgs: dict[int, OutMsg] = field(default_factory=dict)
    seq: int = 0
    acked: int = 0

    def put(self, channel: str, payload: bytes, now: float, dead: bool, urgent: bool = False
            ) -> OutMsg:
        """Queue a message (``dead``: created while the link was down)."""
        self.seq += 1
        m = self.msgs[self.seq] = OutMsg(self.seq, channel, bytes(payload), now, dead, urgent)
        return m

    @property
    def waiting(self) -> list[OutMsg]:
        """Unacknowledged messages, oldest first."""
        return sorted(self.msgs.values(), key=lambda m: m.seq)

    def due(self, now: float, resend_s: float) -> list[OutMsg]:
        """Messages to send now (never sent, or unacknowledged for ``resend_s``); marks them."""
        out = [m for m in self.waiting if m.sent_at is None or now - m.sent_at >= resend_s]
        for m in out:
            m.sent_at = now
            m.sends += 1
        return out

    def ack(self, seqs: list[int]) -> int:
        """Drop the acknowledged messages; returns how many were new."""
        n = 0
        for s in seqs:
            if self.msgs.pop(int(s), None) is not None:
                n += 1
        self.acked += n
        return n

    def lost_link(self) -> None:
        """The link went down: what was sent but not acknowledged goes again at once when
        it is back (its frames may have started into the outage)."""
        for m in self.msgs.values():
            m.sent_at = None

    def needs_trip(self, now: float, max_wait_s: float) -> bool:
        """Whether a message waits that should not wait longer (urgent, or too old)."""
        return any(m.urgent or now - m.created > max_wait_s for m in self.msgs.values())


def wrap(m: OutMsg) -> bytes:
    """Wire form of an outbox message."""
    head = json.dumps({"seq": m.seq, "ch": m.channel, "t": round(m.created, 3),
                       "dead": m.dead, "urgent": m.urgent}).encode()
    return len(head).to_bytes(2, "big") + head + m.payload


def unwrap(data: bytes) -> tuple[dict, str, bytes]:
    """(header, inner channel, payload) of an outbox message.

    Raises:
        ValueError: Malformed.
    """
    n = int.from_bytes(data[:2], "big")
    head = json.loads(data[2:2 + n])
    if not isinstance(head, dict) or "seq" not in head or "ch" not in head:
        raise ValueError("outbox message without seq / ch")
    return head, str(head["ch"]), bytes(data[2 + n:])


class Comms:
    """A robot's connectivity map, last link reading and outbox.

    Args:
        config: Thresholds.
        bounds: The map's bounds.
    """

    def __init__(self, config: CommsConfig, bounds: tuple[float, float, float, float]) -> None:
        self.config = config
        self.map = ConnectivityMap(bounds, config.cell_m)
        self.outbox = Outbox()
        self.link = 0.0
        self.trips = 0

    @property
    def link_ok(self) -> bool:
        """Whether the robot's radio says mission control is reachable now."""
        return self.link >= self.config.send_quality

    def observe(self, x: float, y: float, quality: float) -> None:
        """The radio's reading at the robot's position."""
        was = self.link_ok
        self.link = float(quality)
        self.map.record(x, y, self.link)
        if was and not self.link_ok:
            self.outbox.lost_link()

    def put(self, channel: str, payload: bytes, now: float, urgent: bool = False) -> OutMsg:
        """Queue a message for mission control."""
        return self.outbox.put(channel, payload, now, dead=not self.link_ok, urgent=urgent)

    def flush(self, now: float, send: Callable[[bytes], None]) -> int:
        """Send what is due while the link is up; returns how many went out."""
        if not self.link_ok:
            return 0
        due = self.outbox.due(now, self.config.resend_s)
        for m in due:
            send(wrap(m))
        return len(due)

    def must_send(self, now: float) -> bool:
        """A message waits that should not wait longer (urgent, or overdue), link or not."""
        return self.outbox.needs_trip(now, self.config.max_wait_s)

    def needs_trip(self, now: float) -> bool:
        """A message must go and the link is down: time to go back to good coverage."""
        return not self.link_ok and self.must_send(now)
