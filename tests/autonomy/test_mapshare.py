"""Map sharing: compact tile updates, order-independent merge, digests, coverage."""

from __future__ import annotations

import numpy as np
import pytest

from autonomy.mapping import GridMap, GridSpec
from autonomy.mapshare import (
    MapShare,
    MapUplink,
    coverage_fraction,
    decode_update,
    encode_update,
    tile_from_map,
)
from tests.scenes import lunar, polyline, scans_along

PATHS = {
    "spot": [(6, 8), (30, 8), (30, 20)],
    "anymal": [(40, 40), (20, 38)],
    "husky": [(10, 30), (26, 24)],
}


def _team() -> dict[str, MapShare]:
    world = lunar(0)
    shares = {}
    for i, (name, wps) in enumerate(PATHS.items()):
        own = GridMap.from_bounds(world.terrain.bounds)
        share = MapShare(name, own)
        for s in scans_along(world, polyline(wps), seed=i):
            own.insert(s.points, s.origin)
            share.refresh_local()
        shares[name] = share
    return shares


def _raw(g: GridMap) -> list[np.ndarray]:
    return [g.count, g.sum_z, g.zmin, g.zmax, g.elevation, g.cost]


def test_tile_roundtrip_is_lossless_but_for_millimetres() -> None:
    shares = _team()
    own = shares["spot"].own
    ty, tx = np.argwhere(own.tile_version > 0)[0]
    tile = tile_from_map(own, "spot", int(ty), int(tx))
    sender, (back,) = decode_update(encode_update("spot", [tile]))
    assert sender == "spot" and (back.ty, back.tx, back.version) == (ty, tx, tile.version)
    np.testing.assert_array_equal(back.count, tile.count)
    known = tile.count > 0
    assert known.any() and np.isnan(back.mean[~known]).all()
    for a, b in ((back.mean, tile.mean), (back.zmin, tile.zmin), (back.zmax, tile.zmax)):
        assert np.abs(a[known] - b[known]).max() <= 0.0005 + 1e-9


def test_merge_is_order_independent_and_idempotent() -> None:
    shares = _team()
    # Several rounds: each robot's updates so far, plus newer versions of the same tiles.
    msgs = [s.make_update() for s in shares.values()]
    world = lunar(0)
    extra = shares["spot"]
    for s in scans_along(world, polyline([(30, 20), (30, 30)]), seed=9):
        extra.own.insert(s.points, s.origin)
    msgs.append(extra.make_update())
    msgs = [m for m in msgs if m is not None]
    assert len(msgs) == 4

    views = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        order = list(rng.permutation(len(msgs))) + list(rng.integers(0, len(msgs), 3))
        rx = MapShare("observer", GridMap.from_bounds(world.terrain.bounds))
        for i in order:
            rx.receive(msgs[i])
        views.append(_raw(rx.merged))
    for other in views[1:]:
        for a, b in zip(views[0], other, strict=True):
            np.testing.assert_array_equal(a, b)

    # The merged view is the union of the three robots' observations.
    total = sum(s.own.count.astype(np.int64) for s in shares.values())
    np.testing.assert_array_equal(views[0][0], total)


def test_each_robot_plans_on_its_merged_view() -> None:
    shares = _team()
    for s in shares.values():
        for other in shares.values():
            if other is not s:
                msg = other.make_update()
                if msg is not None:
                    s.receive(msg)
                    other._sent_version[...] = 0  # let every peer get the same update
    union = np.any([s.own.observed for s in shares.values()], axis=0)
    for s in shares.values():
        np.testing.assert_array_equal(s.merged.observed, union)
        assert s.merged.observed.sum() > s.own.observed.sum()
        # Where only this robot looked, the merged view equals its own map.
        only = s.own.observed & ~np.any(
            [o.own.observed for o in shares.values() if o is not s], axis=0
        )
        np.testing.assert_allclose(s.merged.elevation[only], s.own.elevation[only])


def test_updates_are_compact_and_counted() -> None:
    share = _team()["spot"]
    blob = share.make_update()
    assert blob is not None
    n_tiles = int((share.own.tile_version > 0).sum())
    cells = n_tiles * 16 * 16
    assert len(blob) < cells * 3.0  # raw layers would be 8 bytes per cell
    assert share.bytes_sent == len(blob)
    assert share.make_update() is None  # nothing changed since
    rx = MapShare("rx", GridMap.from_bounds(lunar(0).terrain.bounds))
    rx.receive(blob)
    assert rx.bytes_received == len(blob)


def test_byte_budget_splits_updates() -> None:
    share = _team()["anymal"]
    sizes = []
    while (blob := share.make_update(max_bytes=2000)) is not None:
        sizes.append(len(blob))
    assert len(sizes) > 1 and max(sizes) <= 2000
    assert not (share.own.tile_version > share._sent_version).any()


def test_lost_update_is_resent_after_a_digest() -> None:
    shares = _team()
    a, b = shares["spot"], shares["husky"]
    lost = a.make_update()
    assert lost is not None
    assert a.make_update() is None
    a.receive(b.make_digest())  # b says it holds none of a's tiles
    again = a.make_update()
    assert again is not None
    assert b.receive(again) > 0
    a_tiles = a.own.tile_version > 0
    b.receive(a.make_digest())
    a.receive(b.make_digest())
    assert a.make_update() is None  # b is up to date now
    assert b.merged.observed[a.own.observed].all() and a_tiles.any()


def test_coverage_fraction_counts_the_union_inside_the_arena() -> None:
    spec = GridSpec.from_bounds((0.0, 0.0, 10.0, 10.0), 1.0)
    arena = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 5.0]])  # lower half
    a = np.zeros(spec.shape, bool)
    b = np.zeros(spec.shape, bool)
    a[0:2, :] = True  # 20 arena cells
    b[1:3, :5] = True  # 5 new arena cells (row 1 overlaps)
    b[8, :] = True  # outside the arena: does not count
    assert coverage_fraction([a, b], arena, spec) == 25 / 50
    assert coverage_fraction([], arena, spec) == 0.0


def test_merged_view_without_peers_equals_own_map() -> None:
    share = _team()["husky"]
    for a, b in zip(_raw(share.merged), _raw(share.own), strict=True):
        np.testing.assert_array_equal(a, b)
    # Re-deriving from scratch changes nothing (the fast copy path is exact).
    before = [a.copy() for a in _raw(share.merged)]
    share.merged.update_derived(None)
    for a, b in zip(before, _raw(share.merged), strict=True):
        np.testing.assert_array_equal(a, b)


def test_uplink_fills_mission_controls_map_within_its_byte_budget() -> None:
    """Mission control's map grows only by the frames its link delivered, each within the
    frame budget, with its own record of what was sent (the team's is untouched)."""
    spot = _team()["spot"]
    mc = MapShare("mc", GridMap.from_bounds(lunar(0).terrain.bounds))
    up = MapUplink(spot, period_s=5.0, max_bytes=2500)
    sizes, t = [], 0.0
    assert up.due(t) is not None and up.due(t + 1.0) is None  # not due again within 5 s
    t += 5.0
    while (blob := up.due(t)) is not None:
        sizes.append(len(blob))
        mc.receive(blob)
        t += 5.0
    assert len(sizes) > 3 and max(sizes) <= 2500
    assert (spot._sent_version == 0).all()  # the robots' own sending is independent
    # The first frame was "lost" (never received): mission control lacks those tiles until
    # its digest asks for them again.
    assert not mc.merged.observed[spot.own.observed].all()
    up.receive_digest(mc.make_digest())
    t += 5.0
    while (blob := up.due(t)) is not None:
        mc.receive(blob)
        t += 5.0
    assert mc.merged.observed[spot.own.observed].all()
    assert not mc.merged.observed[~spot.own.observed].any()  # nothing it was not sent


def test_uplink_rejects_a_frame_that_is_not_a_digest() -> None:
    spot = _team()["spot"]
    up = MapUplink(spot, period_s=5.0, max_bytes=2500)
    with pytest.raises(ValueError, match="not a digest"):
        up.receive_digest(spot.make_update())
