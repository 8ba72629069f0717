"""Vehicle models on a curved track, in the Frenet frame of its centre line (pure functions).

Conventions (SPEC §1, §9): ``s`` is the arc length along the centre line, ``d`` the lateral
offset, **positive to the left**; ``phi`` is the body heading relative to the track tangent,
positive to the left; the curvature ``kappa(s)`` is **positive when the track turns left**
(the centre of curvature lies on the ``d > 0`` side, at ``d = 1 / kappa``). SI units.

Ego vehicle (EV): the kinematic bicycle of :mod:`gp_overtake_env.dynamics`, written relative
to the moving tangent frame. State ``[s, d, phi, v]``, input ``[a, delta]``::

    alpha = arctan(l_r / (l_f + l_r) * tan(delta))        (slip angle of the centre of gravity)
    s'    = v cos(phi + alpha) / (1 - kappa(s) d)
    d'    = v sin(phi + alpha)
    phi'  = v / l_r * sin(alpha) - kappa(s) s'
    v'    = a            (0 while braking at standstill: the car stops, it does not reverse)

``1 - kappa d`` is the ratio of the car's distance to the centre of curvature to the radius;
it vanishes when the car reaches the centre of curvature, where the Frenet frame is singular.
Every function here clamps it to at least :data:`MIN_FRENET_DENOMINATOR` instead of raising
(so nothing in the hot path can divide by zero or flip the direction of travel); the result is
then not physical, and the env ends the episode off-road long before (a track narrower than
its corner radius keeps ``|kappa d| < 1`` on the road). With ``kappa = 0`` the model is the
straight-road one of :mod:`~gp_overtake_env.dynamics`.

* :func:`ev_advance_frenet` integrates it with RK4 under a zero-order hold on Python floats
  (the env's hot path), ``kappa`` evaluated at every RK4 stage's ``s`` (4 calls per substep),
  with the standstill rule of :func:`~gp_overtake_env.dynamics.ev_advance`. ``kappa=None``
  delegates to ``ev_advance``; a ``kappa`` that returns 0.0 gives the same bits too (the
  curvature terms enter as ``x / 1.0`` and ``x - 0.0 * y``, exact in IEEE arithmetic, and the
  operations are ordered as in ``ev_advance``).
* :func:`ev_advance_tabulated` is the same on a track's curvature table, the look-up of
  :meth:`Track.kappa_at <gp_overtake_env.tracks.track.Track.kappa_at>` written out (bit for bit).
* :func:`ev_derivative_frenet` is the continuous right-hand side, :func:`ev_jacobians_frenet`
  its Jacobians (for an MPC's linearisation; they need ``dkappa/ds`` for ``ds'/ds``).
* :func:`steering_limit_for_grip` is the grip limit of SPEC §9: the largest ``|delta|`` with
  ``v^2 tan(delta) / (l_f + l_r) <= a_lat_max`` (the car understeers, it does not turn tighter).
* :mod:`gp_overtake_env.frenet_batched` has the derivative, the Jacobians, the grip limit and
  :func:`periodic_lerp` at many points at once (numpy; an MPC's horizon of stages).

Target vehicle (TV): it stays the paper's double integrator, in Frenet coordinates
``(x, y) = (s, d)``, so it uses :func:`gp_overtake_env.dynamics.tv_advance` unchanged (there
is no ``tv_advance_frenet``). That is an approximation: ``vx`` is the TV's speed *of arc length
along the centre line*; at offset ``y`` in a corner of curvature ``kappa`` its true speed is
``vx (1 - kappa y)`` (slower on the inside, faster on the outside), and its lateral motion
ignores the centripetal coupling. Its speed reference is grip-limited along the lap by
:func:`grip_speed_profile` (evaluated with :func:`speed_at`): ``v_ref(x) <= sqrt(a_lat / |kappa(x)|)``
with braking ahead of corners.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from gp_overtake_env.dynamics import ArrayLike, ev_advance, slip_angle
from gp_overtake_env.scalars import larger

if TYPE_CHECKING:
    from gp_overtake_env.tracks.track import CurvatureTable

Curvature = Callable[[float], float]

# Lower bound on 1 - kappa d (see the module docstring): s' is at most 1000 v there.
MIN_FRENET_DENOMINATOR = 1e-3


def _denominator(kappa_value: float, d: float) -> float:
    den = 1.0 - kappa_value * d
    # `den < eps` (not max()) keeps a NaN a NaN: bad input must stay visible downstream.
    return MIN_FRENET_DENOMINATOR if den < MIN_FRENET_DENOMINATOR else den


def ev_advance_frenet(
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
    kappa: Curvature | None,
) -> tuple[float, float, float, float]:
    """Advance the EV by ``dt`` on a track of curvature ``kappa(s)``; returns ``(s, d, phi, v)``.

    RK4 with ``substeps`` steps under a zero-order hold of ``(a, delta)``. The speed is exact
    (``v' = a``), so each stage's speed is known in closed form; the stage positions
    ``(s, d)`` and headings follow the usual RK4 tableau, and ``kappa`` is called at each
    stage's ``s``. A substep in which braking would cross zero speed is integrated only up to
    the standstill time ``v / |a|`` and the rest of the hold stands still, as in
    :func:`~gp_overtake_env.dynamics.ev_advance`. ``kappa=None`` is the straight road
    (delegates to ``ev_advance``); ``kappa`` returning 0.0 reproduces it bit for bit.
    """
    if kappa is None:
        return ev_advance(s, d, phi, v, a, delta, dt, substeps, l_f, l_r)
    cos, sin = math.cos, math.sin
    eps = MIN_FRENET_DENOMINATOR
    alpha = math.atan(l_r / (l_r + l_f) * math.tan(delta))
    yaw = sin(alpha) / l_r  # path curvature of the centre of gravity (phi' per unit speed)
    h = dt / substeps
    for _ in range(substeps):
        tau, stops = h, False
        if a < 0.0 and v + a * h <= 0.0:
            tau, stops = -v / a, True  # reaches standstill within this substep
        if tau > 0.0:
            half = 0.5 * tau
            v_mid, v_end = v + 0.5 * a * tau, v + a * tau
            p_mid = v_mid * yaw
            # The variables mirror ev_advance so that kappa = 0 gives its exact operations:
            # h* heading of the velocity (phi + alpha), q* = s', p* = phi', r* = cos / den.
            h1 = phi + alpha
            c1, n1 = cos(h1), sin(h1)
            k = kappa(s)
            den = 1.0 - k * d
            if den < eps:
                den = eps
            q1 = v * c1 / den
            p1 = v * yaw - k * q1
            e1 = v * n1
            h2 = h1 + half * p1
            c2, n2 = cos(h2), sin(h2)
            k = kappa(s + half * q1)
            den = 1.0 - k * (d + half * e1)
            if den < eps:
                den = eps
            r2 = c2 / den
            q2 = v_mid * r2
            p2 = p_mid - k * q2
            h3 = h1 + half * p2
            c3, n3 = cos(h3), sin(h3)
            k = kappa(s + half * q2)
            den = 1.0 - k * (d + half * (v_mid * n2))
            if den < eps:
                den = eps
            r3 = c3 / den
            q3 = v_mid * r3
            p3 = p_mid - k * q3
            h4 = h1 + tau * p3
            c4, n4 = cos(h4), sin(h4)
            k = kappa(s + tau * q3)
            den = 1.0 - k * (d + tau * (v_mid * n3))
            if den < eps:
                den = eps
            q4 = v_end * c4 / den
            p4 = v_end * yaw - k * q4
            w = tau / 6.0
            s += w * (q1 + 2.0 * v_mid * (r2 + r3) + q4)
            d += w * (e1 + 2.0 * v_mid * (n2 + n3) + v_end * n4)
            phi += w * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            v = v_end
        if stops:
            v = 0.0  # braking at standstill does not reverse the car: nothing moves any more
            break
    return s, d, phi, larger(v, 0.0)


def ev_advance_tabulated(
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
    kappa_table: CurvatureTable,
) -> tuple[float, float, float, float]:
    """:func:`ev_advance_frenet` with ``kappa = track.kappa_at`` (``kappa_table`` is
    ``track.kappa_table()``), bit for bit: the look-up is written out at each RK4 stage.

    The env's hot path on a circuit. The stage arithmetic is ``ev_advance_frenet``'s and each
    look-up :meth:`~gp_overtake_env.tracks.track.Track.kappa_at`'s, operation for operation
    (``tests/env/test_frenet.py`` compares them); the products a full substep repeats
    (``0.5 * a * h``, ``a * h``, ``0.5 * h``, ``h / 6``) are taken once, with the same operands.
    """
    nodes, slopes, inv_ds, length = kappa_table
    floor, cos, sin = math.floor, math.cos, math.sin
    eps = MIN_FRENET_DENOMINATOR
    alpha = math.atan(l_r / (l_r + l_f) * math.tan(delta))
    yaw = sin(alpha) / l_r
    h = dt / substeps
    half_h, w_h, dv_mid, dv = 0.5 * h, h / 6.0, 0.5 * a * h, a * h
    for _ in range(substeps):
        stops = a < 0.0 and v + dv <= 0.0
        if stops:
            tau = -v / a  # reaches standstill within this substep
            half = 0.5 * tau
            v_mid = v + 0.5 * a * tau
            v_end = v + a * tau
            w = tau / 6.0
        else:
            tau = h
            half = half_h
            v_mid = v + dv_mid
            v_end = v + dv
            w = w_h
        if tau > 0.0:
            p_mid = v_mid * yaw
            h1 = phi + alpha
            c1, n1 = cos(h1), sin(h1)
            # kappa(s): u the position in node spacings, i its node.
            u = (s % length) * inv_ds
            i = floor(u)
            k = nodes[i] + (u - i) * slopes[i]
            den = 1.0 - k * d
            if den < eps:
                den = eps
            q1 = v * c1 / den
            p1 = v * yaw - k * q1
            e1 = v * n1
            h2 = h1 + half * p1
            c2, n2 = cos(h2), sin(h2)
            u = ((s + half * q1) % length) * inv_ds  # kappa(s + half * q1)
            i = floor(u)
            k = nodes[i] + (u - i) * slopes[i]
            den = 1.0 - k * (d + half * e1)
            if den < eps:
                den = eps
            r2 = c2 / den
            q2 = v_mid * r2
            p2 = p_mid - k * q2
            h3 = h1 + half * p2
            c3, n3 = cos(h3), sin(h3)
            u = ((s + half * q2) % length) * inv_ds  # kappa(s + half * q2)
            i = floor(u)
            k = nodes[i] + (u - i) * slopes[i]
            den = 1.0 - k * (d + half * (v_mid * n2))
            if den < eps:
                den = eps
            r3 = c3 / den
            q3 = v_mid * r3
            p3 = p_mid - k * q3
            h4 = h1 + tau * p3
            c4, n4 = cos(h4), sin(h4)
            u = ((s + tau * q3) % length) * inv_ds  # kappa(s + tau * q3)
            i = floor(u)
            k = nodes[i] + (u - i) * slopes[i]
            den = 1.0 - k * (d + tau * (v_mid * n3))
            if den < eps:
                den = eps
            q4 = v_end * c4 / den
            p4 = v_end * yaw - k * q4
            s += w * (q1 + 2.0 * v_mid * (r2 + r3) + q4)
            d += w * (e1 + 2.0 * v_mid * (n2 + n3) + v_end * n4)
            phi += w * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            v = v_end
        if stops:
            v = 0.0
            break
    return s, d, phi, larger(v, 0.0)


def ev_derivative_frenet(
    state: ArrayLike, u: ArrayLike, kappa_value: float, l_f: float, l_r: float
) -> np.ndarray:
    """Continuous Frenet EV dynamics ``f(state, u)`` at local curvature ``kappa_value``.

    Includes the standstill rule for ``v'`` (as :func:`~gp_overtake_env.dynamics.ev_derivative`,
    which it equals bit for bit when ``kappa_value = 0``).
    """
    _, d, phi, v = (float(z) for z in state)
    a, delta = float(u[0]), float(u[1])
    alpha = slip_angle(delta, l_f, l_r)
    heading = phi + alpha
    ds = v * math.cos(heading) / _denominator(kappa_value, d)
    dv = 0.0 if (v <= 0.0 and a < 0.0) else a
    return np.array([ds, v * math.sin(heading), v / l_r * math.sin(alpha) - kappa_value * ds, dv])


def ev_jacobians_frenet(
    state: ArrayLike, u: ArrayLike, kappa: float, dkappa_ds: float, l_f: float, l_r: float
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous Jacobians ``A_c = df/dstate`` (4x4), ``B_c = df/du`` (4x2) of the Frenet model.

    ``kappa`` and ``dkappa_ds`` are the curvature and its arc-length derivative at the state's
    ``s`` (``s`` enters only through them). With ``D = 1 - kappa d`` and ``h = phi + alpha``::

        ds'/ds = v cos h dkappa_ds d / D^2     ds'/dd = v cos h kappa / D^2
        ds'/dphi = -v sin h / D                ds'/dv = cos h / D
        dphi'/dx = [v sin(alpha) / l_r]_x - kappa ds'/dx - [x = s] dkappa_ds s'

    The standstill rule is ignored (``v' = a``: the linearisation of the smooth model). With
    ``kappa = dkappa_ds = 0`` this is :func:`~gp_overtake_env.dynamics.ev_jacobians` exactly.
    Inside the clamp of ``D`` (see the module docstring) the formulas are kept as they are.
    """
    _, d, phi, v = (float(z) for z in state)
    delta = float(u[1])
    c = l_r / (l_r + l_f)
    alpha = math.atan(c * math.tan(delta))
    dalpha = c / (math.cos(delta) ** 2 * (1.0 + (c * math.tan(delta)) ** 2))
    sh, ch = math.sin(phi + alpha), math.cos(phi + alpha)
    den = _denominator(kappa, d)
    s_dot = v * ch / den
    vc_dd = v * ch / (den * den)  # d(1/D)/dd = kappa / D^2 and d(1/D)/ds = dkappa_ds d / D^2
    fs = (vc_dd * (dkappa_ds * d), vc_dd * kappa, -v * sh / den, ch / den)
    fs_delta = -v * sh / den * dalpha
    a_c = np.array(
        [
            list(fs),
            [0.0, 0.0, v * ch, sh],
            [
                -dkappa_ds * s_dot - kappa * fs[0],
                -kappa * fs[1],
                -kappa * fs[2],
                math.sin(alpha) / l_r - kappa * fs[3],
            ],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    b_c = np.array(
        [
            [0.0, fs_delta],
            [0.0, v * ch * dalpha],
            [0.0, v / l_r * math.cos(alpha) * dalpha - kappa * fs_delta],
            [1.0, 0.0],
        ]
    )
    return a_c, b_c


def steering_limit_for_grip(
    v: float, a_lat_max: float | None, l_f: float, l_r: float, delta_max: float
) -> float:
    """The largest ``|delta|`` the grip allows at speed ``v`` (SPEC §9), at most ``delta_max``.

    The kinematic lateral acceleration at steering ``delta`` is ``v^2 tan(delta) / (l_f + l_r)``;
    the limit is ``arctan(a_lat_max (l_f + l_r) / v^2)``, rounded down if needed so that
    ``v * v * math.tan(limit) / (l_f + l_r) <= a_lat_max`` holds in floating point too (the
    bound is a constraint: overshooting it by an ulp is a violation). ``a_lat_max=None``
    (no grip limit) and ``v = 0`` give ``delta_max``. ``delta_max`` must lie in ``[0, pi/2)``.
    """
    if a_lat_max is None:
        return delta_max
    if a_lat_max < 0.0:
        raise ValueError(f"a_lat_max must be >= 0 or None, got {a_lat_max}")
    wheelbase = l_f + l_r
    vv = v * v
    if vv * math.tan(delta_max) / wheelbase <= a_lat_max:
        return delta_max  # covers v = 0 and speeds slow enough for full lock
    limit = math.atan(a_lat_max * wheelbase / vv)
    while limit > 0.0 and vv * math.tan(limit) / wheelbase > a_lat_max:
        limit = math.nextafter(limit, 0.0)  # one or two ulps at most
    return limit


def grip_speed_profile(
    kappa_grid: np.ndarray,
    ds: float,
    a_lat_max: float,
    a_brake: float,
    a_accel: float,
    v_max: float,
    closed: bool = True,
) -> np.ndarray:
    """The grip-limited speed reference at the grid points ``s_i = i ds`` of a lap.

    The largest profile with ``v_i <= min(v_max, sqrt(a_lat_max / |kappa_i|))`` whose braking
    and acceleration between neighbours are bounded::

        v_i^2 <= v_{i+1}^2 + 2 a_brake ds     (brake before a corner, at most a_brake)
        v_{i+1}^2 <= v_i^2 + 2 a_accel ds     (accelerate out of it, at most a_accel)

    ``closed`` makes the lap periodic (the point after the last is the first, also ``ds``
    away: the lap length is ``len(kappa_grid) * ds``). The classic backward and forward passes
    are min-plus recurrences on ``w = v^2``; their solution is a running minimum,
    ``w_i = min_{j >= i} (c_j + (j - i) b)``, vectorised as ``np.minimum.accumulate``. On a closed
    lap the minimum runs around the loop; one lap ahead (behind) suffices because going round
    again only adds to ``(j - i) b``, so the periodic fixed point is exact after one tiled pass
    each way, no iteration. The forward pass keeps the braking bound (it only lowers a point to
    within ``a_accel`` of its lowered predecessor). ``a_brake`` or ``a_accel`` may be ``inf``
    (no limit). Returns the speeds (same length as ``kappa_grid``).
    """
    kappa_abs = np.abs(np.asarray(kappa_grid, dtype=float))
    if kappa_abs.ndim != 1 or kappa_abs.size == 0:
        raise ValueError("kappa_grid must be a non-empty 1-D array")
    for name, value in (("ds", ds), ("a_lat_max", a_lat_max), ("a_brake", a_brake), ("a_accel", a_accel)):
        if not value > 0.0:
            raise ValueError(f"{name} must be > 0, got {value}")
    if not 0.0 < v_max < math.inf:
        raise ValueError(f"v_max must be finite and > 0, got {v_max}")
    n = kappa_abs.size
    with np.errstate(divide="ignore"):
        w = np.minimum(v_max * v_max, a_lat_max / kappa_abs)  # |kappa| = 0 -> inf -> v_max^2
    reps = 2 if closed else 1
    if math.isfinite(a_brake):
        b = 2.0 * a_brake * ds
        ramp = b * np.arange(reps * n)
        run = np.minimum.accumulate((np.tile(w, reps) + ramp)[::-1])[::-1] - ramp
        w = np.minimum(w, run[:n])  # min with w: the ramp's rounding must not raise a point
    if math.isfinite(a_accel):
        b = 2.0 * a_accel * ds
        ramp = b * np.arange(reps * n)
        run = np.minimum.accumulate(np.tile(w, reps) - ramp) + ramp
        w = np.minimum(w, run[-n:])
    return np.sqrt(w)


def speed_at(profile: Sequence[float] | np.ndarray, ds: float, s: float, length: float) -> float:
    """The profile of :func:`grip_speed_profile` at arc length ``s``, linearly interpolated.

    Periodic in ``length`` (``s`` may be any real; the segment from the last grid point back to
    the first spans ``length - (n - 1) ds``, normally ``ds``). A plain list is faster to index
    than an array for this scalar look-up.
    """
    n = len(profile)
    x = s % length
    i = int(x / ds)
    if i >= n - 1:
        i = n - 1
        span = length - i * ds
        v0, v1 = profile[i], profile[0]
    else:
        span = ds
        v0, v1 = profile[i], profile[i + 1]
    t = (x - i * ds) / span if span > 0.0 else 0.0
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)  # float rounding at the segment ends
    return float(v0 + t * (v1 - v0))


def periodic_lerp(table: Sequence[float], ds: float, length: float, s: float) -> float:
    """``table`` (a lap's values every ``ds``, ``len(table) * ds == length``) at arc length ``s``.

    Linear between nodes, periodic in ``length``; the hot-path look-up of the env's and the
    agents' circuit tables (a plain list; :func:`speed_at` also takes a shorter last segment).
    """
    u = (s % length) / ds
    i = int(u)
    n = len(table)
    a = table[i % n]
    return a + (u - i) * (table[(i + 1) % n] - a)
