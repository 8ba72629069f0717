"""Headings the car can still take back before the road's edge (``QPTuning.edge_heading``, a circuit).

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
"""

from __future__ import annotations

import math

import numpy as np

from agents.road import AgentRoad

SPARE_FLOOR = 0.1
"""The lateral grip counted as spare is at least this share of ``ev_a_lat_max`` (a curve taken at
the grip leaves none, yet the car can still turn away from the outside edge by slowing)."""
MAX_ALLOWANCE = 0.5
"""[rad] The heading allowance is at most this (far from the edge the bound is then inactive)."""
REACH_MARGIN = 0.01
"""[rad] An eased bound leaves the hardest turn away this much room."""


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
