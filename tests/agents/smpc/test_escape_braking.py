"""The way back behind a car that brakes (``ConstraintTuning.escape_braking``): the first acceleration
is bounded so that braking at the rate limit still stops behind it, against the lowest of its
predicted speeds, its corner law and its braking of now kept (:mod:`agents.smpc.escape`)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.road import AgentRoad
from agents.smpc.escape import (
    KEPT_BRAKING,
    assumed_braking_speeds,
    escape_accel_cap,
    time_behind,
)
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family

SPEC = ControllerSpec()  # dt 0.2, a in [-15, 10], 5 m/s² per step, cars 5 x 2 m
FAR = 150.0


def test_the_assumed_speeds_are_the_lowest_of_prediction_law_and_braking_kept():
    predicted = np.array([30.0, 29.5, 29.0])  # horizon 2, then held at 29
    law = np.array([30.0, 30.0, 28.0, 26.0, 24.0, 24.0])  # brakes for a corner at 24 m/s
    speeds = assumed_braking_speeds(predicted, law, 30.0, 0.0, 0.2)
    np.testing.assert_array_equal(speeds, [30.0, 29.5, 28.0, 26.0, 24.0])  # then held: no repeats
    # Observed braking at 10 m/s² (2 m/s a step) is kept, down to the law's lowest speed only.
    kept = assumed_braking_speeds(predicted, law, 30.0, 10.0, 0.2)
    np.testing.assert_array_equal(kept, [30.0, 28.0, 26.0, 24.0])
    # At least the horizon's N + 1 speeds are kept (the braking test reads the N-th).
    np.testing.assert_array_equal(
        assumed_braking_speeds(predicted, np.full(6, 30.0), 30.0, 0.0, 0.2), predicted
    )
    # Braking no harder than KEPT_BRAKING is the predictor's and the law's to foresee.
    gentle = assumed_braking_speeds(predicted, law, 30.0, KEPT_BRAKING, 0.2)
    np.testing.assert_array_equal(gentle, speeds)


def test_the_first_acceleration_of_the_way_back_is_applied_before_the_braking():
    steady = np.full(11, 20.0)
    # Without a_first the braking starts now, from a_prev - 5: the same as asking for that one.
    assert time_behind(20.0, 30.0, 0.0, steady, SPEC) == time_behind(
        20.0, 30.0, 0.0, steady, SPEC, a_first=-5.0
    )
    # 10 m/s faster, 15 m between the bumpers: braking now keeps the way back, full throttle first
    # (then five steps of the rate limit to full braking) does not.
    assert math.isinf(time_behind(20.0, 30.0, 0.0, steady, SPEC, a_first=-5.0))
    assert math.isfinite(time_behind(20.0, 30.0, 0.0, steady, SPEC, a_first=10.0))


def test_behind_a_braking_car_the_cap_is_lower_than_at_its_speed_of_now():
    ev = np.array([0.0, 0.0, 0.0, 30.0])
    braking = np.maximum(25.0 - 1.3 * np.arange(51), 12.0)  # 6.5 m/s² down to 12 m/s

    def cap(gap: float, speeds: list[np.ndarray] | None) -> float | None:
        return escape_accel_cap(ev, 5.0, [(np.array([gap, 25.0, 0.0, 0.0]), 0.0)], SPEC, FAR, 0.5, speeds)

    # 5 m/s faster, 7 m between the bumpers: the constant-speed closed form and the speed-profile
    # simulation give the same bound on a steady car, a braking one takes it from 7.6 to 0.4 m/s².
    at_its_speed, steady, behind_braking = (
        cap(12.0, None),
        cap(12.0, [np.full(51, 25.0)]),
        cap(12.0, [braking]),
    )
    assert at_its_speed is not None and steady is not None and behind_braking is not None
    assert steady == pytest.approx(at_its_speed, abs=1e-4)
    assert at_its_speed == pytest.approx(7.56, abs=0.01) and behind_braking == pytest.approx(0.39, abs=0.01)
    # 11 m between the bumpers full throttle is safe behind the steady car, not behind the braking one.
    assert cap(16.0, None) is None
    assert cap(16.0, [braking]) == pytest.approx(4.78, abs=0.01)
    assert cap(25.0, [braking]) is None  # far enough behind even so


def test_into_a_corner_the_ev_stops_closing_on_a_train_braking_harder_than_predicted(episode_outcome):
    # circuit_train 2174529863 of traffic seed 77 (Sochi): 40 m behind a train braking at 6.5 m/s² for
    # a slow right-hander, predicted at ~4.5, the EV accelerated from 40 to 46 m/s to pass the first
    # car on the right; the side combination then flipped, and from 29 m at 17.5 m/s closing the
    # rate-limited braking came too late (collision at step 31 in 0.18.0). Bounded by the braking
    # of now kept, the EV does not close in, and passes at step 153. (Both as 0.18.0's least
    # violation: with 0.19.0's, the nearest car's rows first, the default passes it too.)
    as_018 = {"nearest_rows_weight": 1.0}
    assert episode_outcome("circuit_train", 2174529863, escape_braking=True, **as_018) == "overtaken"
    assert episode_outcome("circuit_train", 2174529863, escape_braking=False, **as_018) == "collision"


def test_the_option_is_off_by_default():  # checked with the other switches: test_switches_checked
    env = get_family("circuit_train").make_env()
    assert not agents.make("gp_smpc", env).options.constraints.escape_braking
    env.close()


def _road(config: dict[str, Any]) -> AgentRoad:
    env = gym.make("Overtake-v0", **config)
    agent = agents.make("gp_smpc", env)
    env.reset(seed=1)
    agent.reset(seed=1)
    env.close()
    return agent.road


def test_the_corner_law_brakes_to_the_corner_and_never_speeds_up():
    # Norisring's hairpin (radius ~10 m at s ~ 1650): a car at 41 m/s 100 m before it brakes at the
    # assumed OPPONENT_BRAKE (6 m/s²) to the hairpin's speed for its assumed grip, and holds it.
    road = _road({"scenario": "circuit", "config": {"track": "Norisring"}})
    speeds = road.opponent_braking_speeds(np.array([1550.0, 41.0, 0.0, 0.0]), 50, 0.2)
    assert speeds.shape == (51,) and speeds[0] == 41.0
    assert np.all(np.diff(speeds) <= 0.0) and np.all(np.diff(speeds) >= -6.0 * 0.2 - 1e-9)
    assert 10.0 < speeds[-1] < 16.0 and np.all(speeds[30:] == speeds[-1])
    held = _road({}).opponent_braking_speeds(np.array([0.0, 41.0, 0.0, 0.0]), 5, 0.2)
    np.testing.assert_array_equal(held, np.full(6, 41.0))  # the straight road: no corners
