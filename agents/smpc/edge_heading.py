"""Headings the car can still take back before the road's edge: on a circuit by its grip
(``QPTuning.edge_heading``), on the straight road by its steering rate (``QPTuning.stoppable_heading``).

A plan may run along the edge; what it must not do is arrive there moving sideways faster than
the grip can stop. At lateral speed ``v sin(phi - phi_hold)`` (``phi_hold`` the heading that holds
the curve) and ``a_spare`` of lateral grip left over by the curve, stopping takes
``(v (phi - phi_hold))^2 / (2 a_spare)`` of road, so at stage ``k``

    phi_hold - sqrt(2 a_spare (d - d_lo)) / v  <=  phi  <=  phi_hold + sqrt(2 a_spare (d_hi - d)) / v

with ``d`` and ``v`` the expected plan's at that stage (the bound is a box on the heading: the QP's
sparsity stays the same). Where the car cannot turn back that far by then — its steering rate
and the grip at the expected speeds, turning away from the edge as hard as it can from now — the
bound is eased to what it can reach: the heading bound alone never makes a solve infeasible.

The approximation: the room is measured at the expected offset, not at the plan's own, and the
steering's rate limit is not counted in the stopping distance (it is in the easing). Traced on
``circuit_train`` 2203489331 (seed 108, 0.19.0): at 51 m/s, 3.4 m left of the centre with the edge
at 6.1 m and heading 0.10 rad to it, the plan accelerated to 56 m/s along the edge to pass a
car on its left; the next step had no solution and braking left the road.

The straight road has no grip limit (the steering lock turns the car at ~120 m/s² of lateral
acceleration at 50 m/s), so what stops a sideways motion there is the steering's *rate*: from a
heading ``phi`` with the wheels straight, steering away as fast as the rate allows (``du`` per
step up to the lock), the heading falls by ``h_j = dt v sin|alpha_j| / l_r`` in step ``j``
(``tan alpha_j = l_r / (l_f + l_r) tan(min(j du, lock))``) and the car's centre moves
``v sin(phi + alpha)`` sideways (the env's model) until ``phi + alpha`` reaches 0: the road
:func:`lateral_stop` needs, integrated exactly over each step's linear heading. A stage's heading is
bounded where that exceeds the room to the edge at the expected plan's offset
(:func:`stoppable_heading_bounds`), eased as on a circuit to what the car can reach. Traced on
``train`` 3571017499 (seed 110, GP-SMPC, 0.23.0): behind the second of three blockers, plans of
least violation swung the car from 2.9 m right of the centre to 0.36 rad at 45 m/s (16 m/s
sideways) toward the left edge 6 m away; from there no input kept it on the road.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from agents.road import AgentRoad
from agents.spec import ControllerSpec

SPARE_FLOOR = 0.1
"""The lateral grip counted as spare is at least this share of ``ev_a_lat_max`` (a curve taken at
the grip leaves none, yet the car can still turn away from the outside edge by slowing)."""
MAX_ALLOWANCE = 0.5
"""[rad] The heading allowance is at most this (far from the edge the bound is then inactive)."""
REACH_MARGIN = 0.01
"""[rad] An eased bound leaves the hardest turn away this much room."""
STOP_HEADINGS = np.linspace(0.0, MAX_ALLOWANCE, 51)
"""[rad] The headings at which :func:`lateral_stop` is evaluated (the bound interpolates between them)."""
STOP_STEPS = 8
"""Steps of turning away counted; a stop that takes longer counts as never (only below ~10 m/s)."""
STOP_SPEED_STEP = 0.5
"""[m/s] The speeds at which :func:`lateral_stop` is tabulated for the bounds."""
STOP_SPEED_MAX = 120.0
"""[m/s] The fastest tabulated speed (faster ones take its stops)."""


def edge_heading_bounds(
    road: AgentRoad,
    ev: np.ndarray,
    expected: np.ndarray,
    u_prev: np.ndarray,
    d_lo: np.ndarray,
    d_hi: np.ndarray,
    kappa: np.ndarray,
    grip: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``(phi_lo, phi_hi)`` of ``xi_1..xi_N`` (module doc): ``expected (N+1, 4)`` the expected plan,
    ``d_lo, d_hi (N,)`` the stages' road bounds, ``kappa (N+1,)`` the curvature at the expected
    ``s_0..s_N`` and ``grip (N,)`` the grip's steering limit at the expected ``v_0..v_{N-1}``
    (:meth:`~agents.road.AgentRoad.grip_steering_along`; the stages have both at hand)."""
    spec = road.spec
    n = len(expected) - 1
    a_lat = spec.ev_a_lat_max
    if a_lat is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    # the heading that holds the curve at s_1..s_N: -alpha with tan(delta) = kappa (l_f + l_r)
    # (written as the terminal bound's, the steering of AgentRoad.steering_along: the same numbers)
    wheelbase = spec.l_f + spec.l_r
    hold = -np.arctan(spec.l_r / wheelbase * np.tan(np.arctan(kappa[1:] * wheelbase)))
    v = np.maximum(expected[1:, 3], 1.0)
    spare = np.maximum(a_lat - v * v * np.abs(kappa[1:]), SPARE_FLOOR * a_lat)
    d = expected[1:, 1]
    room_hi, room_lo = np.maximum(d_hi - d, 0.0), np.maximum(d - d_lo, 0.0)
    phi_hi = hold + np.minimum(np.sqrt(2.0 * spare * room_hi) / v, MAX_ALLOWANCE)
    phi_lo = hold - np.minimum(np.sqrt(2.0 * spare * room_lo) / v, MAX_ALLOWANCE)
    lowest, highest = _reachable_headings(road, ev, expected, u_prev, kappa[:n], grip)
    return np.minimum(phi_lo, highest - REACH_MARGIN), np.maximum(phi_hi, lowest + REACH_MARGIN)


def _reachable_headings(
    road: AgentRoad,
    ev: np.ndarray,
    expected: np.ndarray,
    u_prev: np.ndarray,
    kappa: np.ndarray,
    grip: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``(lowest, highest) (N,)``: the headings of ``xi_1..xi_N`` when the car steers right (left) as hard
    as its rate and the grip at the expected speeds allow, from ``ev`` and ``u_prev``
    (``kappa``, ``grip (N,)`` at the expected ``s_k`` and ``v_k``, ``k < N``)."""
    spec = road.spec
    ratio, du, dt, l_r = spec.l_r / (spec.l_f + spec.l_r), spec.ev_du_max[1], spec.dt, spec.l_r
    atan, tan, sin = math.atan, math.tan, math.sin
    steps = list(zip(expected[:-1, 3].tolist(), kappa.tolist(), grip.tolist(), strict=True))
    out: list[list[float]] = []
    for sign, lock in ((-1.0, -spec.ev_u_min[1]), (1.0, spec.ev_u_max[1])):
        phi, delta, headings = float(ev[2]), float(u_prev[1]), []
        for v, k, g in steps:
            limit = min(g, lock)
            delta = min(delta + du, limit) if sign > 0 else max(delta - du, -limit)
            v = max(v, 0.0)
            phi += dt * (v / l_r * sin(atan(ratio * tan(delta))) - k * v)
            headings.append(phi)
        out.append(headings)
    return np.array(out[0]), np.array(out[1])


def lateral_stop(
    v: np.ndarray, phi: np.ndarray, dt: float, du: float, lock: float, l_f: float, l_r: float
) -> np.ndarray:
    """[m] How far sideways the car moves from heading ``phi >= 0`` (to the road) at speed ``v``,
    wheels straight, steering away at the rate ``du`` per step up to ``lock`` (module doc);
    ``inf`` if it takes more than :data:`STOP_STEPS` steps. Broadcasts ``v`` against ``phi``."""
    v, psi = np.broadcast_arrays(np.asarray(v, dtype=float), np.asarray(phi, dtype=float))
    travel, heading = np.zeros(v.shape), psi.copy()
    moving = heading > 0.0
    ratio = l_r / (l_f + l_r)
    for j in range(1, STOP_STEPS + 1):
        alpha = math.atan(ratio * math.tan(min(j * du, lock)))
        drop = np.maximum(dt * v * math.sin(alpha) / l_r, 1e-12)
        start = heading - alpha  # phi + alpha of this step (alpha turns away: negative)
        ends = start <= drop  # phi + alpha reaches 0 within the step
        full = np.cos(start - drop) - np.cos(start)
        part = 1.0 - np.cos(np.maximum(start, 0.0))
        travel += np.where(moving, v * dt * np.where(ends, part, full) / drop, 0.0)
        moving &= ~ends
        heading = heading - drop
        if not moving.any():
            return travel
    return np.where(moving, np.inf, travel)


def stopping_at_once(spec: ControllerSpec) -> float:
    """[rad] The largest tabulated heading from which the car moves no further sideways at any speed
    (below the first step's ``|alpha|``): a heading within it never breaks a stoppable bound."""
    return _zero_stop_heading(*_stop_parameters(spec))


def _stop_parameters(spec: ControllerSpec) -> tuple[float, float, float, float, float]:
    """``(dt, du, lock, l_f, l_r)`` of :func:`lateral_stop` for the spec's car (the tables' cache key)."""
    return spec.dt, spec.ev_du_max[1], min(abs(spec.ev_u_min[1]), spec.ev_u_max[1]), spec.l_f, spec.l_r


@functools.lru_cache(maxsize=8)
def _zero_stop_heading(dt: float, du: float, lock: float, l_f: float, l_r: float) -> float:
    return float(STOP_HEADINGS[(_stop_table(dt, du, lock, l_f, l_r) == 0.0).all(axis=0)].max())


@functools.lru_cache(maxsize=8)
def _stop_table(dt: float, du: float, lock: float, l_f: float, l_r: float) -> np.ndarray:
    """:func:`lateral_stop` at the speeds ``0, STOP_SPEED_STEP, ...`` and :data:`STOP_HEADINGS`."""
    speeds = np.arange(0.0, STOP_SPEED_MAX + STOP_SPEED_STEP / 2, STOP_SPEED_STEP)
    table = lateral_stop(speeds[:, None], STOP_HEADINGS[None, :], dt, du, lock, l_f, l_r)
    table.flags.writeable = False
    return table


def stoppable_heading_bounds(
    road: AgentRoad, ev: np.ndarray, expected: np.ndarray, u_prev: np.ndarray, d_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(phi_lo, phi_hi)`` of ``xi_1..xi_N`` on the straight road (module doc): each stage's heading
    at most one from which :func:`lateral_stop` stays within the room between the expected plan's
    offset (``expected (N+1, 4)``) and ``±d_max``, eased to what the car can reach from ``ev`` and
    ``u_prev``; ``±inf`` where every heading up to :data:`MAX_ALLOWANCE` stops in time. The stops
    are tabulated by speed and taken at the next tabulated speed up (the stop grows with speed)."""
    spec = road.spec
    n = len(expected) - 1
    table = _stop_table(*_stop_parameters(spec))
    speed_row = np.ceil(np.maximum(expected[1:, 3], 0.0) / STOP_SPEED_STEP).astype(int)
    stop = np.tile(table[np.minimum(speed_row, len(table) - 1)], (2, 1))  # (2N, headings): left, right
    d = expected[1:, 1]
    room = np.maximum(np.concatenate([d_max - d, d + d_max]), 0.0)
    fits = stop <= room[:, None]  # monotone in the heading: True up to some heading
    last = fits.sum(axis=1) - 1  # the largest heading that stops in time (>= 0: phi = 0 always does)
    nxt = np.minimum(last + 1, len(STOP_HEADINGS) - 1)
    rows = np.arange(2 * n)
    lo_stop, hi_stop = stop[rows, last], stop[rows, nxt]
    with np.errstate(invalid="ignore", divide="ignore"):  # an infinite or flat stretch: the grid heading
        share = np.where(
            np.isfinite(hi_stop) & (hi_stop > lo_stop), (room - lo_stop) / (hi_stop - lo_stop), 0.0
        )
    bound = STOP_HEADINGS[last] + np.clip(share, 0.0, 1.0) * (STOP_HEADINGS[nxt] - STOP_HEADINGS[last])
    bound = np.where(fits[:, -1], np.inf, bound)
    if np.isinf(bound).all():  # far from both edges (most steps): easing an infinite bound keeps it
        return -bound[n:], bound[:n]
    steering = road.grip_steering_along(expected[:n, 3])
    lowest, highest = _reachable_headings(road, ev, expected, u_prev, np.zeros(n), steering)
    return np.minimum(-bound[n:], highest - REACH_MARGIN), np.maximum(bound[:n], lowest + REACH_MARGIN)
