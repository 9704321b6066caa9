"""Sharing maps between robots: compact tile updates, order-independent merge, coverage.

Each robot keeps its *own* map (what its lidar saw; :class:`~autonomy.mapping.GridMap`)
and a *merged* view (own + everything received) that it plans on. The map is cut into
tiles (16×16 cells by default); every change bumps the tile's version. An update message
carries the changed tiles — raw statistics (hit count, mean, min, max), heights quantized to
millimetres relative to a per-tile base — compressed with zlib; the network charges for its
``len()``.

Merge is state-based: for every (origin robot, tile) the receiver keeps the copy with the
highest version, and the merged raw statistics of a cell are the sum of counts and of
height sums and the min/max over origins, combined in sorted origin order. So the merged
view depends only on the *set* of tiles received — not on order, not on duplicates — and a
robot that missed messages converges once it gets the newer copies.

Lost updates are healed by digests: a robot periodically sends the tile versions it holds;
a peer that sees an older version of one of its own tiles there sends that tile again.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from autonomy.mapping import GridMap, GridSpec

_UPDATE = b"FMU1"
_DIGEST = b"FMD1"
_COUNT_MAX = np.iinfo(np.uint16).max


@dataclass
class TileData:
    """One tile of one robot's raw map statistics, as shipped.

    Attributes:
        origin: Id of the robot whose observations these are.
        ty, tx: Tile indices.
        version: The origin's tile version (higher wins).
        count: Hits per cell, uint16 (h, w).
        mean: Mean height per cell, metres (NaN where count is 0).
        zmin: Lowest hit per cell, metres.
        zmax: Highest hit per cell, metres.
    """

    origin: str
    ty: int
    tx: int
    version: int
    count: np.ndarray
    mean: np.ndarray
    zmin: np.ndarray
    zmax: np.ndarray


def tile_from_map(gmap: GridMap, origin: str, ty: int, tx: int) -> TileData:
    """Cut tile (ty, tx) out of a map's raw layers."""
    iy0, iy1, ix0, ix1 = gmap.tile_window(ty, tx)
    sl = np.s_[iy0:iy1, ix0:ix1]
    cnt = gmap.count[sl]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(cnt > 0, gmap.sum_z[sl] / cnt, np.nan)
    return TileData(
        origin, ty, tx, int(gmap.tile_version[ty, tx]),
        np.minimum(cnt, _COUNT_MAX).astype(np.uint16), mean,
        np.where(cnt > 0, gmap.zmin[sl], np.nan), np.where(cnt > 0, gmap.zmax[sl], np.nan),
    )


def encode_update(sender: str, tiles: Sequence[TileData]) -> bytes:
    """Serialize tiles into one compressed message.

    Heights travel as int16 millimetres from a per-tile base (float32), so any terrain
    elevation works and the quantization error is ≤ 0.5 mm.
    """
    origins = sorted({t.origin for t in tiles} | {sender})
    index = {o: i for i, o in enumerate(origins)}
    parts = [struct.pack("<B", len(origins))]
    for o in origins:
        b = o.encode()
        parts.append(struct.pack("<B", len(b)) + b)
    parts.append(struct.pack("<BH", index[sender], len(tiles)))
    for t in tiles:
        h, w = t.count.shape
        known = t.count > 0
        base = float(np.nanmean(t.mean[known])) if known.any() else 0.0
        parts.append(struct.pack("<BHHIBBf", index[t.origin], t.ty, t.tx, t.version, h, w, base))
        parts.append(t.count.astype("<u2").tobytes())
        for layer in (t.mean, t.zmin, t.zmax):
            q = np.where(known, np.round((layer - base) * 1000.0), 0.0)
            parts.append(np.clip(q, -32767, 32767).astype("<i2").tobytes())
    return _UPDATE + zlib.compress(b"".join(parts), 1)


def decode_update(blob: bytes) -> tuple[str, list[TileData]]:
    """Inverse of :func:`encode_update`: (sender, tiles)."""
    if blob[:4] != _UPDATE:
        raise ValueError("not a map update")
    raw = zlib.decompress(blob[4:])
    pos = 0
    (n_orig,) = struct.unpack_from("<B", raw, pos)
    pos += 1
    origins = []
    for _ in range(n_orig):
        (n,) = struct.unpack_from("<B", raw, pos)
        origins.append(raw[pos + 1 : pos + 1 + n].decode())
        pos += 1 + n
    sender_i, n_tiles = struct.unpack_from("<BH", raw, pos)
    pos += 3
    head = struct.calcsize("<BHHIBBf")
    tiles = []
    for _ in range(n_tiles):
        oi, ty, tx, ver, h, w, base = struct.unpack_from("<BHHIBBf", raw, pos)
        pos += head
        k = h * w
        count = np.frombuffer(raw, "<u2", k, pos).reshape(h, w).copy()
        pos += 2 * k
        known = count > 0
        layers = []
        for _ in range(3):
            q = np.frombuffer(raw, "<i2", k, pos).reshape(h, w)
            pos += 2 * k
            layers.append(np.where(known, base + q.astype(np.float64) / 1000.0, np.nan))
        tiles.append(TileData(origins[oi], ty, tx, ver, count, *layers))
    return origins[sender_i], tiles


def encode_digest(sender: str, versions: dict[str, np.ndarray]) -> bytes:
    """Serialize the tile versions a robot holds, per origin robot."""
    parts = [struct.pack("<B", len(sender.encode())) + sender.encode(),
             struct.pack("<B", len(versions))]
    for origin in sorted(versions):
        b = origin.encode()
        v = np.asarray(versions[origin], dtype="<u4")
        parts.append(struct.pack("<BHH", len(b), *v.shape) + b + v.tobytes())
    return _DIGEST + zlib.compress(b"".join(parts), 6)


def decode_digest(blob: bytes) -> tuple[str, dict[str, np.ndarray]]:
    """Inverse of :func:`encode_digest`: (sender, versions per origin)."""
    if blob[:4] != _DIGEST:
        raise ValueError("not a map digest")
    raw = zlib.decompress(blob[4:])
    n = raw[0]
    sender = raw[1 : 1 + n].decode()
    pos = 1 + n
    count = raw[pos]
    pos += 1
    out = {}
    for _ in range(count):
        ln, th, tw = struct.unpack_from("<BHH", raw, pos)
        pos += 5
        origin = raw[pos : pos + ln].decode()
        pos += ln
        out[origin] = np.frombuffer(raw, "<u4", th * tw, pos).reshape(th, tw).astype(np.int64)
        pos += 4 * th * tw
    return sender, out


class MapShare:
    """One robot's side of map sharing: what to send, what was received, the merged view.

    Args:
        robot_id: This robot's id (unique in the team).
        own: The robot's own map (its lidar's observations only).
        max_tiles: Most tiles in one update (the rest wait for the next one).

    Attributes:
        merged: The planning view (own + received), a :class:`GridMap` on the same grid.
        bytes_sent: Bytes of all updates and digests made so far.
        bytes_received: Bytes of all messages received so far.
    """

    def __init__(self, robot_id: str, own: GridMap, max_tiles: int = 64) -> None:
        self.robot_id = robot_id
        self.own = own
        self.max_tiles = max_tiles
        self.merged = GridMap(own.spec, own.config)
        # Received tiles: (ty, tx) -> origin -> newest copy.
        self._remote: dict[tuple[int, int], dict[str, TileData]] = {}
        self._sent_version = np.zeros(own.tile_shape, np.int64)
        self._merged_own_version = np.zeros(own.tile_shape, np.int64)
        self.bytes_sent = 0
        self.bytes_received = 0

    # -- local side --------------------------------------------------------------------

    def refresh_local(self) -> int:
        """Fold the own map's changed tiles into the merged view; returns tiles re-merged.

        Call after :meth:`GridMap.insert` (cheap when nothing changed).
        """
        changed = np.argwhere(self.own.tile_version != self._merged_own_version)
        self._remerge([(int(ty), int(tx)) for ty, tx in changed])
        self._merged_own_version[...] = self.own.tile_version
        return len(changed)

    def make_update(self, max_bytes: int | None = None) -> bytes | None:
        """An update with the own tiles changed since they were last sent, or None.

        Args:
            max_bytes: Byte budget of the message; tiles that don't fit wait (oldest
                unsent first next time).
        """
        blob = self.update_since(self._sent_version, self.max_tiles, max_bytes)
        if blob is not None:
            self.bytes_sent += len(blob)
        return blob

    def update_since(self, sent: np.ndarray, max_tiles: int, max_bytes: int | None) -> bytes | None:
        """An update of the own tiles newer than ``sent`` (tile versions, updated in place
        for the tiles it carries), longest-waiting first; None when nothing is newer or not
        even one tile fits ``max_bytes``."""
        dirty = np.argwhere(self.own.tile_version > sent)
        if len(dirty) == 0:
            return None
        # Longest-waiting first: lowest sent version relative to the current one.
        lag = self.own.tile_version[tuple(dirty.T)] - sent[tuple(dirty.T)]
        dirty = dirty[np.argsort(-lag, kind="stable")][:max_tiles]
        tiles = [tile_from_map(self.own, self.robot_id, int(ty), int(tx)) for ty, tx in dirty]
        blob = encode_update(self.robot_id, tiles)
        while max_bytes is not None and len(blob) > max_bytes and len(tiles) > 1:
            tiles = tiles[: len(tiles) // 2]
            blob = encode_update(self.robot_id, tiles)
        if max_bytes is not None and len(blob) > max_bytes:
            return None
        for t in tiles:
            sent[t.ty, t.tx] = t.version
        return blob

    def make_digest(self) -> bytes:
        """The tile versions this robot holds, per origin (for peers to resend what's missing)."""
        versions = {self.robot_id: self.own.tile_version}
        for (ty, tx), held in self._remote.items():
            for origin, t in held.items():
                v = versions.setdefault(origin, np.zeros(self.own.tile_shape, np.int64))
                v[ty, tx] = t.version
        blob = encode_digest(self.robot_id, versions)
        self.bytes_sent += len(blob)
        return blob

    # -- remote side -------------------------------------------------------------------

    def receive(self, blob: bytes) -> int:
        """Apply an update or a digest from a peer; returns the number of tiles applied."""
        self.bytes_received += len(blob)
        if blob[:4] == _DIGEST:
            mark_behind(self._sent_version, self.robot_id, self.own.tile_version, blob)
            return 0
        _, tiles = decode_update(blob)
        touched = []
        for t in tiles:
            if t.origin == self.robot_id:
                continue
            held = self._remote.setdefault((t.ty, t.tx), {})
            cur = held.get(t.origin)
            if cur is not None and cur.version >= t.version:
                continue
            held[t.origin] = t
            touched.append((t.ty, t.tx))
        self._remerge(sorted(set(touched)))
        return len(touched)

    def _remerge(self, tiles: list[tuple[int, int]]) -> None:
        """Recombine own + remote raw statistics of some tiles, then re-derive them at once."""
        if not tiles:
            return
        nx = self.own.spec.shape[1]
        cells = []
        own, merged = self.own, self.merged
        done = set(tiles)
        copied: list[tuple[int, int]] = []
        for ty, tx in tiles:
            window = own.tile_window(ty, tx)
            iy0, iy1, ix0, ix1 = window
            sl = np.s_[iy0:iy1, ix0:ix1]
            remote = self._remote.get((ty, tx))
            if not remote:
                merged.set_raw(window, own.count[sl], own.sum_z[sl], own.zmin[sl],
                               own.zmax[sl], derive=False)
                if not any(self._remote.get((ty + dy, tx + dx))
                           for dy in (-1, 0, 1) for dx in (-1, 0, 1)):
                    # Nothing received here or next door: the merged tile *is* the own
                    # tile, derived layers included — copy instead of re-deriving.
                    for name in ("elevation", "slope", "step", "roughness", "cost"):
                        getattr(merged, name)[sl] = getattr(own, name)[sl]
                    merged._epad[iy0 + 1 : iy1 + 1, ix0 + 1 : ix1 + 1] = own.elevation[sl]
                    copied.append((ty, tx))
                    continue
            else:
                count = self.own.count[sl].astype(np.int64)
                sum_z = self.own.sum_z[sl].copy()
                zmin = self.own.zmin[sl].copy()
                zmax = self.own.zmax[sl].copy()
                # Sorted origins: float sums come out bit-identical whatever the arrival order.
                for origin in sorted(remote):
                    t = remote[origin]
                    known = t.count > 0
                    c = t.count.astype(np.int64)
                    count += c
                    sum_z += np.where(known, t.mean * c, 0.0)
                    zmin = np.where(known, np.minimum(zmin, t.zmin), zmin)
                    zmax = np.where(known, np.maximum(zmax, t.zmax), zmax)
                self.merged.set_raw(window, count.astype(np.int32), sum_z, zmin, zmax,
                                    derive=False)
            yy, xx = np.mgrid[iy0:iy1, ix0:ix1]
            cells.append((yy * nx + xx).ravel())
        # An own change re-derives the border cells of the next tiles too (3x3
        # neighbourhoods), without bumping their versions: refresh those as well.
        tty, ttx = own.tile_shape
        for ty, tx in copied:
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    nb = (ty + dy, tx + dx)
                    if nb in done or not (0 <= nb[0] < tty and 0 <= nb[1] < ttx):
                        continue
                    done.add(nb)
                    iy0, iy1, ix0, ix1 = own.tile_window(*nb)
                    sl = np.s_[iy0:iy1, ix0:ix1]
                    if not any(self._remote.get((nb[0] + a, nb[1] + b))
                               for a in (-1, 0, 1) for b in (-1, 0, 1)):
                        for name in ("elevation", "slope", "step", "roughness", "cost"):
                            getattr(merged, name)[sl] = getattr(own, name)[sl]
                    else:
                        yy, xx = np.mgrid[iy0:iy1, ix0:ix1]
                        cells.append((yy * nx + xx).ravel())
        if cells:
            merged.update_cells(np.concatenate(cells))


def mark_behind(sent: np.ndarray, origin: str, current: np.ndarray, digest: bytes) -> None:
    """Mark as unsent (in ``sent``, in place) the tiles of ``origin`` that a peer's digest
    shows it holds older copies of, so they go out again."""
    _, versions = decode_digest(digest)
    # An origin missing from the digest means the peer holds none of its tiles.
    held = versions.get(origin, np.zeros_like(sent))
    if held.shape == sent.shape:
        behind = held < current
        sent[behind] = np.minimum(sent[behind], held[behind])


class MapUplink:
    """A robot's own map tiles to mission control, over its narrow, delayed link.

    Mission control's link is ~1/10 of the robots' radio and also carries the task sync, the
    images and the results, so its map arrives in small frames at a slow rate and lags the
    robots' (which is what mission control really knows). It keeps its own record of what
    was sent (independent of the team's), healed by the digests mission control sends back.

    Args:
        share: The robot's map share (its own map and id).
        period_s: Seconds between frames.
        max_bytes: Byte budget of a frame (a frame holds the link for ``max_bytes /
            bandwidth`` seconds; small frames keep urgent traffic from waiting behind it).
        max_tiles: Most tiles in a frame.
    """

    def __init__(self, share: MapShare, period_s: float, max_bytes: int, max_tiles: int = 16) -> None:
        self.share = share
        self.period_s = period_s
        self.max_bytes = max_bytes
        self.max_tiles = max_tiles
        self._sent = np.zeros(share.own.tile_shape, np.int64)
        self._next = 0.0
        self.bytes_sent = 0

    def due(self, now: float) -> bytes | None:
        """The next frame when one is due and some own tile is newer than sent, else None."""
        if now < self._next:
            return None
        self._next = now + self.period_s
        blob = self.share.update_since(self._sent, self.max_tiles, self.max_bytes)
        if blob is not None:
            self.bytes_sent += len(blob)
        return blob

    def receive_digest(self, blob: bytes) -> None:
        """Mission control's digest: resend what it lacks.

        Raises:
            ValueError: Not a digest, or malformed.
        """
        if blob[:4] != _DIGEST:
            raise ValueError("mission control's map frame is not a digest")
        mark_behind(self._sent, self.share.robot_id, self.share.own.tile_version, blob)


def coverage_fraction(
    observed_masks: Sequence[np.ndarray], arena_polygon: np.ndarray, grid: GridSpec
) -> float:
    """Team coverage: the fraction of arena cells that some robot actually observed.

    Args:
        observed_masks: Each robot's own observed mask (ny, nx) on ``grid`` (own maps, not
            merged views, so a cell counts because a robot saw it).
        arena_polygon: Mission area polygon (N, 2).
        grid: The grid the masks live on.

    Returns:
        Observed arena cells / arena cells, in [0, 1].
    """
    arena = grid.polygon_mask(arena_polygon)
    if not arena.any():
        return 0.0
    union = np.zeros(grid.shape, dtype=bool)
    for m in observed_masks:
        union |= m
    return float((union & arena).sum() / arena.sum())
