"""Vehicle models as pure functions (numpy only, no Gymnasium).

Ego vehicle (EV): the continuous kinematic bicycle model of the paper's ``problem.tex``,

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
state ``[x, vx, y, vy]`` and input ``[ux, uy]`` (``results.tex``), and its saturated
linear feedback ``u = clip(K (xi - xi_ref))``.

The step functions work on Python floats internally: for 4-vectors that is several times
faster than numpy arithmetic, and the env steps in microseconds because of it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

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
    """Advance the EV by ``dt`` with ``u`` held constant, RK4 with ``substeps`` steps."""
    s, d, phi, v = (float(z) for z in state)
    a = float(u[0])
    alpha = slip_angle(float(u[1]), l_f, l_r)
    h = dt / substeps
    for _ in range(substeps):
        k1 = _ev_rhs(phi, v, a, alpha, l_r)
        k2 = _ev_rhs(phi + 0.5 * h * k1[2], v + 0.5 * h * k1[3], a, alpha, l_r)
        k3 = _ev_rhs(phi + 0.5 * h * k2[2], v + 0.5 * h * k2[3], a, alpha, l_r)
        k4 = _ev_rhs(phi + h * k3[2], v + h * k3[3], a, alpha, l_r)
        w = h / 6.0
        s += w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        d += w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        phi += w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        v += w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        if v < 0.0:
            v = 0.0
    return np.array((s, d, phi, v))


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
    """``A xi + B u`` for the TV, written out (it is the hot path of the env)."""
    x, vx, y, vy = (float(z) for z in tv_state)
    ux, uy = float(u[0]), float(u[1])
    half = 0.5 * dt * dt
    return np.array((x + dt * vx + half * ux, vx + dt * ux, y + dt * vy + half * uy, vy + dt * uy))


def tv_feedback(
    tv_state: ArrayLike,
    tv_ref: ArrayLike,
    gain: Sequence[Sequence[float]],
    u_min: ArrayLike,
    u_max: ArrayLike,
) -> tuple[float, float]:
    """Saturated TV feedback ``clip(K (xi - xi_ref), u_min, u_max)``."""
    e = [float(tv_state[i]) - float(tv_ref[i]) for i in range(4)]
    ux = sum(gain[0][i] * e[i] for i in range(4))
    uy = sum(gain[1][i] * e[i] for i in range(4))
    return (min(max(ux, u_min[0]), u_max[0]), min(max(uy, u_min[1]), u_max[1]))


def wrap_angle(angle: float) -> float:
    """Wrap to ``[-pi, pi)``."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
