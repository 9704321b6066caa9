"""Stance slips: a loaded foot that slides along what it stands on.

The mars bench's first slip counter counted any robot geom touching a ground tile faster
than 0.3 m/s, which is mostly foot scuffing: swing feet brushing the ground, touch-down
and lift-off. A *stance slip* is what the risk-aware path cost and the cautious slowdown
are meant to avoid: a foot that carries its share of the body (contact normal force of at
least ``LOAD_SHARE`` of the robot's weight over its feet) at two bookkeeping samples in a
row or more, anchored where it first carried load, and whose geom has since moved more
than ``SLIP_M`` horizontally while still loaded. One slip per stance episode; nothing is
counted while the robot is down (a body on the ground is not a foot slipping).

The counter only reads the physics (contacts, geom positions): a run with it is the same
run.
"""

from __future__ import annotations

import mujoco
import numpy as np

#: A loaded foot that slid this far from where it first carried load has slipped, m
#: (the trots' planted feet slide 0.02-0.06 m at the 99.9th percentile on flat ground and
#: rock fields: robots/quadruped/caution.py; touch-down slide is below that).
SLIP_M = 0.08
#: A foot carries load when its contacts' normal force is at least this share of the
#: robot's weight divided by its number of feet.
LOAD_SHARE = 0.25


class StanceSlips:
    """Counts one robot's stance slips from the physics at each bookkeeping sample.

    Args:
        model: The compiled scene.
        prefix: The robot's name prefix in the model (``"spot/"``).
        base_body: Its root body id.
    """

    def __init__(self, model: mujoco.MjModel, prefix: str, base_body: int) -> None:
        own = [g for g in range(model.ngeom)
               if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g])) or "")
               .startswith(prefix)]
        self.own = set(own)
        # Feet: the robot's geoms on bodies without children (the leg chains' ends).
        parents = {int(model.body_parentid[b]) for b in range(model.nbody)}
        feet = [g for g in own if int(model.geom_bodyid[g]) not in parents]
        n_feet = max(len({int(model.geom_bodyid[g]) for g in feet}), 1)
        weight = float(model.body_subtreemass[base_body]) * float(np.linalg.norm(model.opt.gravity))
        self.load_n = LOAD_SHARE * weight / n_feet
        self.count = 0
        #: Horizontal slide of every counted slip, m (at the sample it crossed SLIP_M).
        self.slides: list[float] = []
        self._anchor: dict[int, np.ndarray] = {}
        self._slipped: set[int] = set()
        self._force = np.zeros(6)

    def update(self, model: mujoco.MjModel, data: mujoco.MjData, fallen: bool) -> None:
        """One sample (the mission's 10 Hz bookkeeping)."""
        if fallen:
            self._anchor.clear()
            self._slipped.clear()
            return
        load: dict[int, float] = {}
        own = self.own
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in own and g2 not in own:
                g = g1
            elif g2 in own and g1 not in own:
                g = g2
            else:
                continue
            mujoco.mj_contactForce(model, data, i, self._force)
            load[g] = load.get(g, 0.0) + abs(float(self._force[0]))
        loaded = {g for g, f in load.items() if f >= self.load_n}
        for g in list(self._anchor):
            if g not in loaded:
                del self._anchor[g]
                self._slipped.discard(g)
        for g in loaded:
            xy = data.geom_xpos[g, :2]
            a = self._anchor.get(g)
            if a is None:
                self._anchor[g] = xy.copy()
                continue
            if g in self._slipped:
                continue
            d = float(np.hypot(*(xy - a)))
            if d > SLIP_M:
                self.count += 1
                self.slides.append(round(d, 3))
                self._slipped.add(g)
