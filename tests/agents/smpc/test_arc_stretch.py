"""The safety rectangle's car lengths in arc length on a circuit (option ``arc_stretch``)."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc.constraints import ConstraintGeometry, ConstraintTuning, arc_stretch, safety_rectangle
from agents.smpc.options import SMPCOptions
from experiments.benchmark.families import get_family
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
    # circuit_train 2964215055 of traffic seed 53: the EV followed the third car into a 13 m
    # hairpin on its inside (d = -3.5); 8.8 m of s between the centres were 4.6 m in the world,
    # and it hit it (0.14.0, arc_stretch "off"). With the body in arc length the way back behind
    # it is gone before the hairpin: the EV does not fall in that close, and passes.
    env = get_family("circuit_train").make_env()
    assert run_episode(env, agents.make("gp_smpc", env), seed=2964215055).outcome == "overtaken"
    off = run_episode(env, agents.make("gp_smpc", env, arc_stretch="off"), seed=2964215055)
    assert off.outcome == "collision"
    env.close()
