"""The Frenet-frame models: straight-road reduction, analytic circles, a world-frame cross-check,
Jacobians, the grip limit and the TV's grip-limited speed profile."""

import math

import numpy as np
import pytest

from gp_overtake_env.dynamics import ev_advance, ev_derivative, ev_jacobians, slip_angle
from gp_overtake_env.frenet import (
    MIN_FRENET_DENOMINATOR,
    ev_advance_frenet,
    ev_advance_tabulated,
    ev_derivative_frenet,
    ev_jacobians_frenet,
    grip_speed_profile,
    speed_at,
    steering_limit_for_grip,
)

L_F = L_R = 2.0


def _random_case(rng):
    """A random state, input and hold, standstills included (v = 0 and hard braking)."""
    v = 0.0 if rng.random() < 0.1 else rng.uniform(0.0, 80.0)
    state = (rng.uniform(-500.0, 500.0), rng.uniform(-6.0, 6.0), rng.uniform(-1.0, 1.0), v)
    u = (rng.uniform(-15.0, 10.0), rng.uniform(-0.6, 0.6))
    l_f, l_r = rng.uniform(1.0, 3.0), rng.uniform(1.0, 3.0)
    return state, u, float(rng.choice([0.2, 0.1, 0.05])), int(rng.integers(1, 9)), l_f, l_r


# --- exact reduction to the straight road ----------------------------------------------------
@pytest.mark.parametrize("kappa", [None, lambda s: 0.0], ids=["None", "zero"])
def test_straight_track_reproduces_ev_advance_bit_for_bit(kappa):
    rng = np.random.default_rng(20240611)
    for _ in range(3000):
        state, u, dt, substeps, l_f, l_r = _random_case(rng)
        expected = ev_advance(*state, *u, dt, substeps, l_f, l_r)
        assert ev_advance_frenet(*state, *u, dt, substeps, l_f, l_r, kappa) == expected


@pytest.mark.parametrize("name", ["Monza", "procedural:3"])
def test_tabulated_curvature_reproduces_kappa_at_bit_for_bit(name):
    """ev_advance_tabulated writes Track.kappa_at out: the same bits as calling it, on any s
    (negative, far laps ahead, at the lap's end) and through standstills."""
    from gp_overtake_env.tracks import load

    track = load(name)
    table = track.kappa_table()
    assert table is not None
    rng = np.random.default_rng(11)
    for n in range(3000):
        state, u, dt, substeps, l_f, l_r = _random_case(rng)
        s = state[0] + rng.choice([0.0, track.length, -track.length, 7.0 * track.length])
        state = (track.length * (n % 3) if n % 50 == 0 else s, *state[1:])
        expected = ev_advance_frenet(*state, *u, dt, substeps, l_f, l_r, track.kappa_at)
        assert ev_advance_tabulated(*state, *u, dt, substeps, l_f, l_r, table) == expected


def test_the_straight_track_has_no_curvature_table():
    from gp_overtake_env.tracks import load

    assert load("straight").kappa_table() is None


def test_zero_curvature_derivative_and_jacobians_are_the_straight_ones_exactly():
    rng = np.random.default_rng(7)
    for _ in range(500):
        state, u, _, _, l_f, l_r = _random_case(rng)
        np.testing.assert_array_equal(
            ev_derivative_frenet(state, u, 0.0, l_f, l_r), ev_derivative(state, u, l_f, l_r)
        )
        a_f, b_f = ev_jacobians_frenet(state, u, 0.0, 0.0, l_f, l_r)
        a_s, b_s = ev_jacobians(state, u, l_f, l_r)
        np.testing.assert_array_equal(a_f, a_s)
        np.testing.assert_array_equal(b_f, b_s)


# --- analytic solutions on a circle ----------------------------------------------------------
@pytest.mark.parametrize(("radius", "d0", "accel"), [(80.0, 0.0, 0.0), (-45.0, 0.0, 2.0), (60.0, 3.0, -1.0)])
def test_steady_cornering_on_a_circle_is_an_equilibrium(radius, d0, accel):
    """A car at offset d0 on a circle of (signed) radius R, steered so that its own path radius is
    R - d0 (sin(alpha) = l_r / (R - d0)) with its velocity along the tangent (phi = -alpha), keeps
    d = d0 and phi = -alpha for ever, and s' = v R / (R - d0); v(t) = v0 + a t exactly.

    This is an equilibrium of the Frenet ODE (d' = phi' = 0 at every RK4 stage), so the
    integrator reproduces it up to rounding alone: d and phi stay within 1e-9 over the lap.
    """
    kappa = 1.0 / radius
    alpha = math.asin(L_R / (radius - d0))
    delta = math.atan(math.tan(alpha) * (L_F + L_R) / L_R)
    assert slip_angle(delta, L_F, L_R) == pytest.approx(alpha, rel=1e-14)
    s, d, phi, v0 = 0.0, d0, -alpha, 40.0
    v = v0
    dt, steps = 0.2, int(2 * math.pi * abs(radius) / v0 / 0.2) + 1  # at least one lap
    for _ in range(steps):
        s, d, phi, v = ev_advance_frenet(s, d, phi, v, accel, delta, dt, 4, L_F, L_R, lambda _s: kappa)
        assert abs(d - d0) < 1e-9
        assert abs(phi + alpha) < 1e-9
    t = dt * steps
    assert v == pytest.approx(v0 + accel * t, rel=1e-12)
    # s' = v / (1 - kappa d0) with v linear in t: RK4 integrates it exactly.
    assert s == pytest.approx((v0 * t + 0.5 * accel * t * t) / (1.0 - kappa * d0), rel=1e-10)


def _world_rk4(x, y, psi, v, a, delta, dt, substeps):
    """Plain RK4 of the Cartesian kinematic bicycle (no standstill: the test keeps v > 0)."""
    alpha = slip_angle(delta, L_F, L_R)

    def f(z):
        return np.array(
            [z[3] * math.cos(z[2] + alpha), z[3] * math.sin(z[2] + alpha), z[3] / L_R * math.sin(alpha), a]
        )

    z, h = np.array([x, y, psi, v]), dt / substeps
    for _ in range(substeps):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return tuple(z)


@pytest.mark.parametrize("radius", [50.0, -120.0])
def test_frenet_on_a_circle_matches_the_world_frame_model(radius):
    """Random piecewise-constant inputs for 10 s: the Frenet trajectory mapped to the world (a
    circle through the origin heading +X, centre (0, R)) equals the Cartesian model's to 1e-8 m
    (both RK4 with h = 0.01 s; they differ by their O(h^4) truncation, measured ~3e-10 m)."""
    rng = np.random.default_rng(3)
    kappa = 1.0 / radius
    s, d, phi, v = 0.0, 1.5, 0.05, 25.0
    x, y, psi, vw = (radius - d) * math.sin(s / radius), radius - (radius - d) * math.cos(s / radius), phi, v
    dt, substeps = 0.1, 10
    for _ in range(100):
        a, delta = rng.uniform(-2.0, 2.0), rng.uniform(-0.08, 0.08) + math.atan(kappa * (L_F + L_R))
        s, d, phi, v = ev_advance_frenet(s, d, phi, v, a, delta, dt, substeps, L_F, L_R, lambda _s: kappa)
        x, y, psi, vw = _world_rk4(x, y, psi, vw, a, delta, dt, substeps)
        theta = s / radius  # tangent direction of the centre line
        assert (radius - d) * math.sin(theta) == pytest.approx(x, abs=1e-8)
        assert radius - (radius - d) * math.cos(theta) == pytest.approx(y, abs=1e-8)
        assert phi + theta == pytest.approx(psi, abs=1e-8)
        assert v == pytest.approx(vw, abs=1e-9)
    assert 150.0 < s < 350.0 and v > 0.0  # it did drive, and never stopped


def test_curvature_is_evaluated_at_every_rk4_stage():
    """4 calls per substep, at the stages' arc lengths; with varying curvature the error falls like
    h^4 (evaluating kappa once per substep would make it first order)."""
    calls = []

    def kappa(s):
        calls.append(s)
        return 0.02 * math.sin(s / 15.0)

    start = (3.0, 0.5, 0.02, 30.0, 1.0, 0.03)
    ev_advance_frenet(*start, 0.2, 4, L_F, L_R, kappa)
    assert len(calls) == 16 and calls[0] == 3.0
    assert len(set(calls)) > 12 and all(3.0 <= c <= 3.0 + 0.2 * 31.0 for c in calls)

    def run(substeps):
        return np.array(ev_advance_frenet(*start, 2.0, substeps, L_F, L_R, kappa))

    ref = run(1024)
    err = [np.max(np.abs(run(n) - ref)) for n in (8, 16, 32)]
    assert 10.0 < err[0] / err[1] < 22.0 and 10.0 < err[1] / err[2] < 22.0


def test_standstill_on_a_curve():
    """Braking stops the car at v0 / |a| and nothing moves afterwards, even in a corner."""
    kappa = lambda _s: 0.05  # noqa: E731
    s, d, phi, v = ev_advance_frenet(0.0, 1.0, 0.1, 3.0, -15.0, 0.1, 0.2, 4, L_F, L_R, kappa)
    assert v == 0.0
    again = ev_advance_frenet(s, d, phi, v, -15.0, 0.1, 0.2, 4, L_F, L_R, kappa)
    assert again == (s, d, phi, 0.0)
    # Stopping mid-substep equals integrating exactly to the standstill time (0.2 s) with a hold
    # that ends there: 0.2 s in 8 substeps covers 0.3 s in 12 when the car stops at 0.2 s.
    stop = ev_advance_frenet(0.0, 1.0, 0.1, 3.0, -15.0, 0.1, 0.3, 12, L_F, L_R, kappa)
    exact = ev_advance_frenet(0.0, 1.0, 0.1, 3.0, -15.0, 0.1, 0.2, 8, L_F, L_R, kappa)
    np.testing.assert_allclose(stop, exact, rtol=0, atol=1e-12)
    assert stop[0] > 0.0 and stop[3] == 0.0
    # A stop in the middle of a substep (at 2.2 / 15 s, in the 3rd of 4) is integrated exactly up
    # to the standstill time: compare with a fine integration of just that interval (the coarse
    # grid's RK4 error is ~1e-9 m here; running past the stop, or reversing, would be ~1e-2 m).
    mid = ev_advance_frenet(0.0, 1.0, 0.1, 2.2, -15.0, 0.1, 0.2, 4, L_F, L_R, kappa)
    fine = ev_advance_frenet(0.0, 1.0, 0.1, 2.2, -15.0, 0.1, 2.2 / 15.0, 64, L_F, L_R, kappa)
    np.testing.assert_allclose(mid, fine, rtol=0, atol=1e-8)
    assert mid[3] == 0.0


def test_beyond_the_centre_of_curvature_is_clamped_not_raised():
    # kappa d = 2: the car is past the centre of curvature. No exception, finite forward motion.
    out = ev_advance_frenet(0.0, 10.0, 0.0, 10.0, 0.0, 0.0, 0.2, 4, L_F, L_R, lambda _s: 0.2)
    assert all(math.isfinite(z) for z in out) and out[0] > 0.0
    f = ev_derivative_frenet([0.0, 10.0, 0.0, 10.0], [0.0, 0.0], 0.2, L_F, L_R)
    assert f[0] == pytest.approx(10.0 / MIN_FRENET_DENOMINATOR)


# --- Jacobians -----------------------------------------------------------------------------
def test_jacobians_match_central_finite_differences_with_curvature():
    rng = np.random.default_rng(11)
    k0, k1, wavelength = 0.03, 0.02, 40.0

    def kappa(s):
        return k0 + k1 * math.sin(s / wavelength)

    def rhs(z, u):
        return ev_derivative_frenet(z, u, kappa(z[0]), L_F, L_R)

    for _ in range(50):
        z = np.array([rng.uniform(0, 300), rng.uniform(-5, 5), rng.uniform(-0.5, 0.5), rng.uniform(1, 70)])
        u = np.array([rng.uniform(-15, 10), rng.uniform(-0.4, 0.4)])
        a_c, b_c = ev_jacobians_frenet(
            z, u, kappa(z[0]), k1 / wavelength * math.cos(z[0] / wavelength), L_F, L_R
        )
        a_fd = np.column_stack([(rhs(z + e, u) - rhs(z - e, u)) / 2e-6 for e in 1e-6 * np.eye(4)])
        b_fd = np.column_stack([(rhs(z, u + e) - rhs(z, u - e)) / 2e-6 for e in 1e-6 * np.eye(2)])
        scale = 1.0 + np.abs(a_c).max()
        np.testing.assert_allclose(a_c, a_fd, rtol=1e-6, atol=1e-6 * scale)
        np.testing.assert_allclose(b_c, b_fd, rtol=1e-6, atol=1e-6 * (1.0 + np.abs(b_c).max()))
        assert a_c[0, 0] != 0.0 and a_c[2, 0] != 0.0  # the curvature terms are exercised


# --- grip ------------------------------------------------------------------------------------
def test_steering_limit_holds_the_lateral_acceleration_exactly_at_the_limit():
    rng = np.random.default_rng(5)
    wheelbase = L_F + L_R
    for _ in range(2000):
        v, a_lat, delta_max = rng.uniform(0.5, 90.0), rng.uniform(0.5, 30.0), rng.uniform(0.05, 1.2)
        limit = steering_limit_for_grip(v, a_lat, L_F, L_R, delta_max)
        assert 0.0 < limit <= delta_max
        lateral = v * v * math.tan(limit) / wheelbase
        assert lateral <= a_lat
        if limit < delta_max:  # binding: the bound is reached, not undershot
            assert lateral == pytest.approx(a_lat, rel=1e-12)


def test_steering_limit_special_cases_and_monotonicity():
    assert steering_limit_for_grip(60.0, None, L_F, L_R, 0.2) == 0.2
    assert steering_limit_for_grip(0.0, 5.0, L_F, L_R, 0.2) == 0.2
    assert steering_limit_for_grip(1.0, 5.0, L_F, L_R, 0.2) == 0.2  # slow enough for full lock
    assert steering_limit_for_grip(30.0, 0.0, L_F, L_R, 0.2) == 0.0
    with pytest.raises(ValueError):
        steering_limit_for_grip(30.0, -1.0, L_F, L_R, 0.2)
    limits = [steering_limit_for_grip(v, 12.0, L_F, L_R, 0.5) for v in np.linspace(0.0, 90.0, 400)]
    assert all(b <= a for a, b in zip(limits[:-1], limits[1:], strict=True))
    assert limits[0] == 0.5 and limits[-1] < 0.01


# --- the TV's speed profile ----------------------------------------------------------------
def _lap_curvature(n, ds):
    """A lap with a few corners of different radii (7 m to 200 m) and straights between."""
    s = ds * np.arange(n)
    kappa = np.zeros(n)
    for centre, width, radius in (
        (300.0, 60.0, 7.0),
        (1400.0, 200.0, -40.0),
        (2500.0, 400.0, 200.0),
        (3490.0, 40.0, 15.0),
    ):
        kappa += np.exp(-0.5 * ((s - centre) / width) ** 2) / radius
    return kappa


def _reference_passes(kappa, ds, a_lat, a_brake, a_accel, v_max, laps=4):
    """The textbook loop: backward then forward passes around the lap until nothing changes."""
    n = len(kappa)
    with np.errstate(divide="ignore"):
        w = list(np.minimum(v_max**2, a_lat / np.abs(kappa)))
    for _ in range(laps):
        for i in range(2 * n - 1, -1, -1):
            w[i % n] = min(w[i % n], w[(i + 1) % n] + 2 * a_brake * ds)
    for _ in range(laps):
        for i in range(1, 2 * n + 1):
            w[i % n] = min(w[i % n], w[(i - 1) % n] + 2 * a_accel * ds)
    return np.sqrt(w)


@pytest.mark.parametrize("closed", [True, False])
def test_speed_profile_respects_grip_braking_and_acceleration(closed):
    ds, a_lat, a_brake, a_accel, v_max = 0.5, 12.0, 9.0, 4.0, 85.0
    kappa = _lap_curvature(7200, ds)
    v = grip_speed_profile(kappa, ds, a_lat, a_brake, a_accel, v_max, closed=closed)
    assert v.shape == kappa.shape and np.all(v > 0.0)
    with np.errstate(divide="ignore"):
        assert np.all(v <= np.minimum(v_max, np.sqrt(a_lat / np.abs(kappa))) * (1 + 1e-12))
    w = v**2
    nxt = np.roll(w, -1) if closed else w[1:]
    w = w if closed else w[:-1]
    assert np.all(w - nxt <= 2 * a_brake * ds + 1e-9)  # braking into the next point
    assert np.all(nxt - w <= 2 * a_accel * ds + 1e-9)  # accelerating out of it
    assert v.min() == pytest.approx(math.sqrt(a_lat * 7.0), rel=1e-3)  # the hairpin's apex
    assert v.max() < v_max  # no straight is long enough to reach v_max with these limits


def test_speed_profile_is_the_periodic_fixed_point_of_the_passes():
    ds = 2.0
    kappa = _lap_curvature(1800, ds)  # coarse grid: the loop reference stays quick
    args = (ds, 12.0, 9.0, 4.0, 85.0)
    v = grip_speed_profile(kappa, *args)
    np.testing.assert_allclose(v, _reference_passes(kappa, *args), rtol=1e-12)
    # Periodic: starting the lap elsewhere gives the same profile, rotated.
    np.testing.assert_allclose(grip_speed_profile(np.roll(kappa, 300), *args), np.roll(v, 300), rtol=1e-12)
    # A 15 m corner lies 110 m before the start: closing the lap limits the start's speed to
    # what the car gains after that corner; an open line starts unconstrained from behind.
    assert v[0] < 0.5 * grip_speed_profile(kappa, *args, closed=False)[0]


def test_straight_track_gives_v_max_and_no_limits_are_allowed():
    assert np.all(grip_speed_profile(np.zeros(1000), 0.5, 10.0, 9.0, 4.0, 70.0) == 70.0)
    kappa = _lap_curvature(2000, 2.0)
    v = grip_speed_profile(kappa, 2.0, 12.0, math.inf, math.inf, 85.0)
    with np.errstate(divide="ignore"):
        np.testing.assert_array_equal(v, np.sqrt(np.minimum(85.0**2, 12.0 / np.abs(kappa))))
    with pytest.raises(ValueError):
        grip_speed_profile(kappa, 0.0, 12.0, 9.0, 4.0, 85.0)


def test_speed_at_interpolates_periodically():
    profile = [10.0, 20.0, 40.0, 30.0]
    ds, length = 5.0, 20.0
    assert speed_at(profile, ds, 0.0, length) == 10.0
    assert speed_at(profile, ds, 2.5, length) == 15.0
    assert speed_at(profile, ds, 10.0, length) == 40.0
    assert speed_at(profile, ds, 17.5, length) == 20.0  # last segment wraps to the first point
    assert speed_at(profile, ds, 22.5 + 40.0, length) == 15.0  # later laps
    assert speed_at(profile, ds, -2.5, length) == 20.0  # and before the start
    assert speed_at(np.array(profile), ds, 12.5, length) == 35.0
    # A lap slightly longer than n ds: the wrap segment spans the remainder.
    assert speed_at(profile, ds, 18.0, 21.0) == pytest.approx(30.0 - 20.0 * 3.0 / 6.0)
