"""Dropping back behind a car the EV is beside despite its predicted spread (``QPTuning.drop_back_spread``)."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.smpc.fallback import BRAKING_MARGIN, behind_front_within_reach
from experiments.benchmark.families import get_family


def test_a_step_clears_where_braking_gets_behind_the_front_and_asks_for_that_braking():
    s_brake = np.array([10.0, 20.0, 30.0, 40.0])
    front = np.array([5.0, 25.0, 45.0, 60.0])  # without the spread: 1 m behind it from step 1 on
    bound = np.array([-10.0, 0.0, 35.0, 55.0])  # with the spread: out of reach until step 2
    is_follow = np.array([True, True, True, False])
    clears, eased = behind_front_within_reach(bound, front, s_brake, is_follow)
    assert clears.tolist() == [False, True, True, False]  # step 3 is no follow row
    # Where the spread puts the front out of reach the row asks for the hardest braking, no more;
    # where it is within reach the row is the rectangle's.
    assert eased[1] == pytest.approx(20.0 + BRAKING_MARGIN)
    assert eased[2] == pytest.approx(35.0)


def test_beside_a_car_closing_the_door_the_ev_drops_back_behind_it(episode_outcome):
    # circuit_train 3739482649 of traffic seed 60: the EV 4 m behind the first car's centre, at its
    # speed and at the road edge, while it drifts toward the EV at 1-1.4 m/s. Its GP, never having
    # seen the EV beside it, spreads its position by 12 m (sigma) at step 10, so the rectangle's
    # front is out of the brakes' reach at every step: in 0.16.0 no step cleared, dropping back was
    # never tried, the recovery slotted in behind the second car from beside the first and the
    # door closed (collision at step 49). With the spread forgiven, it brakes out and passes later.
    assert episode_outcome("circuit_train", 3739482649) == "overtaken"
    assert episode_outcome("circuit_train", 3739482649, drop_back_spread=False) == "collision"


def test_only_the_spread_is_forgiven_not_the_front_margin(episode_outcome):
    # blocking 187625015 (benchmark seed 0), mpc: beside a blocker 10 m/s slower that squeezes right,
    # the chosen rows need 1 cm of slack. Eased to the blocker's body (a variant tried for 0.17.0) the
    # drop-back rows forgave the 2 m front margin too, a plan braking beside the blocker met them with
    # no slack and won: braked from 60 to 51 m/s beside it until it closed the door (collision at
    # step 31). With only the spread forgiven (for mpc there is none) it passes, as in 0.16.0.
    assert episode_outcome("blocking", 187625015, "mpc") == "overtaken"


def test_the_option_is_checked():
    env = get_family("circuit_train").make_env()
    with pytest.raises(ValueError, match="drop_back_spread"):
        agents.make("gp_smpc", env, drop_back_spread="yes")
    env.close()
