"""Keeping the EV on the road when a plan or the QP fails: rollouts with the EV's own model.

The MPC plans with the bicycle model linearised at the current state; these helpers use the
nonlinear model itself (:func:`gp_overtake_env.dynamics.ev_advance`, which a team knows of its
own car) to check plans against the road and to compute the fallback when the QP fails:

* :func:`rollout_ev` — the states an input sequence really leads to;
* :func:`hold_lane_input` / :func:`brake_and_hold_lane` — brake at the rate limit and hold the
  lane without leaving the road (a small search over the admissible steering angles);
* :func:`row_values` — how far a trajectory is inside each collision row;
* :func:`relax_rows` — collision rows relaxed just enough for a given trajectory to meet them
  (the brake-and-hold one: a re-solve that is feasible whenever braking is);
* :func:`braking_progress` / :func:`behind_within_reach` / :func:`behind_front_within_reach` —
  follow rows ("stay behind it") that never ask the EV for more than holding its gap, or than its
  brakes deliver.
"""

from __future__ import annotations

import math

import numpy as np

from agents.road import agent_road
from agents.spec import ControllerSpec

ROLLOUT_SUBSTEPS = 4
"""RK4 substeps per control period for the rollouts with the EV's own model (50 ms at 0.2 s)."""
ROAD_CHECK_BAND = 1.0
"""[m] Plans that come this close to the QP's road bound are checked with the nonlinear model."""
ROAD_TOLERANCE = 0.005
"""[m] ...and re-solved if that rollout passes the bound by more (half the QP's road margin)."""
HOLD_MARGIN = 1.0
"""[m] The hold-lane steering prefers the EV's centre at least this far inside the road limit."""
STEER_CANDIDATES = 9
"""Steering angles the hold-lane search tries (evenly over the rate-limited range)."""
LOOKAHEAD = 3
"""Steps each candidate is rolled out for."""
RELAX_MARGIN = 0.01
"""[m] A relaxed collision row holds the brake-and-hold trajectory with this much to spare."""
BRAKING_MARGIN = 1.0
"""[m] An eased follow row leaves the hardest braking this much room (the QP's discretised and
linearised model brakes a little differently from :func:`braking_progress`)."""


def rollout_ev(ev: np.ndarray, inputs: np.ndarray, spec: ControllerSpec) -> np.ndarray:
    """EV states ``(len(inputs), 4)`` after each input, from ``ev``, with the nonlinear model."""
    state = (float(ev[0]), float(ev[1]), float(ev[2]), float(ev[3]))
    out = np.empty((len(inputs), 4))
    road = agent_road(spec)
    for k, (a, delta) in enumerate(inputs):
        state = road.advance(state, float(a), float(delta), ROLLOUT_SUBSTEPS)
        out[k] = state
    return out


def hold_lane_input(ev: np.ndarray, u_prev: np.ndarray, spec: ControllerSpec) -> np.ndarray:
    """Brake as hard as the rate bound allows; steer to hold the lane without leaving the road.

    The steering angle is the best of ``STEER_CANDIDATES`` within the steering bounds and rate,
    each rolled out with the EV's own model for ``LOOKAHEAD`` steps (then :func:`_heading_steer`)
    and scored by :func:`_lane_cost`: leaving the road costs most, then being outside the lane
    band ``d_max - HOLD_MARGIN``, then the heading. A search, not a law: near the road edge the
    slip angle moves the car sideways at once while the heading lags, which a steering law on
    the heading alone gets wrong (and one proportional to it overshoots at speed).
    """
    du = spec.ev_du_max
    a = max(spec.ev_u_min[0], float(u_prev[0]) - du[0])
    lo = max(spec.ev_u_min[1], float(u_prev[1]) - du[1])
    hi = min(spec.ev_u_max[1], float(u_prev[1]) + du[1])
    state = (float(ev[0]), float(ev[1]), float(ev[2]), float(ev[3]))
    best, best_cost = lo, math.inf
    for i in range(STEER_CANDIDATES):
        delta = lo + (hi - lo) * i / (STEER_CANDIDATES - 1)
        cost = _lane_cost(_hold_rollout(state, a, delta, spec), spec)
        if cost < best_cost:
            best, best_cost = delta, cost
    return np.array([a, best])


def _hold_rollout(
    state: tuple[float, float, float, float], a: float, delta: float, spec: ControllerSpec
) -> list[tuple[float, float, float, float]]:
    """``LOOKAHEAD`` states: ``[a, delta]`` for one step, then braking and :func:`_heading_steer`
    (Python floats: this runs ``STEER_CANDIDATES`` times per fallback step)."""
    out = []
    for k in range(LOOKAHEAD):
        if k > 0:
            a, delta = max(spec.ev_u_min[0], a - spec.ev_du_max[0]), _heading_steer(state, delta, spec)
        state = agent_road(spec).advance(state, a, delta, ROLLOUT_SUBSTEPS)
        out.append(state)
    return out


def _heading_steer(
    state: tuple[float, float, float, float], delta_prev: float, spec: ControllerSpec
) -> float:
    """The steering angle that brings the heading to 0 in one period (kinematic bicycle at the
    current speed), clipped to the steering bounds and rate."""
    phi, v = state[2], state[3]
    du = spec.ev_du_max[1]
    delta = delta_prev
    if v > 1e-6:
        kappa = agent_road(spec).kappa(state[0])
        if kappa == 0.0:
            sin_alpha = min(max(-phi * spec.l_r / (v * spec.dt), -1.0), 1.0)
        else:  # phi' = v sin(alpha) / l_r - kappa s': follow the curve as well
            sin_alpha = min(max((kappa - phi / (v * spec.dt)) * spec.l_r, -1.0), 1.0)
        delta = math.atan(math.tan(math.asin(sin_alpha)) * (spec.l_f + spec.l_r) / spec.l_r)
    delta = min(max(delta, delta_prev - du), delta_prev + du)
    return min(max(delta, spec.ev_u_min[1]), spec.ev_u_max[1])


def _lane_cost(states: list[tuple[float, float, float, float]], spec: ControllerSpec) -> float:
    """Off-road metres (weight 1e4), metres outside the lane band (1e2, squared), heading^2."""
    road = agent_road(spec)
    cost = 0.0
    if not road.circuit:
        band = max(spec.d_max - HOLD_MARGIN, 0.0)
        for _, d, phi, _ in states:
            cost += 1e4 * max(abs(d) - spec.d_max, 0.0) + 1e2 * max(abs(d) - band, 0.0) ** 2 + phi * phi
        return cost
    for s, d, phi, _ in states:
        lo, hi = road.limits(s)
        off = max(d - hi, lo - d, 0.0)
        outside = max(d - (hi - HOLD_MARGIN), (lo + HOLD_MARGIN) - d, 0.0)
        cost += 1e4 * off + 1e2 * outside**2 + phi * phi
    return cost


def brake_and_hold_lane(
    ev: np.ndarray, u_prev: np.ndarray, spec: ControllerSpec, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(inputs (N, 2), states (N+1, 4))``: :func:`hold_lane_input` applied in closed loop."""
    inputs, states = np.empty((horizon, 2)), np.empty((horizon + 1, 4))
    states[0], u = ev, np.asarray(u_prev, dtype=float)
    for k in range(horizon):
        u = inputs[k] = hold_lane_input(states[k], u, spec)
        states[k + 1] = rollout_ev(states[k], u[None, :], spec)[0]
    return inputs, states


def row_values(rows: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(value, active)``: each collision row ``(q_y, q_x, q_t)`` of ``rows (M, 3)`` at the EV state
    ``states (M, 4)`` of its own row, ``q_y d + q_x s + q_t`` (> 0: violated by that many metres), and
    whether the row asks anything (all-zero rows are inactive)."""
    value = rows[:, 0] * states[:, 1] + rows[:, 1] * states[:, 0] + rows[:, 2]
    return value, np.any(rows[:, :2] != 0.0, axis=1)


def relax_rows(rows: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Collision rows ``(N, 3)`` relaxed so that the EV states ``(N, 4)`` at steps 1..N meet each
    one with ``RELAX_MARGIN`` to spare; rows those states already meet are unchanged."""
    value, active = row_values(rows, states)
    relaxed = rows.copy()
    relaxed[:, 2] -= np.where(active, np.maximum(value + RELAX_MARGIN, 0.0), 0.0)
    return relaxed


def braking_profile(
    ev: np.ndarray, u_prev: np.ndarray, spec: ControllerSpec, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(s, v)``, each ``(N,)``: the EV's progress and speed at steps ``1..N`` braking as hard as
    the rate bound allows (speed held at 0 once stopped; along the road, heading ignored: the
    least progress braking gives)."""
    s, v, a = float(ev[0]), float(ev[3]), float(u_prev[0])
    out, speeds = np.empty(horizon), np.empty(horizon)
    for k in range(horizon):
        a = max(spec.ev_u_min[0], a - spec.ev_du_max[0])
        v_next = max(v + a * spec.dt, 0.0)
        s += 0.5 * spec.dt * (v + v_next)
        v = v_next
        out[k], speeds[k] = s, v
    return out, speeds


def braking_progress(ev: np.ndarray, u_prev: np.ndarray, spec: ControllerSpec, horizon: int) -> np.ndarray:
    """``(N,)`` the progress of :func:`braking_profile`."""
    return braking_profile(ev, u_prev, spec, horizon)[0]


def follow_rows(rows: np.ndarray) -> np.ndarray:
    """Which of ``rows (M, 3)`` are follow rows, ``s_k <= b_k`` (``q_y = 0``, ``q_x > 0``: stay behind)."""
    return (rows[:, 0] == 0.0) & (rows[:, 1] > 0.0)


def behind_within_reach(rows: np.ndarray, s_brake: np.ndarray, s_hold: np.ndarray) -> np.ndarray:
    """Follow rows (``s_k <= b_k``: ``q_y = 0``, ``q_x > 0``) of ``rows (K N, 3)`` eased to
    ``s_k <= max(b_k, s_hold_k, s_brake_k + BRAKING_MARGIN)``; every other row unchanged.

    ``s_brake (N,)``: the EV's progress braking its hardest (:func:`braking_progress`);
    ``s_hold (K N,)``: per opponent, the progress that holds today's gap to it, its predicted
    ``x_k - (x_0 - s_0)``. A follow row asks for the rectangle's front extent behind the TV at
    every step, and that extent grows with the predicted longitudinal spread (on circuits to
    30 m by step 10). From closer in, the row would have the EV drop back at once, at any cost:
    braking its hardest behind a car that pulls away, or (softened, or with braking saturated)
    buying the missing metres with what the linearised model offers instead, a slalom across the
    road that "covers less ``s``" (measured on circuits). Eased, it asks the EV never to close
    in on the car it follows, and at most to brake its hardest.
    """
    bound = np.maximum(np.tile(s_brake, len(rows) // len(s_brake)) + BRAKING_MARGIN, s_hold)
    follow = follow_rows(rows)
    eased = rows.copy()
    eased[follow, 2] = np.minimum(rows[follow, 2], -bound[follow] * rows[follow, 1])
    return eased


def behind_front_within_reach(
    bound: np.ndarray, front: np.ndarray, s_brake: np.ndarray, is_follow: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where dropping back behind a car can get behind it, and the follow bound there: ``(clears,
    eased)``, each ``(N,)``.

    ``bound (N,)``: the follow rows' ``s_k <= bound_k``, the safety rectangle's front extent behind
    the car's predicted centre, its longitudinal spread ``e_x`` included; ``front (N,)``: the same
    without the spread (the predicted centre less a car length and the front margin); ``s_brake
    (N,)``: the EV's progress braking its hardest (:func:`braking_progress`); ``is_follow (N,)``:
    which rows are follow rows. A step clears where braking gets the EV ``BRAKING_MARGIN`` behind
    ``front`` (or ``bound``), and its bound is eased to ``max(bound, s_brake + BRAKING_MARGIN)``: where
    the spread puts the rectangle's front out of the brakes' reach, the row asks for the hardest
    braking, no more (as :func:`behind_within_reach` does for the car followed) — the spread is
    forgiven, never the car length and margin. Without it (0.16.0) a spread of 20–30 m by step 10 (a
    traffic GP unsure of a car it is beside) left no step that clears, the candidate was never
    tried, and the EV held its place beside a car closing the door. Eased to the car's *body* instead
    (tried), the rows also forgave the front margin: a plan braking beside the car met them with no
    slack, won over the chosen rows' centimetres, and braked beside a blocker 10 m/s slower on the
    straight road until it closed the door (``mpc``, ``blocking`` 187625015).
    """
    reach = s_brake + BRAKING_MARGIN
    clears = is_follow & (reach <= np.maximum(bound, front))
    return clears, np.maximum(bound, reach)
