"""The batched Frenet model equals the scalar one point by point (to 1e-12 relative; bit for bit
where numpy's transcendental functions are libm's)."""

import math

import numpy as np
import pytest

from gp_overtake_env.frenet import (
    MIN_FRENET_DENOMINATOR,
    ev_derivative_frenet,
    ev_jacobians_frenet,
    periodic_lerp,
    steering_limit_for_grip,
)
from gp_overtake_env.frenet_batched import (
    ev_linearization_frenet_batched,
    periodic_lerp_batched,
    steering_limit_for_grip_batched,
)

RTOL = 1e-12
ATOL = 1e-15
"""For entries that are differences of terms of order one (a rounding there is not relative)."""


def _random_points(rng, n):
    """States, inputs, curvatures and dκ/ds of ``n`` points: a third on straights (κ = dκ = 0),
    some beyond the centre of curvature (the clamp of ``1 - κ d``), standstills, full braking."""
    states = np.column_stack(
        [
            rng.uniform(-500.0, 5000.0, n),
            rng.uniform(-8.0, 8.0, n),
            rng.uniform(-1.0, 1.0, n),
            np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.0, 90.0, n)),
        ]
    )
    inputs = np.column_stack([rng.uniform(-15.0, 10.0, n), rng.uniform(-0.7, 0.7, n)])
    kappa = rng.uniform(-0.15, 0.15, n) * (rng.random(n) < 0.67)
    dkappa = rng.uniform(-0.01, 0.01, n) * (kappa != 0.0)
    return states, inputs, kappa, dkappa


@pytest.mark.parametrize(("l_f", "l_r"), [(2.0, 2.0), (1.3, 2.7)])
def test_batched_derivative_and_jacobians_are_the_scalar_ones_at_every_point(l_f, l_r):
    rng = np.random.default_rng(20260518)
    states, inputs, kappa, dkappa = _random_points(rng, 4000)
    assert np.any(1.0 - kappa * states[:, 1] < MIN_FRENET_DENOMINATOR)  # the clamp is exercised
    assert np.any((states[:, 3] == 0.0) & (inputs[:, 0] < 0.0))  # and the standstill rule
    f, a_c, b_c = ev_linearization_frenet_batched(states, inputs, kappa, dkappa, l_f, l_r)
    assert f.shape == (4000, 4) and a_c.shape == (4000, 4, 4) and b_c.shape == (4000, 4, 2)
    for k in range(len(states)):
        np.testing.assert_allclose(
            f[k], ev_derivative_frenet(states[k], inputs[k], kappa[k], l_f, l_r), rtol=RTOL, atol=ATOL
        )
        a_s, b_s = ev_jacobians_frenet(states[k], inputs[k], kappa[k], dkappa[k], l_f, l_r)
        np.testing.assert_allclose(a_c[k], a_s, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(b_c[k], b_s, rtol=RTOL, atol=ATOL)


def test_batched_model_keeps_a_nan_a_nan():
    states = np.array([[0.0, math.nan, 0.0, 10.0], [0.0, 1.0, 0.0, 10.0]])
    inputs = np.zeros((2, 2))
    f, _, _ = ev_linearization_frenet_batched(states, inputs, np.array([0.1, 0.1]), np.zeros(2), 2.0, 2.0)
    assert np.isnan(f[0, 0]) and np.all(np.isfinite(f[1]))


@pytest.mark.parametrize("a_lat", [None, 0.0, 4.0, 15.0, 40.0])
@pytest.mark.parametrize("delta_max", [0.2, 0.6, 1.5])
def test_batched_grip_limit_is_the_scalar_one_at_every_speed(a_lat, delta_max):
    rng = np.random.default_rng(3)
    # Standstill, speeds slow enough for full lock, speeds at the grip, random speeds.
    v = np.concatenate([[0.0, 1e-3, 1.0, 5.0, 9.0, 9.5, 10.0], rng.uniform(0.0, 95.0, 3000)])
    batched = steering_limit_for_grip_batched(v, a_lat, 2.0, 2.0, delta_max)
    scalar = np.array([steering_limit_for_grip(float(x), a_lat, 2.0, 2.0, delta_max) for x in v])
    np.testing.assert_allclose(batched, scalar, rtol=RTOL, atol=0.0)
    if a_lat:  # both branches are exercised
        assert np.any(batched == delta_max) and np.any(batched < delta_max)
    if a_lat is not None:  # and the bound holds in floating point (rounded down where needed)
        assert np.all(v * v * np.tan(batched) / 4.0 <= a_lat)


def test_batched_grip_limit_rejects_negative_grip():
    with pytest.raises(ValueError):
        steering_limit_for_grip_batched(np.array([30.0]), -1.0, 2.0, 2.0, 0.2)


def test_batched_periodic_lerp_is_the_scalar_one_at_every_s():
    rng = np.random.default_rng(8)
    n, ds = 700, 0.499
    table = rng.normal(size=n) * (rng.random(n) < 0.7)  # zero stretches too
    length = n * ds
    s = np.concatenate(
        [ds * np.arange(-3, n + 3), rng.uniform(-2.0 * length, 3.0 * length, 5000), [length - 1e-9, 1e-12]]
    )
    batched = periodic_lerp_batched(table, ds, length, s)
    scalar = np.array([periodic_lerp(table.tolist(), ds, length, float(x)) for x in s])
    np.testing.assert_allclose(batched, scalar, rtol=RTOL, atol=0.0)
