"""Evaluation terms of indoor missions: ``floor``, ``radiation``, ``dead_zones``.

* ``floor`` — the share of the floor (rooms' insides less walls and equipment: the world's
  ``floor`` field, at the mapping cells' centres) that some robot observed itself.
* ``radiation`` — the team's dose map at mission control against the truth: on every
  visited cell (≥ ``MIN_CELL_S`` of counting) the relative error ``|Ĥ − H| / H``, ``H`` the
  true rate at the readings' time-weighted mean position in the cell; the located sources
  and each true source's distance to the nearest one; each robot's accumulated dose.
* ``dead_zones`` — the robots' outbox messages: how many were made, how many with no link
  (in a dead zone, or anywhere out of mission control's reach), how many mission control
  received, how long they waited, and the return-to-comm trips.
* ``fixtures`` — every valve and button of the world: a valve's joint at the end of the run
  (closed, read from the physics alone; a button springs back, so its press is the arm's
  joint reading at the time), its task, who worked it, when the robot
  saw its joint verified, the manipulation's time (arm command → joint verified, tool out)
  and when mission control received the result.
"""

from __future__ import annotations

import math
import re

import numpy as np

from missions.evaluation import RunRecord, register_term
from missions.indoor_control import FixtureDesk, OutboxReceiver, RadiationDesk, source_of

#: Cells with less counting time than this are left out of the map error (s).
MIN_CELL_S = 5.0
_QUEUED = re.compile(r"^(\w+) queued message (\d+) on (\w+) (in a dead zone|with a link)$")
_TRIP = re.compile(r"^(\w+) created return_to_comm ")
_WORKED = re.compile(r"^(\w+) (?:closed|pressed) (valve|button) ([^,\s]+), verified by its joint$")


def _stats(v: list[float]) -> dict:
    if not v:
        return {"n": 0, "mean": None, "median": None, "p90": None, "max": None}
    a = np.asarray(v, float)
    return {"n": len(v), "mean": round(float(a.mean()), 3),
            "median": round(float(np.median(a)), 3),
            "p90": round(float(np.percentile(a, 90)), 3), "max": round(float(a.max()), 3)}


def floor_term(rec: RunRecord) -> dict:
    """Mapped share of the floor."""
    floor = rec.world.fields.get("floor")
    if floor is None:
        return {"floor_mapped_fraction": None}
    spec = rec.coverage.spec
    ny, nx = spec.shape
    ox, oy = spec.origin
    r = spec.resolution
    cx = ox + (np.arange(nx) + 0.5) * r
    cy = oy + (np.arange(ny) + 0.5) * r
    gx, gy = np.meshgrid(cx, cy)
    mask = np.asarray(floor.value_at(gx, gy)) >= 0.5
    seen = np.zeros(mask.shape, bool)
    for s in rec.sims:
        obs = rec.ledgers[s.name].observed
        if obs is not None:
            seen |= obs
    n = int(mask.sum())
    return {"floor_cells": n,
            "floor_mapped_fraction": round(float((seen & mask).sum()) / n, 4) if n else None}


def radiation_term(rec: RunRecord) -> dict:
    """The team's dose map and sources against the truth; the robots' doses."""
    from sim.radiation import RadiationField

    world = rec.world
    plan = getattr(world, "plan", None)
    doses = {s.name: {"dose_usv": round(s.dosimeter.dose_usv, 3),
                      "peak_usv_h": round(s.dosimeter.peak_usv_h, 2)}
             for s in rec.sims if getattr(s, "dosimeter", None) is not None}
    desk = source_of(rec.mc, RadiationDesk)
    out: dict = {"robots": doses}
    if plan is None or desk is None or desk.map is None:
        return {**out, "visited_cells": 0}
    truth = RadiationField(plan, world.walls)
    m = desk.map
    k = desk.sensitivity
    vis = m.seconds >= MIN_CELL_S
    est = m.rates(k)[vis]
    mx, my = m.mean_positions()
    h = np.asarray(truth.rate(mx[vis], my[vis]))
    rel = np.abs(est - h) / h
    # The counting noise alone: σ/N = 1/√N per cell (what a perfect map would still show).
    poisson = 1.0 / np.sqrt(np.maximum(m.counts[vis], 1.0))
    walls = np.array([(p.xmin, p.ymin, p.xmax, p.ymax) for p in world.walls])

    def same_side(a, b) -> bool:
        from worlds.indoor import crossings_many

        return int(crossings_many(walls, np.asarray(a, float)[None], np.asarray(b, float)[None])[0]) == 0

    from autonomy.radiation_map import locate_sources
    from sim.radiation import DETECTOR_Z_M

    found = locate_sources(m, k, z_rel=0.0, same_side=same_side)
    srcs = []
    for s in plan.sources:
        d = [math.hypot(f.x - s.x, f.y - s.y) for f in found]
        i = int(np.argmin(d)) if d else None
        srcs.append({"name": s.name, "x": s.x, "y": s.y,
                     "error_m": round(d[i], 3) if i is not None else None,
                     "found": None if i is None else [round(found[i].x, 2), round(found[i].y, 2)]})
    # Fits round the same source from neighbouring hot spots count once; a fit farther than
    # 1 m from every true source is a false one.
    spurious = sum(1 for f in found
                   if all(math.hypot(f.x - s.x, f.y - s.y) > 1.0 for s in plan.sources))
    return {**out, "visited_cells": int(vis.sum()), "cell_m": m.cell, "spurious_fits": spurious,
            "metric": "per visited cell |estimate - truth| / truth, truth at the readings' "
                      "time-weighted mean position",
            "relative_error": _stats(rel.tolist()),
            "counting_noise_1_over_sqrt_n": _stats(poisson.tolist()),
            "dwell_readings": len(desk.points), "batches": desk.batches,
            "sources": srcs, "located": [[round(f.x, 2), round(f.y, 2), round(f.strength, 1)]
                                         for f in found],
            "detector_z_m": DETECTOR_Z_M}


_STILL = re.compile(r"still queued (.*)$")


def _queued_at_end(rec: RunRecord) -> int | None:
    """Messages still in the robots' outboxes at the end, as the mission's end logged them
    (read from the agents themselves); None when it logged nothing."""
    for _t, kind, text in reversed(rec.events):
        m = _STILL.search(text) if kind == "drain" else None
        if m:
            return sum(int(p.rsplit(" ", 1)[1]) for p in m.group(1).split(", ") if p)
    return None


def _lost(missing: list[tuple[str, int]], queued: int | None,
          left: dict[str, list[int]] | None) -> int | None:
    """Messages neither received nor still in their robot's outbox. By identity where the
    outboxes were read (a message received while its ack is on its way is in both), else
    by count."""
    if left is not None:
        held = {(name, seq) for name, seqs in left.items() for seq in seqs}
        return sum(1 for k in missing if k not in held)
    return None if queued is None else len(missing) - queued


def dead_zones_term(rec: RunRecord) -> dict:
    """Messages made without a link, their fate, their waits; return-to-comm trips."""
    made: dict[tuple[str, int], tuple[float, bool, str]] = {}
    trips: dict[str, int] = {}
    for t, _kind, text in rec.events:
        q = _QUEUED.match(text)
        if q:
            made[(q.group(1), int(q.group(2)))] = (t, q.group(4) == "in a dead zone", q.group(3))
            continue
        tr = _TRIP.match(text)
        if tr:
            trips[tr.group(1)] = trips.get(tr.group(1), 0) + 1
    rx = source_of(rec.mc, OutboxReceiver)
    got = rx.receipts if rx is not None else {}
    dead = [k for k, v in made.items() if v[1]]
    waits = [got[k].received - got[k].created for k in made if k in got]
    waits_dead = [got[k].received - got[k].created for k in dead if k in got]
    missing = [k for k in made if k not in got]
    late = [k for k in missing if rec.t_end - made[k][0] <= 300.0]
    queued = _queued_at_end(rec)
    drain = [(t, text) for t, kind, text in rec.events if kind == "drain"]
    drain_s = None
    if len(drain) >= 2:
        drain_s = round(drain[-1][0] - drain[0][0], 2)
    return {
        "messages": len(made),
        # Nothing is dropped: an outbox keeps a message until mission control acknowledges
        # it. "lost" counts those neither received nor still queued (must be 0).
        "lost": _lost(missing, queued, rec.outbox_left),
        "queued_at_end": queued,
        "drain_s": drain_s,
        "drain_log": [text for _t, text in drain],
        "made_without_link": len(dead),
        "received": sum(1 for k in made if k in got),
        "received_made_without_link": sum(1 for k in dead if k in got),
        # The outbox never drops a message; one not received is still in its robot's outbox
        # at the end. Those made in the last 300 s had little chance to leave.
        "undelivered_at_end": len(missing),
        "undelivered_made_in_last_300_s": len(late),
        "undelivered_made_without_link": sum(1 for k in missing if made[k][1]),
        "duplicates_received": rx.duplicates if rx is not None else 0,
        "wait_s": _stats(waits),
        "wait_s_made_without_link": _stats(waits_dead),
        "return_to_comm_trips": trips,
    }


def fixtures_term(rec: RunRecord) -> dict:
    """Valves and buttons: the joint at the end, the task, who, when, how long."""
    from worlds.valves import find_fixtures

    desk = source_of(rec.mc, FixtureDesk)
    if desk is None or not rec.sims:
        return {"fixtures": 0}
    scene = rec.sims[0].scene
    found = find_fixtures(scene.model)
    worked: dict[str, tuple[float, str]] = {}
    for t, _kind, text in rec.events:
        m = _WORKED.match(text)
        if m and m.group(3) not in worked:
            worked[m.group(3)] = (t, m.group(1))
    moved = getattr(getattr(rec.mc, "actions", None), "assigned", {}) or {}
    out = {}
    for key, tid in desk.tasks.items():
        while tid in moved and moved[tid] != tid:  # an operator gave it to a robot
            tid = moved[tid]
        f = found.get(key)
        task = rec.mc.db.get(tid)
        res = desk.done.get(tid, {})
        w = worked.get(tid)
        out[key] = {
            "task": tid, "kind": f.kind if f else None,
            # A button is momentary: its spring returns it once the tool is out, so only
            # the arm's reading at the press (verified_at_s) shows it; a valve stays shut.
            "joint_done": (bool(f is not None and f.done(scene.data)) if key.split("/")[1]
                           == "valve" else None),
            "joint": round(f.position(scene.data), 4) if f else None,
            "goal": round(f.goal, 4) if f else None,
            "able": desk.able.get(key, []),
            "assigned_to": task.params.get("robot") if task is not None else None,
            "stage_at_mc": task.stage.name.lower() if task is not None else None,
            "by": w[1] if w else res.get("by"),
            "verified_at_s": round(w[0], 2) if w else None,
            "work_s": round(float(res["work_s"]), 2) if res.get("work_s") is not None else None,
            "received_at_mc_s": round(res["t"], 2) if res else None,
        }
    n = len(out)
    return {"fixtures": n,
            "valves_closed_at_end": sum(bool(v["joint_done"]) for v in out.values()),
            "verified_by_robots": sum(1 for v in out.values() if v["verified_at_s"] is not None),
            "verified_reported": sum(1 for v in out.values() if v["received_at_mc_s"] is not None),
            "by_fixture": out}


register_term("floor", floor_term, builtin=True)
register_term("radiation", radiation_term, builtin=True)
register_term("dead_zones", dead_zones_term, builtin=True)
register_term("fixtures", fixtures_term, builtin=True)
