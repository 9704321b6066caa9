"""Self-righting of a fallen quadruped, in physics: roll to the belly, legs under, stand.

Real Spot and ANYmal get up after a fall with the same three moves (Boston Dynamics'
"self-right", ANYmal's recovery controller): wait for the body to come to rest, roll onto
the belly if lying on a side or the back, bring the feet under the hips with the body
still down, then push the body up to stand height. Here each move is a set of joint
targets for the position servos — the ground, the legs' torque limits and friction decide
whether it works, so a recovery can fail and is tried again (``max_tries``).

The roll. Leaning on its lower legs (tilted less than ``lever_tilt``) it levers: the
lower legs stretch and abduct outward, pushing the low side up, the upper legs fold and
spread to land on. Lying flat on a side it swings the legs back — a move found by trying
poses from rest (Spot lying still on its side, the legs as they landed): every thigh swings
round towards the body's back (hip flexion near its limit, knee nearly straight), the low
legs with the abduction at zero so they slide over the ground instead of digging in, the
upper legs abducted away from the ground; then the low legs abduct towards the ground, and
the body tips over its lower belly edge onto the belly. Every second try tucks the upper
legs instead (knees fully bent). The joint angles take their signs from the standing pose,
so legs with mirrored hind joints (ANYmal) make the same move. Swings that rock a body lying
still on its side (the earlier "pump") did not roll it over.

Phased rolls (``RecoveryParams.side_phases``) replace those moves with a sequence of poses per
leg group: ANYmal's from a side, Spot's from its back and its sides alike (the lower side's
knees kick the body up, then it stands on its legs upside down and topples onto its belly),
each pose blended in (``phase_blend``) so the feet do not strike into the heightfield, and
the legs tucked before the fold (``fold_tuck_s``) so they swing under the body close to the
hips (docs/design.md §4.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robots.quadruped.builder import QuadrupedDims
from robots.quadruped.ik import leg_ik

#: Columns LF, RF, LH, RH: +1 for the left legs, -1 for the right.
_SIDE = np.array([1.0, -1.0, 1.0, -1.0])

#: One leg group's pose in a roll: (abduction fraction, hip flexion rad, knee rad).
Pose3 = tuple[float, float, float]


def _ease(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    """From ``a`` to ``b`` along a smoothstep (zero rate at both ends), u in [0, 1] (clamped)."""
    u = min(max(u, 0.0), 1.0)
    return a + (b - a) * (u * u * (3.0 - 2.0 * u))


@dataclass(frozen=True)
class RecoveryParams:
    """Timing and poses of the self-righting moves.

    Attributes:
        settle_s: Time to let the body come to rest after the fall, s.
        roll_s: Time of one roll attempt, s.
        fold_s: Time to bring the feet under the hips, body down, s.
        stand_s: Time to push the body up to stand height, s.
        hold_s: Time standing still and upright before walking again, s.
        fold_height: Feet this fraction of the stand height below the hips while folded.
        upright_tilt: Tilt under which the body counts as on its belly (no roll needed), rad.
        done_tilt: Tilt under which a stood-up body counts as upright, rad.
        done_height: Fraction of the stand height above ground a stood-up body reaches.
        max_tries: Attempts (roll + stand) before the robot reports itself lost.
        rolled_tilt: Tilt under which a roll counts as done.
        lever_tilt: A roll that starts under this tilt levers (the body leans on its lower
            legs, which push it up); one that starts tilted more swings the legs back.
        roll_stretch: Feet this fraction of the stand height from the hips while levering
            (past full stretch is clamped to it).
        fold_spread: Feet this much wider apart sideways while folded, m (tapering to the
            standing pose as the body rises).
        lever_hfe: Hip flexion of the roll, rad (magnitude; its sign is the standing
            pose's, clipped to the joint range): the thighs point past the horizontal
            towards the body's back.
        lever_kfe: Knee angle of the roll's straight legs, rad (magnitude).
        tuck_kfe: Knee angle of tucked upper legs, rad (magnitude).
        swing_s: Time the roll swings the legs round before the low legs press down, s.
        back_roll: Roll about the body's long axis past which the body lies on its back
            (or nearly): the roll first shifts the legs' weight towards a side, rad.
        back_s: Time of that shift, s (then the side roll follows).
        side_phases: The side roll as a sequence of poses, each ``(low, up)``: the legs of
            the lower side and of the upper side as (abduction, hip flexion, knee) —
            abduction as a fraction of its range, +1 towards the lower side's limit, -1 the
            other way; hip flexion and knee in rad, signed as the standing pose's. None:
            the swing-back and lever moves above.
        phase_s: Time of each of ``side_phases``, s (the last is held to ``roll_s``).
        phase_blend: Each of ``side_phases`` is reached by a smooth blend over this long
            from the one before (the first: from the joints as the roll starts), s (0: a
            step). Stepped, Spot's feet struck the flat heightfield and sank 7 cm into it
            (centres 4 cm under the surface) with no load on the legs; blended, they stay
            on it and carry the body.
        fold_tuck_s: Before the fold, for this long the legs tuck (knees fully bent, no
            abduction, then the thighs swing to the tucked pose), s (0: the fold blends
            straight from the roll's pose). After Spot's phased roll the legs point over
            its back: swung down straight, the hind feet lifted its rear and it tipped
            nose-down 40° and back to the roll.
        tuck_s: Fall reflex: for this long after the fall is detected (before the first
            settle) the legs tuck in — abduction zero, knees fully bent (``tuck_kfe``) —
            s (0: off). Traced (a standing ANYmal shoved over, docs/design.md §4.5):
            with the legs out it landed on its side on its feet, which went 5-8 cm into
            the flat heightfield and were held there by the cells' prism faces
            (kilonewtons; no roll moved it); tucked, nothing catches the body and the
            shove's roll carries it on over its back onto its belly.
    """

    settle_s: float = 1.0
    roll_s: float = 2.5
    fold_s: float = 1.0
    stand_s: float = 1.5
    hold_s: float = 0.5
    fold_height: float = 0.5
    upright_tilt: float = math.radians(35.0)
    done_tilt: float = math.radians(30.0)
    done_height: float = 0.7
    max_tries: int = 4
    rolled_tilt: float = math.radians(25.0)
    lever_tilt: float = math.radians(70.0)
    roll_stretch: float = 1.5
    fold_spread: float = 0.08
    lever_hfe: float = 2.3
    lever_kfe: float = 0.25
    tuck_kfe: float = 2.6
    swing_s: float = 1.0
    back_roll: float = math.radians(120.0)
    back_s: float = 1.5
    side_phases: tuple[tuple[Pose3, Pose3], ...] | None = None
    phase_s: float = 1.0
    phase_blend: float = 0.0
    fold_tuck_s: float = 0.0
    tuck_s: float = 0.0


class SelfRighting:
    """The get-up sequence as a state machine on sim time.

    Args:
        dims: The robot's dimensions (its legs' geometry and standing pose).
        params: Timing and poses.
    """

    SETTLE, ROLL, FOLD, STAND, HOLD, DONE, FAILED = range(7)

    def __init__(self, dims: QuadrupedDims, params: RecoveryParams | None = None) -> None:
        self.dims = dims
        self.params = params or RecoveryParams()
        self.geo = dims.geometry()
        self._stand_feet = dims.stand_feet()
        ranges = dims.joint_ranges()
        self._lo, self._hi = ranges[..., 0], ranges[..., 1]
        # The lever and tuck poses' joint signs follow the standing pose (mirrored hind
        # joints flip them).
        sgn = np.sign(dims.stand_angles())
        sgn[sgn == 0] = 1.0
        p = self.params
        self._lever_hfe = np.clip(sgn[1] * p.lever_hfe, self._lo[1], self._hi[1])
        self._lever_kfe = np.clip(sgn[2] * p.lever_kfe, self._lo[2], self._hi[2])
        self._tuck_kfe = np.clip(sgn[2] * p.tuck_kfe, self._lo[2], self._hi[2])
        # The fall reflex's pose: legs under the hips, no abduction, knees fully bent.
        tuck = leg_ik(self.geo, self._stand_feet)
        tuck[0] = 0.0
        tuck[2] = self._tuck_kfe
        self._tuck = np.clip(tuck, self._lo, self._hi)
        self._tuck_until = -math.inf
        self._sgn = sgn
        self.state = self.DONE
        self.tries = 0
        self._t0 = 0.0
        self._side = 1.0
        self._lean = False
        self._side_t0: float | None = None
        self._back_t0 = 0.0
        self._from: np.ndarray | None = None
        self._tilt = math.pi  # the last tilt seen (unknown: taken as fallen over)
        self._settle_tilted = True

    @property
    def active(self) -> bool:
        """Whether a recovery is under way."""
        return self.state not in (self.DONE, self.FAILED)

    @property
    def failed(self) -> bool:
        """Whether the robot gave up after ``max_tries``."""
        return self.state == self.FAILED

    def start(self, t: float, q: np.ndarray, rot: np.ndarray | None = None) -> None:
        """Begin after a fall at sim time ``t``, the joints at ``q`` (3, 4), the base
        rotation ``rot`` (3, 3; world from body), if known: a body already on its back
        (rolled past ``back_roll``) does not tuck its legs (``tuck_s``)."""
        self.tries = 0
        p = self.params
        on_back = rot is not None and abs(math.atan2(-float(rot[2, 1]),
                                                     float(rot[2, 2]))) > p.back_roll
        self._tuck_until = t + (0.0 if on_back else p.tuck_s)
        if rot is not None:
            self._tilt = math.acos(min(1.0, max(-1.0, float(rot[2, 2]))))
        self._enter(self.SETTLE, t, q)

    def _enter(self, state: int, t: float, q: np.ndarray) -> None:
        if state == self.SETTLE:
            self._settle_tilted = self._tilt > self.params.upright_tilt
        self.state = state
        self._t0 = t
        self._from = q.copy()

    def _pose(self, height_frac: float, spread: float = 0.0) -> np.ndarray:
        """Joint angles with the feet under the hips, ``height_frac`` × stand height below,
        and ``spread`` metres farther out sideways (a wider base while low)."""
        feet = self._stand_feet.copy()
        feet[1] += _SIDE * spread
        feet[2] = -self.dims.stand_height * height_frac + self.dims.foot_radius
        return leg_ik(self.geo, feet)

    def _roll_pose(self, lower: float, press: bool) -> np.ndarray:
        """Joint targets of the roll with the ``lower`` side down (+1: the left).

        Args:
            lower: +1 when the body lies on its left side, -1 on its right.
            press: Second phase: the low legs abduct towards the ground.
        """
        q = np.empty((3, 4))
        low = _SIDE == lower
        # A leg pointing towards the back moves its foot to the body's right for positive
        # abduction (the opposite of a leg pointing down).
        lim = np.where(lower > 0, self._hi[0], self._lo[0])  # upper legs: away from the ground
        press_to = np.where(lower > 0, self._lo[0], self._hi[0])
        q[0] = np.where(low, press_to if press else 0.0, lim)
        q[1] = self._lever_hfe
        q[2] = self._lever_kfe
        if self.tries % 2:
            q[1] = np.where(low, q[1], 0.0)  # the other pose: the upper legs tucked
            q[2] = np.where(low, q[2], self._tuck_kfe)
        return np.clip(q, self._lo, self._hi)

    def _group_pose(self, lower: float, low: Pose3, up: Pose3) -> np.ndarray:
        """Joint targets from one pose per leg group (the lower side's legs, the upper
        side's); see ``RecoveryParams.side_phases``."""
        q = np.empty((3, 4))
        for i in range(4):
            u, hfe, kfe = low if _SIDE[i] == lower else up
            lo, hi = self._lo[0, i], self._hi[0, i]
            # Towards the lower side is +y on the left (the high end of the range), -y on
            # the right: the range read from the lower side's point of view.
            near, far = (hi, lo) if lower > 0 else (lo, hi)
            q[0, i] = u * near if u > 0 else -u * far
            q[1, i] = self._sgn[1, i] * hfe
            q[2, i] = self._sgn[2, i] * kfe
        return np.clip(q, self._lo, self._hi)

    def _phased(self, t: float) -> np.ndarray:
        """The phased side roll's joint targets at sim time ``t`` (``side_phases``, each
        blended in over ``phase_blend`` from the one before)."""
        p = self.params
        phases = p.side_phases or ()
        el = t - (self._side_t0 if self._side_t0 is not None else t)
        k = min(int(el / p.phase_s), len(phases) - 1)
        goal = self._group_pose(self._side, *phases[k])
        if p.phase_blend <= 0.0:
            return goal
        prev = self._from if k == 0 else self._group_pose(self._side, *phases[k - 1])
        return _ease(prev, goal, (el - k * p.phase_s) / p.phase_blend)

    def _fold_tuck(self, u: float) -> np.ndarray:
        """The fold's tuck at ``u`` in [0, 1] (``fold_tuck_s``): over the first half the
        knees bend fully and the abduction goes to zero, the thighs where they are; over the
        second the thighs swing to the tucked pose (``tuck_s``'s), so the feet pass close
        to the hips instead of sweeping the ground."""
        bent = self._from.copy()
        bent[0] = 0.0
        bent[2] = self._tuck_kfe
        if u < 0.5:
            return _ease(self._from, bent, 2.0 * u)
        return _ease(bent, self._tuck, 2.0 * u - 1.0)

    def _back_pose(self, lower: float) -> np.ndarray:
        """On the back: every leg straight and abducted to its limit towards the side that
        is to go down; the legs' weight tips the body off its back onto that side."""
        straight = (1.0, 0.0, abs(self.params.lever_kfe))
        return self._group_pose(lower, straight, straight)

    def _lever_pose(self, lower: float) -> np.ndarray:
        """Leaning on the lower legs: they stretch and abduct outward, pushing the low side
        up, while the upper legs fold and spread outward to land on."""
        p = self.params
        q = self._pose(p.roll_stretch)
        q[0] = np.where(_SIDE > 0, self._hi[0], self._lo[0])  # every leg outward
        up = _SIDE != lower
        q[:, up] = self._pose(p.fold_height)[:, up]
        q[0, up] = np.where(_SIDE[up] > 0, self._hi[0, up], self._lo[0, up])
        return q

    def targets(self, t: float, rot: np.ndarray, height: float, q: np.ndarray) -> np.ndarray:
        """Joint targets (3, 4) for this tick, advancing the state machine.

        Args:
            t: Sim time.
            rot: (3, 3) base rotation (world from body).
            height: Base height above the ground under it, m.
            q: (3, 4) joint angles now.
        """
        p = self.params
        up = float(rot[2, 2])
        tilt = self._tilt = math.acos(min(1.0, max(-1.0, up)))
        el = t - self._t0
        s = self.state
        # Roll about the body's long axis: 0 upright, +90° on the left side, ±180° on the back.
        phi = math.atan2(-float(rot[2, 1]), up)
        if s == self.SETTLE:
            if t < self._tuck_until:
                # The fall reflex; the settle starts from the tucked pose when it ends.
                self._enter(self.SETTLE, t, self._tuck)
                return self._tuck
            if el >= p.settle_s:
                if tilt > p.upright_tilt:
                    # The lower side: the body's y axis points down on the left side (on
                    # the back, no side is lower: the tries alternate).
                    if abs(rot[2, 1]) > 0.3:
                        self._side = 1.0 if rot[2, 1] < 0.0 else -1.0
                    else:
                        self._side = 1.0 if self.tries % 2 == 0 else -1.0
                    self._lean = tilt < p.lever_tilt
                    self._side_t0 = None if abs(phi) > p.back_roll else t
                    self._back_t0 = t
                    self._enter(self.ROLL, t, q)
                else:
                    self._enter(self.FOLD, t, q)
            if p.side_phases and self._settle_tilted:
                # The phased roll starts from the legs in the standing pose (as it was
                # tuned): they move there while the body settles. (Not on its belly: there
                # the fold sets it on its legs. Spot knocked flat, its legs folded, jumped
                # off them as they straightened, tipped nose-up and landed on its back.)
                return self._blend(self._pose(1.0), el / (0.5 * p.settle_s))
            return self._from
        if s == self.ROLL:
            if tilt <= p.rolled_tilt:
                self._enter(self.FOLD, t, q)
            elif el >= p.roll_s + (0.0 if self._side_t0 is None else self._side_t0 - self._t0):
                self._retry(t, q)
            if self._side_t0 is None:
                if t - self._back_t0 < p.back_s:
                    return self._back_pose(self._side)
                self._side_t0 = t  # off its back: the side roll from here
            if p.side_phases:
                return self._phased(t)
            if self._lean:
                return self._lever_pose(self._side)
            return self._roll_pose(self._side, t - self._side_t0 >= p.swing_s)
        if s == self.FOLD:
            tk = p.fold_tuck_s
            if tilt > p.upright_tilt:
                self._enter(self.SETTLE, t, q)  # tipped back while folding: roll again
            elif el >= p.fold_s + tk:
                self._enter(self.STAND, t, q)
            if el < tk:
                return self._fold_tuck(el / tk)
            goal = self._pose(p.fold_height, p.fold_spread)
            if tk <= 0.0:
                return self._blend(goal, el / p.fold_s)
            return _ease(self._tuck, goal, (el - tk) / p.fold_s)
        if s == self.STAND:
            frac = p.fold_height + (1.0 - p.fold_height) * min(el / p.stand_s, 1.0)
            if el >= p.stand_s:
                if tilt < p.done_tilt and height > p.done_height * self.dims.stand_height:
                    self._enter(self.HOLD, t, q)
                else:
                    self._retry(t, q)
            return self._pose(frac, p.fold_spread * (1.0 - min(el / p.stand_s, 1.0)))
        if s == self.HOLD:
            if tilt > p.upright_tilt:
                self._retry(t, q)
            elif el >= p.hold_s:
                self.state = self.DONE
            return self._pose(1.0)
        return q.copy()

    def _retry(self, t: float, q: np.ndarray) -> None:
        self.tries += 1
        if self.tries >= self.params.max_tries:
            self.state = self.FAILED
            self._from = q.copy()
        else:
            self._enter(self.SETTLE, t, q)

    def _blend(self, goal: np.ndarray, u: float) -> np.ndarray:
        """From the pose at the state's start towards ``goal``, smoothly over u in [0, 1]."""
        return _ease(self._from, goal, u)
