"""Collision-constraint generation: safety rectangle, cases A-E, chance-constraint tightening.

For every prediction step ``k = 1..N`` one half-plane ``q_y d_k + q_x s_k + q_t <= 0`` on the
EV's position, built from the EV's *current* state and the predicted TV mean and variance at
step ``k`` (the paper's ``method.tex``, after Brüdigam et al. 2021b).

Safety rectangle (about the predicted TV centre, for the EV's *centre*; half-dimensions):

* rear extent ``a_r = l_veh + ã_r + e_x`` with ``ã_r = c_a max(v_EV^2 - v_TV^2, 0) / (2 b)``: a
  share ``c_a`` of the difference of the two cars' braking distances at deceleration
  ``b = 15`` (the EV's brake limit) — the faster the EV closes in, the earlier it must be
  beside the TV;
* front extent ``l_veh + e_x + front_margin`` (past it, the EV is ahead and step ``k`` has no
  constraint; the margin keeps the EV from swinging back while its tail is still beside the TV);
* half-width ``b_r = w_veh + eps_safe + e_y`` (so a satisfied constraint leaves ``eps_safe``
  between the bodies); on a circuit plus both bodies' yaw, ``l_veh/2 (|sin φ_k| + |sin ψ_k|)``
  with the EV's expected heading ``φ_k`` and the TV's ``ψ_k = atan2(vy, vx)`` (in a slow corner the
  body holds ``φ = -α``, up to 0.2 rad; measured: collisions in hairpins with the road-aligned
  rectangle's 2.5 m between the centres); with option ``arc_stretch="rectangle"`` the car lengths
  (``l_veh``, ``front_margin``) in arc length at the inner of the two cars' offsets
  (:func:`arc_stretch`; not the default: measured worse in traffic, README).

Tightening for the chance constraint ``Pr(no overlap) >= beta`` with the step's Gaussian
TV position: ``e_x = sigma_x sqrt(eta)``, ``e_y = sigma_y sqrt(eta)``, ``eta = chi2.ppf(beta, 2)
= -2 ln(1 - beta)`` (the ``beta``-ellipse of a 2-D Gaussian). The paper pairs ``e_x`` with the
width; the width is lateral, so here it takes ``e_y``.

Cases (``tab:constraint_cases``):

====  ==========================================  =========================================
case  EV w.r.t. TV                                constraint
====  ==========================================  =========================================
A     far away (gap > ``far_gap``) or passed      none (all-zero rows)
B     left of the TV, passes left                 inclined (pos.) through the rear-left corner
C     right of the TV, passes right               inclined (neg.) through the rear-right corner
D     left of the TV, left blocked by road edge   inclined (neg.): plan to pass on the right
E     right of the TV, right blocked              inclined (pos.): plan to pass on the left
F     circuits: centre behind, no side open;      follow: ``s_k <= x_k - front_k`` (stay behind)
      several TVs: the gap choice's "no gap now"
====  ==========================================  =========================================

The inclined line passes through the rear corner on the pass side with slope at least
``c_sd`` and steep enough that the EV's current position satisfies it with ``slope_margin``;
at step ``k`` it is levelled to horizontal once the EV's predicted ``s_k`` reaches the corner
(the EV is alongside). A side counts as blocked when the rectangle's edge on that side comes
within ``block_margin`` of the road limit at any step. With ``side_memory`` the chosen pass
side is kept until it is blocked while the other side is open (and for at least
``switch_dwell`` steps after a switch; never against the EV's own sideways motion when the
switch cannot be completed, :meth:`ConstraintGenerator.side_reachable`), and locked once the gap is
below ``lock_gap`` or the EV is inside the rectangle's rear extent (without memory B and D
alternate and the QP keeps failing). A row is levelled only if the EV can be beside the corner
by that step (``lateral_reach`` per step); otherwise it inclines through the corner of the
TV's *body* (``x - front``): get beside the TV or stay behind it. Rows are normalised to ``|(q_y, q_x)| = 1``,
so a row's value (and the QP slack) is a distance in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agents.smpc.constraint_tuning import ConstraintGeometry, ConstraintTuning
from gp_overtake_env.traffic import arc_factor

NEVER = 1 << 30
"""Steps since the last switch before any switch."""
FOLLOW = "follow"
"""The ``side`` that asks for no pass now: stay behind the TV (rows of case F)."""
FOLLOW_BODY_MARGIN = 1.0
"""[m] With ``follow_from_body``: bumper room beyond the TV's body that falling in behind it leaves."""


@dataclass(frozen=True)
class SafetyRectangle:
    """Per-step safety rectangles about the predicted TV centres (arrays of shape ``(N,)``)."""

    center_x: np.ndarray
    center_y: np.ndarray
    rear: np.ndarray
    front: np.ndarray
    half_width: np.ndarray
    spread: np.ndarray
    """``e_x``: the longitudinal spread of the tightening, part of both ``rear`` and ``front``."""


@dataclass
class ConstraintSet:
    """The rows for one QP plus what produced them."""

    rows: np.ndarray
    """``(N, 3)``: ``(q_y, q_x, q_t)`` for steps ``k = 1..N``; all-zero rows are inactive."""
    case: str
    side: str | None
    rectangles: SafetyRectangle
    levelled: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    """``(N,)`` whether step ``k``'s row is horizontal."""
    rooms: tuple[float, float] = (math.inf, math.inf)
    """Case F: the room ``(left, right)`` [m] the rectangles leave the EV's centre beside it."""


def tighten_constraints(var_x: np.ndarray, var_y: np.ndarray, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Chance-constraint tightening ``(e_x, e_y) = (sigma_x, sigma_y) sqrt(eta)``."""
    root = math.sqrt(eta)
    return np.sqrt(np.maximum(var_x, 0.0)) * root, np.sqrt(np.maximum(var_y, 0.0)) * root


def safety_rectangle(
    ev_speed: float,
    tv_mean: np.ndarray,
    tv_var: np.ndarray,
    tuning: ConstraintTuning,
    geometry: ConstraintGeometry,
    ev_heading: np.ndarray | None = None,
    stretch: np.ndarray | None = None,
) -> SafetyRectangle:
    """Safety rectangles for TV means/variances ``(N, 4)`` (see module docstring).

    ``ev_heading (N,)``: on a circuit, the EV's expected heading relative to the road at steps
    ``1..N``; the half-width then also covers both bodies' yaw, ``l/2 (|sin φ| + |sin ψ|)`` with the
    TV's ``ψ = atan2(vy, vx)``. In a slow corner the body holds ``φ = -α`` (up to 0.2 rad in a
    hairpin, where a rectangle aligned with the road misses half a metre of the EV's tail);
    ``None`` (the straight road, where the steady heading is 0): the paper's rectangle.
    ``stretch (N,)``: on a circuit, the car lengths of the extents (``l_veh``, ``front_margin``) in
    arc length (:func:`arc_stretch`); ``None``: as they are.
    """
    if tuning.tighten:
        e_x, e_y = tighten_constraints(tv_var[:, 0], tv_var[:, 2], tuning.eta)
    else:
        e_x = e_y = np.zeros(len(tv_mean))
    closing = np.maximum(ev_speed**2 - tv_mean[:, 1] ** 2, 0.0)
    a_tilde = tuning.c_a * closing / (2.0 * geometry.brake_decel)
    rear, front = geometry.veh_length + a_tilde + e_x, geometry.veh_length + e_x + tuning.front_margin
    if stretch is not None:
        lengths = geometry.veh_length * stretch
        rear, front = lengths + a_tilde + e_x, lengths + tuning.front_margin * stretch + e_x
    return SafetyRectangle(
        center_x=tv_mean[:, 0].copy(),
        center_y=tv_mean[:, 2].copy(),
        rear=rear,
        front=front,
        half_width=geometry.veh_width + tuning.eps_safe + e_y + yaw_widening(ev_heading, tv_mean, geometry),
        spread=e_x,
    )


def arc_stretch(
    kappa: Callable[[float], float],
    s: np.ndarray,
    d: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
) -> np.ndarray:
    """``(N,)`` how many metres of arc length a metre of car spans between the EV at ``(s, d)`` and
    the TV at ``(x, y)`` (steps ``1..N``; ``kappa(s)`` the curvature): ``1 /`` the env's own gap rule
    (:func:`gp_overtake_env.traffic.arc_factor`: ``min(1 - κ offset)`` over both offsets, ``κ`` at
    both cars and half-way, never above 1, floored), so never below 1. On the inside of a corner the
    arc between two cars is shorter than its length along the centre line: 8.8 m of ``s`` were 4.6 m
    between the centres at ``d = -3.5`` in a 13 m hairpin, a collision behind a car the rectangle said
    the EV followed (``circuit_train`` 2964215055 of traffic seed 53)."""
    return np.array(
        [
            1.0 / arc_factor(kappa, s_k, x_k, d_k, y_k)
            for s_k, d_k, x_k, y_k in zip(s.tolist(), d.tolist(), x.tolist(), y.tolist(), strict=True)
        ]
    )


def yaw_widening(
    ev_heading: np.ndarray | None, tv_mean: np.ndarray, geometry: ConstraintGeometry
) -> np.ndarray | float:
    """``l/2 (|sin φ_k| + |sin ψ_k|)`` [m] (:func:`safety_rectangle`); 0 without ``ev_heading``."""
    if ev_heading is None:
        return 0.0
    tv_heading = np.arctan2(tv_mean[:, 3], np.maximum(tv_mean[:, 1], 1e-6))
    return 0.5 * geometry.veh_length * (np.abs(np.sin(ev_heading)) + np.abs(np.sin(tv_heading)))


class ConstraintGenerator:
    """Turns TV predictions into one half-plane per step; remembers the pass side."""

    def __init__(
        self, tuning: ConstraintTuning | None = None, geometry: ConstraintGeometry | None = None
    ) -> None:
        self.tuning = tuning or ConstraintTuning()
        self.geometry = geometry or ConstraintGeometry()
        self.side: str | None = None
        self.locked = False
        self.steps_since_switch = NEVER
        self._reach_cap: np.ndarray | None = None  # the circuit's lateral reach, set per generate()

    def reset(self) -> None:
        self.side = None
        self.locked = False
        self.steps_since_switch = NEVER

    def generate(
        self,
        ev_state: np.ndarray,
        ev_s_pred: np.ndarray,
        tv_mean: np.ndarray,
        tv_var: np.ndarray,
        road_at_tv: tuple[np.ndarray, np.ndarray] | None = None,
        reach_cap: np.ndarray | None = None,
        side: str | None = None,
        ev_heading: np.ndarray | None = None,
        stretch: np.ndarray | None = None,
    ) -> ConstraintSet:
        """Rows for steps ``1..N``.

        ``ev_state``: current ``[s, d, phi, v]``; ``ev_s_pred (N,)``: the EV's predicted ``s`` at
        steps ``1..N`` (its previous plan shifted), used only to decide where to level;
        ``tv_mean, tv_var (N+1, 4)``: predicted TV mean and variance at steps ``0..N``;
        ``road_at_tv``: on a circuit, the EV centre's limits ``(d_lo, d_hi)`` ``(N,)`` at the TV's
        predicted ``x`` (the room beside it); ``None``: ``±d_max`` (the straight road);
        ``reach_cap (N,)``: on a circuit, the most the EV can move sideways by step ``k`` with the
        grip a corner leaves it (``None``: ``lateral_reach`` per step, the straight road's);
        ``side``: the pass side chosen for it (with several opponents, :mod:`agents.smpc.gap_choice`),
        taken as is: no side memory or switch of its own; :data:`FOLLOW`: stay behind it (case F);
        ``ev_heading (N,)``: on a circuit, the EV's expected heading at steps ``1..N``, for the
        rectangles' yaw widening (:func:`safety_rectangle`); ``stretch (N,)``: on a circuit, the
        rectangles' car lengths in arc length (:func:`arc_stretch`).

        On a circuit the rows live in ``(s, d)``, where the rectangle stays a rectangle: in a
        corner of curvature ``κ`` a body at offset ``d`` spans ``1/(1 - κ d)`` times its length in
        arc length, more on the inside (``κ d > 0``) and less on the outside; with ``stretch``
        the extents take the inner of the two cars' offsets (never shortened on the outside); the
        env checks collisions in world coordinates.
        """
        st, geo = self.tuning, self.geometry
        self._reach_cap = reach_cap
        s0, d0, _, v0 = (float(z) for z in ev_state)
        n = len(tv_mean) - 1
        rect = safety_rectangle(v0, tv_mean[1:], tv_var[1:], st, geo, ev_heading, stretch)
        rows = np.zeros((n, 3))
        levelled = np.zeros(n, dtype=bool)
        x0, y0 = float(tv_mean[0, 0]), float(tv_mean[0, 2])
        gap = x0 - s0

        if gap > st.far_gap or s0 >= x0 + float(rect.front[0]):
            self.locked = False
            return ConstraintSet(rows, "A", self.side, rect, levelled)

        ev_left = d0 >= y0
        if road_at_tv is None:
            room_left = geo.d_max - float(np.max(rect.center_y + rect.half_width))
            room_right = geo.d_max + float(np.min(rect.center_y - rect.half_width))
        else:
            lo, hi = road_at_tv
            room_left = float(np.min(hi - (rect.center_y + rect.half_width)))
            room_right = float(np.min((rect.center_y - rect.half_width) - lo))
        # Locked once close, or once inside the rectangle's rear extent: switching sides there
        # means crossing right behind the TV.
        inside = s0 >= float(rect.center_x[0] - rect.rear[0])
        # The rear extent shrinks as the EV brakes: a lock may hold while it still closes, near.
        holding = (
            st.lock_while_closing and self.locked and v0 > float(tv_mean[0, 1]) and gap < 2.0 * st.lock_gap
        )
        self.locked = st.side_memory and (gap < st.lock_gap or inside or holding)
        if side == FOLLOW:  # the gap choice: no gap now, fall in behind it (as case F); the lock
            # above stays current, or the side locked while passing would outlive the pass
            rows[:, 1], rows[:, 2] = 1.0, -(rect.center_x - rect.front)
            return ConstraintSet(rows, "F", self.side, rect, levelled, (room_left, room_right))
        if side is not None:
            if side != self.side and self.side is not None:
                self.steps_since_switch = 0
            self.side = side
        elif self.side is None or not st.side_memory:
            self.side = "left" if ev_left else "right"
        self.steps_since_switch += 1
        if side is None and not self.locked and self.steps_since_switch > st.switch_dwell:
            here, there = (room_left, room_right) if self.side == "left" else (room_right, room_left)
            # Blocked by the road edge: pass on the other side, if that one is open and the EV
            # can still get there. When both are blocked, keep the side: flipping between two
            # blocked sides only swerves. Switching while heading the other way, or so late that
            # the EV would cross right behind the TV, demands a jump the QP can only "meet" with
            # slack and a swerve into the road edge (the fast weaver's first steps).
            other = "right" if self.side == "left" else "left"
            if here < st.block_margin <= there and self.side_reachable(other, ev_state, ev_s_pred, rect):
                self.side = other
                self.steps_since_switch = 0
        side = self.side
        here = room_left if side == "left" else room_right
        closing = max(v0 - float(tv_mean[0, 1]), 0.0)
        can_follow = self.can_follow(gap, float(rect.front[0]), closing)
        if road_at_tv is not None and here < st.block_margin and can_follow:
            # Circuits: the pass side is blocked and no switch is open (a narrow stretch — the 12 m
            # straight road always leaves one — or a blocker closing the door): follow, the
            # rectangle's front extent behind the TV, until a side opens — if the EV can still
            # fall in behind braking at half its limit; else it keeps to its side (rows B–E).
            rows[:, 1], rows[:, 2] = 1.0, -(rect.center_x - rect.front)
            return ConstraintSet(rows, "F", side, rect, levelled, (room_left, room_right))
        case = {("left", True): "B", ("right", False): "C", ("right", True): "D", ("left", False): "E"}[
            (side, ev_left)
        ]

        sign = 1.0 if side == "left" else -1.0  # +1: stay left of (above) the line
        corner_s = rect.center_x - rect.rear
        body_corner_s = rect.center_x - rect.front  # the short rear extent: the TV's body
        corner_d = rect.center_y + sign * rect.half_width
        for k in range(n):
            s_k = float(ev_s_pred[k])
            if s_k >= rect.center_x[k] + rect.front[k]:
                continue  # the EV is predicted ahead of the TV at step k: no constraint
            through_s = corner_s[k]
            if s_k >= corner_s[k] or s0 >= corner_s[k]:
                # Alongside the rectangle at step k. Level the row (sign * (corner_d - d) <= 0)
                # if the EV can be laterally clear of the corner by then; otherwise (a late
                # switch, a TV moving into the pass side) that would demand a jump, so incline
                # through the corner of the TV's *body* instead: get beside it, or stay behind
                # it (the QP may brake for that).
                still_to_go = sign * (corner_d[k] - d0)
                reachable = still_to_go <= self._reach(k)
                if reachable or s_k >= body_corner_s[k] or s0 >= body_corner_s[k]:
                    levelled[k] = True
                    rows[k] = (-sign, 0.0, sign * corner_d[k])
                    continue
                through_s = body_corner_s[k]
            slope = self._slope(corner_d[k], through_s, s0, d0, sign)
            # Inclined through the corner: sign * (corner_d - d) + slope * (s - through_s) <= 0.
            norm = math.hypot(1.0, slope)
            rows[k] = (-sign / norm, slope / norm, (sign * corner_d[k] - slope * through_s) / norm)
        return ConstraintSet(rows, case, side, rect, levelled)

    def _slope(self, corner_d: float, through_s: float, s0: float, d0: float, sign: float) -> float:
        """Slope of the line through ``(through_s, corner_d)``: at least ``c_sd`` and steep enough
        that the EV's current ``(s0, d0)`` satisfies it with ``slope_margin``."""
        st = self.tuning
        return max(st.c_sd, (sign * (corner_d - d0) + st.slope_margin) / (through_s - s0))

    def can_follow(self, gap: float, front: float, closing: float) -> bool:
        """Can the EV still fall in behind the TV ``gap`` m ahead (centres), closing at ``closing``
        m/s, braking at half its limit? Behind the rectangle's ``front`` extent, or with
        ``follow_from_body`` behind its body plus :data:`FOLLOW_BODY_MARGIN`."""
        behind = self.geometry.veh_length + FOLLOW_BODY_MARGIN if self.tuning.follow_from_body else front
        return gap - behind >= closing * closing / self.geometry.brake_decel

    def side_reachable(
        self, side: str, ev_state: np.ndarray, ev_s_pred: np.ndarray, rect: SafetyRectangle
    ) -> bool:
        """May the pass side switch to ``side``, given where the EV is heading?

        A switch *against* the EV's own sideways motion is refused when it cannot be completed:
        the EV's heading carries it ``away = tan(phi)`` times a step's travel per step away from
        ``side``; if that is more than ``lateral_reach`` (it is committed to the other side) and
        the distance to ``side``'s rear corner plus one step of that motion cannot be covered at
        ``lateral_reach`` per step by the first step at which the EV's predicted ``s`` reaches
        the corner, the switch would only ask the QP for a swerve across the road (met with slack,
        ending at the road edge). A switch that is merely late is allowed: its rows incline through
        the TV's body (get beside it or stay behind it, the QP brakes). Never alongside within the
        horizon: allowed.
        """
        sign = 1.0 if side == "left" else -1.0
        s0, d0, phi0 = float(ev_state[0]), float(ev_state[1]), float(ev_state[2])
        step_s = max(float(ev_s_pred[0]) - s0, 0.0)
        away = max(0.0, -sign * math.tan(phi0) * step_s)
        reach = self._reach(0)
        if away <= reach:
            return True
        alongside = np.flatnonzero(ev_s_pred >= rect.center_x - rect.rear)
        if len(alongside) == 0:
            return True
        k = int(alongside[0])
        still_to_go = sign * (float(rect.center_y[k] + sign * rect.half_width[k]) - d0)
        return still_to_go + away <= self._reach(k)

    def _reach(self, k: int) -> float:
        """How far sideways the EV can get by step ``k + 1``: ``lateral_reach`` per step, capped on a
        circuit by the grip left over (``reach_cap``)."""
        reach = self.tuning.lateral_reach * (k + 1)
        cap = self._reach_cap
        return reach if cap is None else min(reach, float(cap[min(k, len(cap) - 1)]))
