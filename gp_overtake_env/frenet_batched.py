"""The Frenet EV model of :mod:`gp_overtake_env.frenet` at many points at once (pure numpy).

An MPC on a circuit linearises the model at each of its horizon's ``N`` stages; a Python loop
over the scalar functions pays their call overhead ``N`` times. The functions here take arrays
over the points (leading axis ``N``) and repeat the scalar ones' arithmetic operation for
operation (the same IEEE operations in the same order, ``x ** 2`` as ``pow`` as in Python), so
they agree with them to rounding; where numpy's ``sin``/``cos``/``tan``/``arctan`` are libm's
(x86-64 without AVX-512, for one) they agree bit for bit. The tests check them against each
other on random states.

* :func:`ev_linearization_frenet_batched`: the right-hand side and its Jacobians in one pass, as
  :func:`~gp_overtake_env.frenet.ev_derivative_frenet` and
  :func:`~gp_overtake_env.frenet.ev_jacobians_frenet` per point (clamp of ``1 - kappa d`` and
  standstill rule included);
* :func:`steering_limit_for_grip_batched`: :func:`~gp_overtake_env.frenet.steering_limit_for_grip`
  at many speeds (rounded down in floating point as it is);
* :func:`periodic_lerp_batched`: :func:`~gp_overtake_env.frenet.periodic_lerp` at many ``s``.
"""

from __future__ import annotations

import math

import numpy as np

from gp_overtake_env.frenet import MIN_FRENET_DENOMINATOR


def _denominator(kappa: np.ndarray, d: np.ndarray) -> np.ndarray:
    # np.maximum, like the scalar clamp `den < eps`, keeps a NaN a NaN.
    return np.maximum(1.0 - kappa * d, MIN_FRENET_DENOMINATOR)


def ev_linearization_frenet_batched(
    states: np.ndarray,
    inputs: np.ndarray,
    kappa: np.ndarray,
    dkappa_ds: np.ndarray,
    l_f: float,
    l_r: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(f (N, 4), A_c (N, 4, 4), B_c (N, 4, 2))``: :func:`~gp_overtake_env.frenet.ev_derivative_frenet`
    and :func:`~gp_overtake_env.frenet.ev_jacobians_frenet` at each of ``states (N, 4)``,
    ``inputs (N, 2)``, ``kappa (N,)`` and ``dkappa_ds (N,)``, in one pass (they share the slip angle,
    the heading's sine and cosine and ``1 - kappa d``): an MPC's linearisation along its plan."""
    states, inputs = np.asarray(states, dtype=float), np.asarray(inputs, dtype=float)
    kappa, dkappa_ds = np.asarray(kappa, dtype=float), np.asarray(dkappa_ds, dtype=float)
    d, phi, v = states[:, 1], states[:, 2], states[:, 3]
    a, delta = inputs[:, 0], inputs[:, 1]
    n = len(states)
    # The scalar functions' intermediate values, each computed once (same operations, same order).
    c = l_r / (l_r + l_f)
    c_tan = c * np.tan(delta)
    alpha = np.arctan(c_tan)
    dalpha = c / (np.float_power(np.cos(delta), 2.0) * (1.0 + np.float_power(c_tan, 2.0)))
    heading = phi + alpha
    sh, ch = np.sin(heading), np.cos(heading)
    sin_alpha, v_lr = np.sin(alpha), v / l_r
    den = _denominator(kappa, d)
    vch = v * ch
    s_dot = vch / den
    vc_dd = vch / (den * den)  # d(1/D)/dd = kappa / D^2 and d(1/D)/ds = dkappa_ds d / D^2
    fs0, fs1, fs2, fs3 = vc_dd * (dkappa_ds * d), vc_dd * kappa, -v * sh / den, ch / den
    fs_delta = fs2 * dalpha
    minus_kappa = -kappa
    f = np.empty((n, 4))
    f[:, 0] = s_dot
    f[:, 1] = v * sh
    f[:, 2] = v_lr * sin_alpha - kappa * s_dot
    f[:, 3] = np.where((v <= 0.0) & (a < 0.0), 0.0, a)
    a_c = np.zeros((n, 4, 4))
    a_c[:, 0, 0], a_c[:, 0, 1], a_c[:, 0, 2], a_c[:, 0, 3] = fs0, fs1, fs2, fs3
    a_c[:, 1, 2], a_c[:, 1, 3] = vch, sh
    a_c[:, 2, 0] = -dkappa_ds * s_dot - kappa * fs0
    a_c[:, 2, 1] = minus_kappa * fs1
    a_c[:, 2, 2] = minus_kappa * fs2
    a_c[:, 2, 3] = sin_alpha / l_r - kappa * fs3
    b_c = np.zeros((n, 4, 2))
    b_c[:, 0, 1] = fs_delta
    b_c[:, 1, 1] = vch * dalpha
    b_c[:, 2, 1] = v_lr * np.cos(alpha) * dalpha - kappa * fs_delta
    b_c[:, 3, 0] = 1.0
    return f, a_c, b_c


def steering_limit_for_grip_batched(
    v: np.ndarray, a_lat_max: float | None, l_f: float, l_r: float, delta_max: float
) -> np.ndarray:
    """``(N,)``: :func:`~gp_overtake_env.frenet.steering_limit_for_grip` at each of the speeds ``v (N,)``."""
    v = np.asarray(v, dtype=float)
    if a_lat_max is None:
        return np.full(v.shape, float(delta_max))
    if a_lat_max < 0.0:
        raise ValueError(f"a_lat_max must be >= 0 or None, got {a_lat_max}")
    wheelbase = l_f + l_r
    vv = v * v
    full_lock = vv * math.tan(delta_max) / wheelbase <= a_lat_max  # v = 0 and slow enough for full lock
    with np.errstate(all="ignore"):  # where v = 0 (or nearly): at full lock, the value is not used
        limit = np.arctan(a_lat_max * wheelbase / vv)
    # Rounded down where the limit overshoots in floating point (one or two ulps at most); as
    # a_lat_max >= 0, tan(limit) > 0 there, so the scalar loop's `limit > 0` holds where it runs.
    over = (vv * np.tan(limit) / wheelbase > a_lat_max) & ~full_lock
    while over.any():
        limit[over] = np.nextafter(limit[over], 0.0)
        over &= vv * np.tan(limit) / wheelbase > a_lat_max
    limit[full_lock] = delta_max
    return limit


def periodic_lerp_batched(table: np.ndarray, ds: float, length: float, s: np.ndarray) -> np.ndarray:
    """:func:`~gp_overtake_env.frenet.periodic_lerp` of ``table`` (an array) at each of ``s``."""
    u = np.mod(np.asarray(s, dtype=float), length) / ds
    i = u.astype(np.intp)  # int() of u >= 0
    a = table.take(i, mode="wrap")  # table[i % n]
    return a + (u - i) * (table.take(i + 1, mode="wrap") - a)
