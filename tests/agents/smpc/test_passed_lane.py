"""Keeping out of the lane of a car the EV has passed (``ConstraintTuning.passed_lane``)."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc.passed_lane import passed_lane_rows, room_needed
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family
from gp_overtake_env.traffic import HEADWAY, LANE_MARGIN, SPACING_MARGIN

SPEC = ControllerSpec()


def _states(s0: float, v: float, d: float, n: int = 4) -> np.ndarray:
    """EV states ``[s, d, phi, v]`` at constant speed, steps 0..n."""
    out = np.zeros((n + 1, 4))
    out[:, 0] = s0 + v * SPEC.dt * np.arange(n + 1)
    out[:, 1], out[:, 3] = d, v
    return out


def _car(x0: float, vx: float, y: float, n: int = 4) -> np.ndarray:
    """Opponent states ``[x, vx, y, vy]`` at constant speed, steps 0..n."""
    out = np.zeros((n + 1, 4))
    out[:, 0] = x0 + vx * SPEC.dt * np.arange(n + 1)
    out[:, 1], out[:, 2] = vx, y
    return out


def test_the_room_is_what_the_order_keeping_of_the_car_behind_needs():
    car, ev = np.array([40.0, 20.0]), np.array([30.0, 30.0])
    expected = SPEC.veh_length + SPACING_MARGIN + HEADWAY * car + np.array([(1600.0 - 900.0) / 30.0, 0.0])
    assert room_needed(car, ev, SPEC) == pytest.approx(expected)


def test_a_slower_ev_close_ahead_of_a_passed_car_keeps_out_of_its_lane_on_its_side():
    ev = _states(0.0, 30.0, d=-4.0)  # 10 m ahead of the car, right of it, 10 m/s slower
    car = _car(-10.0, 40.0, y=0.0)
    rows = passed_lane_rows(ev, car, SPEC, margin=0.5)
    assert rows is not None
    half = SPEC.veh_width + LANE_MARGIN + 0.5
    # every step: d_k <= y_k - half (the EV stays right of the lane): q_y d + q_t <= 0 with q_y = +1
    assert np.allclose(rows, [[1.0, 0.0, half]] * 4)
    left = passed_lane_rows(_states(0.0, 30.0, d=4.0), car, SPEC, margin=0.5)
    assert left is not None and np.allclose(left, [[-1.0, 0.0, half]] * 4)


def test_no_rows_where_the_car_is_ahead_the_ev_is_in_its_lane_or_far_enough_ahead():
    car = _car(-10.0, 40.0, y=0.0)
    assert passed_lane_rows(_states(-20.0, 30.0, d=-4.0), car, SPEC, 0.5) is None  # car ahead
    assert passed_lane_rows(_states(0.0, 30.0, d=-1.0), car, SPEC, 0.5) is None  # in its lane now
    assert passed_lane_rows(_states(60.0, 50.0, d=-4.0), car, SPEC, 0.5) is None  # far ahead, faster


def test_across_the_lane_of_a_faster_passed_car_the_ev_is_not_hit_from_behind():
    # circuit_train 3523458637 of traffic seed 69: past the first car at 60 m/s, the EV braked to
    # 27 m/s to drop behind the second, which closed its side, then crossed the first car's lane to
    # pass the second on the other side, 7 m ahead of the first at 41 m/s: hit from behind at step
    # 44 (0.16.0 and 0.17.0 by default). Kept out of that lane until the car behind could brake for
    # it (the option, off by default: it fixes the traced cases only), it passes. Since 0.18.0 the
    # way back from inside its margin (on by default) passes it too, so both are asserted as 0.17.0
    # drove them, with it off.
    env = get_family("circuit_train").make_env()
    as_017 = {"way_back_inside_margin": False, "alongside_by_braking": False}
    episode = run_episode(env, agents.make("gp_smpc", env, passed_lane=True, **as_017), seed=3523458637)
    assert episode.outcome == "overtaken"
    assert run_episode(env, agents.make("gp_smpc", env, **as_017), seed=3523458637).outcome == "collision"
    env.close()


def test_held_back_behind_a_braking_car_the_ev_is_kept_out_of_the_lane_of_the_car_it_passed(episode_outcome):
    # circuit_train 3171545772 of traffic seed 59 with the option escape_braking: following the third
    # car into a slow corner, braking from 41 to 17 m/s, the EV let the passed second car come up
    # behind it (28 m to 5 m in five seconds) and then crossed into its lane (d -3.3 -> +3.1 m in six
    # steps, the car 14 m to 5 m behind): hit from behind at step 130 without passed_lane, an
    # overtake at step 170 with it. (By default, neither option, it passes at step 124.)
    assert episode_outcome("circuit_train", 3171545772, escape_braking=True, passed_lane=True) == "overtaken"
    assert (
        episode_outcome("circuit_train", 3171545772, escape_braking=True, edge_heading=False) == "collision"
    )
