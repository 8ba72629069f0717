"""The safety rectangle's car lengths in arc length on a circuit (option ``arc_stretch``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.smpc.constraints import ConstraintGeometry, ConstraintTuning, arc_stretch, safety_rectangle
from agents.smpc.escape import has_way_back
from agents.smpc.options import SMPCOptions
from gp_overtake_env.traffic import MIN_ARC_FACTOR

N = 10


def _constant(kappa: float):
    return lambda s: np.full(np.shape(s), kappa)


def test_a_metre_of_car_spans_more_arc_on_the_inside_and_never_less_on_the_outside():
    s, x = np.linspace(0.0, 20.0, N), np.linspace(10.0, 30.0, N)
    centre = np.zeros(N)
    # A left-hand 13 m corner (kappa > 0): left is the inside.
    kappa = 1.0 / 13.0
    inside = arc_stretch(_constant(kappa), s, centre, x, np.full(N, 3.5))
    np.testing.assert_allclose(inside, 1.0 / (1.0 - 3.5 * kappa))  # the inner car sets it
    assert inside[0] == pytest.approx(1.37, abs=0.01)
    both = arc_stretch(_constant(kappa), s, np.full(N, 2.0), x, np.full(N, -3.0))
    np.testing.assert_allclose(both, 1.0 / (1.0 - 2.0 * kappa))  # the EV is the inner one here
    outside = arc_stretch(_constant(kappa), s, np.full(N, -3.0), x, np.full(N, -3.5))
    np.testing.assert_array_equal(outside, np.ones(N))  # never shorter than the car
    np.testing.assert_array_equal(arc_stretch(_constant(0.0), s, centre, x, np.full(N, 3.5)), np.ones(N))
    # The same corner turning right: the right is the inside.
    mirrored = arc_stretch(_constant(-kappa), s, centre, x, np.full(N, -3.5))
    np.testing.assert_allclose(mirrored, inside)
    # A centre of curvature inside the road: floored as in the env's gap rule.
    tight = arc_stretch(_constant(0.5), s, centre, x, np.full(N, 3.0))
    np.testing.assert_allclose(tight, 1.0 / MIN_ARC_FACTOR)


def test_curvature_is_taken_at_both_cars_and_half_way():
    s, x = np.zeros(N), np.full(N, 20.0)
    offset = np.full(N, 3.0)

    def corner_at(where: float):
        return lambda at: np.where(np.abs(np.asarray(at) - where) < 1.0, 0.1, 0.0)

    for where in (0.0, 10.0, 20.0):  # at the EV, half-way, at the TV
        np.testing.assert_allclose(arc_stretch(corner_at(where), s, offset, x, offset), 1.0 / 0.7)
    np.testing.assert_array_equal(arc_stretch(corner_at(5.0), s, offset, x, offset), np.ones(N))


def test_the_stretch_lengthens_the_car_lengths_of_the_extents_only():
    tuning, geometry = ConstraintTuning(), ConstraintGeometry()
    rng = np.random.default_rng(3)
    mean = np.column_stack([np.linspace(20, 60, N), np.full(N, 30.0), rng.uniform(-3, 3, N), np.zeros(N)])
    var = np.column_stack([rng.uniform(0, 0.5, N), np.zeros(N), rng.uniform(0, 0.5, N), np.zeros(N)])
    plain = safety_rectangle(40.0, mean, var, tuning, geometry)
    stretch = np.linspace(1.0, 2.0, N)
    long = safety_rectangle(40.0, mean, var, tuning, geometry, stretch=stretch)
    lengths = (stretch - 1.0) * geometry.veh_length
    np.testing.assert_allclose(long.rear - plain.rear, lengths, atol=1e-12)
    np.testing.assert_allclose(
        long.front - plain.front, lengths + (stretch - 1.0) * tuning.front_margin, atol=1e-12
    )
    np.testing.assert_array_equal(long.half_width, plain.half_width)
    np.testing.assert_array_equal(long.center_x, plain.center_x)
    same = safety_rectangle(40.0, mean, var, tuning, geometry, stretch=np.ones(N))
    np.testing.assert_allclose(same.front, plain.front, atol=1e-12)


def test_the_option_is_validated():
    assert SMPCOptions().constraints.arc_stretch == "way_back"
    for bad in ("both", True, None):
        with pytest.raises(ValueError, match="arc_stretch must be one of"):
            ConstraintTuning(arc_stretch=bad)  # type: ignore[arg-type]


def test_behind_a_car_on_the_inside_of_a_hairpin_the_way_back_counts_arc_length():
    # circuit_train 2964215055 of traffic seed 53 (0.14.0, arc_stretch "off"): the EV followed the
    # third car into a 13 m hairpin on its inside (d = -3.5); 8.8 m of s between the centres were
    # 4.6 m in the world, and it hit it. 0.15.0's body in arc length passed that episode; since
    # 0.16.0's corner-capped prediction it collides with and without (a squeeze beside the first car,
    # later), so the way back is checked here on its own, at Norisring's hairpin: there the body is
    # longer in arc length on the inside, and a follow that the metres of s allow is refused.
    env = gym.make("Overtake-v0", scenario="circuit", config={"track": "Norisring"})
    model = agents.make("gp_smpc", env).opponent_models[0]
    flat = agents.make("gp_smpc", env, arc_stretch="off").opponent_models[0]
    env.close()
    road = model.road
    grid = np.arange(1500.0, 1800.0, 0.5)
    s_apex = float(grid[np.argmax(np.abs(road.kappa_along(grid)))])
    kappa = road.kappa(s_apex)
    inside = 3.0 * np.sign(kappa)  # the inside of the hairpin
    assert 1.0 / abs(kappa) < 15.0
    steps = np.arange(N + 1)
    ev_expected = np.column_stack(
        [s_apex - 8.8 + 3.0 * 0.2 * steps, np.full(N + 1, inside), np.zeros((N + 1, 2))]
    )
    mean = np.column_stack(
        [s_apex + 3.0 * 0.2 * steps, np.full(N + 1, 3.0), np.full(N + 1, inside), np.zeros(N + 1)]
    )
    extra = model._extra_length(ev_expected, mean, None)
    stretch = arc_stretch(road.kappa, ev_expected[1:, 0], ev_expected[1:, 1], mean[1:, 0], mean[1:, 2])
    assert extra == pytest.approx(model.spec.veh_length * (stretch.max() - 1.0))
    assert extra > 1.0 and flat._extra_length(ev_expected, mean, None) == 0.0
    # The smallest gap from which the EV at 8 m/s can still fall in behind a car at 3 m/s ...
    gaps = np.arange(5.0, 30.0, 0.05)
    fits = [has_way_back(g, 8.0, 0.0, mean[:, 1], model.spec) for g in gaps]
    smallest = float(gaps[fits.index(True)])
    # ... is not enough once the body is counted in arc length: the way back is refused.
    gap = smallest + 0.5 * extra
    assert has_way_back(gap, 8.0, 0.0, mean[:, 1], model.spec)
    assert not has_way_back(gap - extra, 8.0, 0.0, mean[:, 1], model.spec)
