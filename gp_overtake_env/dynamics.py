"""Vehicle models as pure functions (numpy only, no Gymnasium).

Ego vehicle (EV): the continuous kinematic bicycle model of the paper's problem statement,

    s'   = v cos(phi + alpha)
    d'   = v sin(phi + alpha)
    phi' = v / l_r * sin(alpha)
    v'   = a
    alpha = arctan(l_r / (l_r + l_f) * tan(delta))

state ``[s, d, phi, v]``, input ``[a, delta]``. :func:`ev_step` integrates it with RK4
under a zero-order hold; the speed never goes below 0 (a car brakes to a stop, it does
not reverse). :func:`ev_jacobians` gives the continuous Jacobians for an MPC's
linearisation.

Target vehicle (TV): the paper's discrete double integrator ``xi+ = A xi + B u`` with
state ``[x, vx, y, vy]`` and input ``[ux, uy]`` (the paper's simulation), and its saturated
linear feedback ``u = clip(K (xi - xi_ref))``.

The step functions work on Python floats internally (:func:`ev_advance`, :func:`tv_advance`
take and return floats): for 4-vectors that is much faster than numpy arithmetic, and they
are the env's hot path (measured speeds: the README).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gp_overtake_env.scalars import clip, larger

ArrayLike = Sequence[float] | np.ndarray


def slip_angle(delta: float, l_f: float, l_r: float) -> float:
    """Side-slip angle ``alpha`` of the centre of gravity for steering angle ``delta``."""
    return math.atan(l_r / (l_r + l_f) * math.tan(delta))


def _ev_rhs(d_phi: float, v: float, a: float, alpha: float, l_r: float) -> tuple[float, float, float, float]:
    """Right-hand side given heading, speed and the (constant over the hold) slip angle."""
    heading = d_phi + alpha
    # Braking at standstill does not reverse the car.
    dv = 0.0 if (v <= 0.0 and a < 0.0) else a
    return v * math.cos(heading), v * math.sin(heading), v / l_r * math.sin(alpha), dv


def ev_derivative(state: ArrayLike, u: ArrayLike, l_f: float, l_r: float) -> np.ndarray:
    """Continuous EV dynamics ``f^c(state, u)`` (with the standstill rule for ``v'``)."""
    _, _, phi, v = (float(z) for z in state)
    a, delta = float(u[0]), float(u[1])
    return np.array(_ev_rhs(phi, v, a, slip_angle(delta, l_f, l_r), l_r))


def ev_step(state: ArrayLike, u: ArrayLike, dt: float, substeps: int, l_f: float, l_r: float) -> np.ndarray:
    """Advance the EV by ``dt`` with ``u`` held constant, RK4 with ``substeps`` steps.

    Under braking the car stops and stays stopped: a substep in which the speed would cross
    zero is integrated only up to the standstill time ``v / |a|`` (so no RK4 stage ever sees a
    negative speed, which would move the car backwards), and the rest of the hold stands still.
    ``v' = a`` and ``phi' = v sin(alpha) / l_r`` are polynomial in time, so RK4 is exact for
    ``v`` and ``phi``; only ``s`` and ``d`` carry the ``O(h^4)`` error.
    """
    s, d, phi, v = (float(z) for z in state)
    return np.array(ev_advance(s, d, phi, v, float(u[0]), float(u[1]), dt, substeps, l_f, l_r))


def ev_advance(
    s: float,
    d: float,
    phi: float,
    v: float,
    a: float,
    delta: float,
    dt: float,
    substeps: int,
    l_f: float,
    l_r: float,
) -> tuple[float, float, float, float]:
    """:func:`ev_step` on Python floats, returning the new ``(s, d, phi, v)`` (the env's hot path)."""
    cos, sin = math.cos, math.sin
    alpha = math.atan(l_r / (l_r + l_f) * math.tan(delta))
    yaw = sin(alpha) / l_r  # phi' per unit speed
    h = dt / substeps
    for _ in range(substeps):
        tau, stops = h, False
        if a < 0.0 and v + a * h <= 0.0:
            tau, stops = -v / a, True  # reaches standstill within this substep
        if tau > 0.0:
            v_mid, v_end = v + 0.5 * a * tau, v + a * tau
            # RK4 stages of (s', d', phi'); the stage speeds are exact since v' = a is constant.
            p1 = v * yaw
            p2 = p3 = v_mid * yaw
            p4 = v_end * yaw
            h1 = phi + alpha
            h2 = h1 + 0.5 * tau * p1
            h3 = h1 + 0.5 * tau * p2
            h4 = h1 + tau * p3
            w = tau / 6.0
            s += w * (v * cos(h1) + 2.0 * v_mid * (cos(h2) + cos(h3)) + v_end * cos(h4))
            d += w * (v * sin(h1) + 2.0 * v_mid * (sin(h2) + sin(h3)) + v_end * sin(h4))
            phi += w * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            v = v_end
        if stops:
            v = 0.0  # braking at standstill does not reverse the car: nothing moves any more
            break
    return s, d, phi, larger(v, 0.0)


def ev_jacobians(state: ArrayLike, u: ArrayLike, l_f: float, l_r: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous Jacobians ``A_c = df/dstate`` (4x4) and ``B_c = df/du`` (4x2) at ``(state, u)``.

    The standstill rule is ignored (``v' = a`` everywhere): it is the linearisation of
    the smooth model, which is what an MPC needs.
    """
    _, _, phi, v = (float(z) for z in state)
    delta = float(u[1])
    c = l_r / (l_r + l_f)
    alpha = math.atan(c * math.tan(delta))
    dalpha = c / (math.cos(delta) ** 2 * (1.0 + (c * math.tan(delta)) ** 2))
    sh, ch = math.sin(phi + alpha), math.cos(phi + alpha)
    a_c = np.array(
        [
            [0.0, 0.0, -v * sh, ch],
            [0.0, 0.0, v * ch, sh],
            [0.0, 0.0, 0.0, math.sin(alpha) / l_r],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    b_c = np.array(
        [
            [0.0, -v * sh * dalpha],
            [0.0, v * ch * dalpha],
            [0.0, v / l_r * math.cos(alpha) * dalpha],
            [1.0, 0.0],
        ]
    )
    return a_c, b_c


def tv_matrices(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The paper's TV matrices ``A`` (4x4) and ``B`` (4x2) for period ``dt``."""
    a = np.array([[1.0, dt, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, dt], [0.0, 0.0, 0.0, 1.0]])
    b = np.array([[0.5 * dt * dt, 0.0], [dt, 0.0], [0.0, 0.5 * dt * dt], [0.0, dt]])
    return a, b


def tv_step(tv_state: ArrayLike, u: ArrayLike, dt: float) -> np.ndarray:
    """``A xi + B u`` for the TV (see :func:`tv_matrices`)."""
    x, vx, y, vy = (float(z) for z in tv_state)
    return np.array(tv_advance(x, vx, y, vy, float(u[0]), float(u[1]), dt))


def tv_advance(
    x: float, vx: float, y: float, vy: float, ux: float, uy: float, dt: float
) -> tuple[float, float, float, float]:
    """:func:`tv_step` written out on Python floats (the env's hot path)."""
    half = 0.5 * dt * dt
    return x + dt * vx + half * ux, vx + dt * ux, y + dt * vy + half * uy, vy + dt * uy


def tv_feedback(
    tv_state: ArrayLike,
    tv_ref: ArrayLike,
    gain: Sequence[Sequence[float]],
    u_min: ArrayLike,
    u_max: ArrayLike,
) -> tuple[float, float]:
    """Saturated TV feedback ``clip(K (xi - xi_ref), u_min, u_max)``."""
    e0, e1 = float(tv_state[0]) - float(tv_ref[0]), float(tv_state[1]) - float(tv_ref[1])
    e2, e3 = float(tv_state[2]) - float(tv_ref[2]), float(tv_state[3]) - float(tv_ref[3])
    k0, k1 = gain[0], gain[1]
    ux = k0[0] * e0 + k0[1] * e1 + k0[2] * e2 + k0[3] * e3
    uy = k1[0] * e0 + k1[1] * e1 + k1[2] * e2 + k1[3] * e3
    return clip(ux, u_min[0], u_max[0]), clip(uy, u_min[1], u_max[1])


def wrap_angle(angle: float) -> float:
    """Wrap to ``[-pi, pi)`` (an angle already inside is returned unchanged, bit for bit)."""
    if -math.pi <= angle < math.pi:
        return angle
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
