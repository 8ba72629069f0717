"""The vehicle models: analytic solutions, RK4 accuracy, Jacobians, the paper's TV matrices."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from gp_overtake_env.dynamics import (
    ev_advance,
    ev_derivative,
    ev_jacobians,
    ev_step,
    slip_angle,
    tv_advance,
    tv_feedback,
    tv_matrices,
    tv_step,
    wrap_angle,
)

L_F = L_R = 2.0
DT = 0.2


def rollout(state, u, steps, *, dt=DT, substeps=4, l_f=L_F, l_r=L_R):
    out = [np.asarray(state, dtype=float)]
    for _ in range(steps):
        out.append(ev_step(out[-1], u, dt, substeps, l_f, l_r))
    return np.array(out)


# --- ego vehicle: analytic solutions -------------------------------------------------------
@pytest.mark.parametrize("phi0", [0.0, 0.3, -1.2])
def test_straight_line_at_constant_speed(phi0):
    traj = rollout([5.0, -1.0, phi0, 42.0], [0.0, 0.0], 25)
    t = DT * np.arange(26)
    np.testing.assert_allclose(traj[:, 0], 5.0 + 42.0 * math.cos(phi0) * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 1], -1.0 + 42.0 * math.sin(phi0) * t, rtol=0, atol=1e-9)
    assert np.all(traj[:, 2] == phi0)
    assert np.all(traj[:, 3] == 42.0)


@pytest.mark.parametrize(
    ("delta", "accel", "l_f", "l_r"),
    [(0.2, 0.0, 2.0, 2.0), (-0.07, 0.0, 2.0, 2.0), (0.12, 3.0, 2.0, 2.0), (0.15, -2.0, 1.2, 1.8)],
)
def test_constant_steering_drives_the_kinematic_circle(delta, accel, l_f, l_r):
    """The centre of gravity moves on a circle of radius R = l_r / sin(alpha), whatever the speed."""
    alpha = math.atan(l_r / (l_r + l_f) * math.tan(delta))
    radius = l_r / math.sin(alpha)  # signed: positive turns left
    s0, d0, phi0, v0 = 3.0, 1.0, 0.25, 30.0
    traj = rollout([s0, d0, phi0, v0], [accel, delta], 40, l_f=l_f, l_r=l_r, substeps=8)
    assert np.all(traj[:, 3] > 0.0)  # no stop in this test
    centre = np.array([s0 - radius * math.sin(phi0 + alpha), d0 + radius * math.cos(phi0 + alpha)])
    dist = np.hypot(traj[:, 0] - centre[0], traj[:, 1] - centre[1])
    np.testing.assert_allclose(dist, abs(radius), rtol=1e-6)
    # The heading advances with the travelled arc length: phi - phi0 = arc / R.
    t = DT * np.arange(41)
    arc = v0 * t + 0.5 * accel * t**2
    np.testing.assert_allclose(traj[:, 2] - phi0, arc / radius, rtol=1e-12, atol=1e-12)
    # And the position is the point of the circle at that heading.
    heading = traj[:, 2] + alpha
    np.testing.assert_allclose(traj[:, 0], centre[0] + radius * np.sin(heading), atol=1e-4)
    np.testing.assert_allclose(traj[:, 1], centre[1] - radius * np.cos(heading), atol=1e-4)


def test_slip_angle_formula():
    assert slip_angle(0.2, 2.0, 2.0) == pytest.approx(math.atan(0.5 * math.tan(0.2)), abs=0)
    assert slip_angle(0.1, 1.0, 3.0) == pytest.approx(math.atan(0.75 * math.tan(0.1)), abs=0)
    assert slip_angle(0.0, 2.0, 2.0) == 0.0


@pytest.mark.parametrize(("accel", "delta"), [(0.0, 0.0), (0.0, 0.2), (-15.0, 0.2), (-3.0, -0.1)])
def test_zero_speed_stays_put(accel, delta):
    state = np.array([7.0, -2.0, 0.4, 0.0])
    for _ in range(5):
        state = ev_step(state, [accel, delta], DT, 4, L_F, L_R)
    np.testing.assert_array_equal(state, [7.0, -2.0, 0.4, 0.0])


@pytest.mark.parametrize(("v0", "accel"), [(0.1, -15.0), (1.0, -15.0), (2.0, -3.0), (9.0, -10.0)])
@pytest.mark.parametrize("substeps", [1, 4])
def test_braking_stops_the_car_without_reversing(v0, accel, substeps):
    """The speed is clipped at 0 and the car stops after exactly v0^2 / (2 |a|): never backwards."""
    state = np.array([0.0, 0.0, 0.0, v0])
    positions = [0.0]
    for _ in range(10):
        state = ev_step(state, [accel, 0.0], DT, substeps, L_F, L_R)
        assert state[3] >= 0.0
        positions.append(state[0])
    assert state[3] == 0.0
    assert np.all(np.diff(positions) >= 0.0), "the car moved backwards while braking"
    assert positions[-1] == pytest.approx(v0**2 / (2.0 * -accel), rel=1e-12)


def test_speed_never_negative_under_random_inputs():
    rng = np.random.default_rng(3)
    state = np.array([0.0, 0.0, 0.0, 5.0])
    for _ in range(3000):
        u = [rng.uniform(-15.0, 10.0), rng.uniform(-0.2, 0.2)]
        new = ev_step(state, u, DT, 4, L_F, L_R)
        assert new[3] >= 0.0
        # Forward motion only: the displacement never points against the heading by more than
        # the turn within the step (a car with v >= 0 does not reverse).
        step = new[:2] - state[:2]
        if np.hypot(*step) > 1e-9:
            mid_heading = 0.5 * (state[2] + new[2]) + slip_angle(u[1], L_F, L_R)
            assert step @ [math.cos(mid_heading), math.sin(mid_heading)] > 0.0
        state = new


# --- ego vehicle: integrator accuracy ------------------------------------------------------
def _reference_step(state, u, dt, l_f=L_F, l_r=L_R):
    sol = solve_ivp(
        lambda _t, z: ev_derivative(z, u, l_f, l_r), (0.0, dt), state, method="DOP853", rtol=1e-13, atol=1e-13
    )
    return sol.y[:, -1]


@pytest.mark.parametrize(
    ("state", "u"),
    [
        ([0.0, 0.0, 0.0, 60.0], [0.0, 0.2]),
        ([10.0, 1.0, 0.3, 30.0], [8.0, -0.15]),
        ([0.0, -2.0, -0.5, 45.0], [-6.0, 0.1]),
    ],
)
def test_rk4_matches_a_tight_reference_and_converges_at_fourth_order(state, u):
    dt = 0.4  # two control periods: a larger error makes the order visible above round-off
    ref = _reference_step(np.array(state), u, dt)
    errors = [np.max(np.abs(ev_step(state, u, dt, n, L_F, L_R) - ref)) for n in (1, 2, 4, 8)]
    assert errors[2] < 1e-4  # the default substeps (4 per 0.2 s) are accurate
    ratios = [errors[i] / errors[i + 1] for i in range(3)]
    for r in ratios:
        assert 12.0 < r < 20.0, f"RK4 error ratios per halving {ratios} are not ~16 (h^4)"


def test_default_step_matches_reference_over_an_episode():
    rng = np.random.default_rng(0)
    state = np.array([0.0, 0.0, 0.0, 60.0])
    ref = state.copy()
    for _ in range(50):
        u = [rng.uniform(-5.0, 5.0), rng.uniform(-0.05, 0.05)]
        state = ev_step(state, u, DT, 4, L_F, L_R)
        ref = _reference_step(ref, u, DT)
    np.testing.assert_allclose(state, ref, atol=1e-5)


def test_ev_advance_is_ev_step_on_floats():
    args = (0.4, 0.0, 0.1, 33.0)
    out = ev_advance(*args, 2.0, -0.1, DT, 4, L_F, L_R)
    assert all(type(z) is float for z in out)
    np.testing.assert_array_equal(out, ev_step(args, [2.0, -0.1], DT, 4, L_F, L_R))


# --- ego vehicle: Jacobians -----------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    state = np.array([rng.uniform(-50, 50), rng.uniform(-5, 5), rng.uniform(-1, 1), rng.uniform(5, 70)])
    u = np.array([rng.uniform(-15, 10), rng.uniform(-0.2, 0.2)])
    l_f, l_r = rng.uniform(1.0, 3.0, size=2)
    a_c, b_c = ev_jacobians(state, u, l_f, l_r)
    assert a_c.shape == (4, 4) and b_c.shape == (4, 2)
    eps = 1e-6
    num_a = np.column_stack(
        [
            (ev_derivative(state + eps * e, u, l_f, l_r) - ev_derivative(state - eps * e, u, l_f, l_r))
            / (2 * eps)
            for e in np.eye(4)
        ]
    )
    num_b = np.column_stack(
        [
            (ev_derivative(state, u + eps * e, l_f, l_r) - ev_derivative(state, u - eps * e, l_f, l_r))
            / (2 * eps)
            for e in np.eye(2)
        ]
    )
    np.testing.assert_allclose(a_c, num_a, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b_c, num_b, rtol=1e-6, atol=1e-6)


def test_derivative_is_the_paper_model():
    state, u = np.array([1.0, 2.0, 0.1, 50.0]), np.array([3.0, 0.1])
    alpha = math.atan(0.5 * math.tan(0.1))
    expected = [50 * math.cos(0.1 + alpha), 50 * math.sin(0.1 + alpha), 50 / 2.0 * math.sin(alpha), 3.0]
    np.testing.assert_allclose(ev_derivative(state, u, 2.0, 2.0), expected, rtol=1e-15)


# --- target vehicle ---------------------------------------------------------------------------
def test_tv_matrices_are_the_papers():
    a, b = tv_matrices(0.2)
    t = 0.2
    paper_a = np.array([[1, t, 0, 0], [0, 1, 0, 0], [0, 0, 1, t], [0, 0, 0, 1]], dtype=float)
    paper_b = np.array([[0.5 * t**2, 0], [t, 0], [0, 0.5 * t**2], [0, t]], dtype=float)
    np.testing.assert_array_equal(a, paper_a)
    np.testing.assert_allclose(b, paper_b, rtol=1e-15, atol=0)
    np.testing.assert_allclose(b, [[0.02, 0], [0.2, 0], [0, 0.02], [0, 0.2]], rtol=1e-15, atol=0)
    # They are the exact zero-order-hold discretisation of two double integrators.
    cont = np.zeros((6, 6))
    cont[0, 1] = cont[2, 3] = 1.0
    cont[1, 4] = cont[3, 5] = 1.0
    disc = expm(cont * t)
    np.testing.assert_allclose(disc[:4, :4], a, atol=1e-15)
    np.testing.assert_allclose(disc[:4, 4:], b, atol=1e-15)


def test_tv_step_is_a_xi_plus_b_u():
    rng = np.random.default_rng(1)
    for dt in (0.2, 0.05, 0.7):
        a, b = tv_matrices(dt)
        for _ in range(50):
            xi, u = rng.normal(size=4) * [100, 30, 4, 2], rng.normal(size=2) * [10, 0.4]
            np.testing.assert_allclose(tv_step(xi, u, dt), a @ xi + b @ u, rtol=1e-14, atol=1e-12)
            np.testing.assert_array_equal(tv_advance(*xi, *u, dt), tv_step(xi, u, dt))


def test_tv_feedback_is_the_saturated_linear_law():
    rng = np.random.default_rng(2)
    k = np.array([[0.0, -0.55, 0.0, 0.0], [0.0, 0.0, -0.63, -1.15]])
    u_min, u_max = np.array([-15.0, -0.4]), np.array([10.0, 0.4])
    clipped = 0
    for _ in range(200):
        xi, ref = rng.normal(size=4) * [50, 10, 3, 1], rng.normal(size=4) * [50, 10, 3, 1]
        expected = np.clip(k @ (xi - ref), u_min, u_max)
        clipped += np.any(expected != k @ (xi - ref))
        np.testing.assert_allclose(tv_feedback(xi, ref, k, u_min, u_max), expected, rtol=1e-14, atol=1e-14)
    assert clipped > 20  # the saturation was exercised


def test_wrap_angle():
    for angle in (0.0, 0.3, -3.0, math.pi - 1e-12, -math.pi):
        assert wrap_angle(angle) == angle  # inside: unchanged, bit for bit
    for angle in (math.pi, 4.0, -4.0, 10 * math.pi + 0.1, -7.5):
        w = wrap_angle(angle)
        assert -math.pi <= w < math.pi
        assert math.isclose(math.cos(w), math.cos(angle), abs_tol=1e-12)
        assert math.isclose(math.sin(w), math.sin(angle), abs_tol=1e-12)
