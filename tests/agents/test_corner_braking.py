"""The opponent's corner braking (:meth:`AgentRoad.brake_for_corners`) on top of a predictor's mean:
the opponent's learned acceleration is kept, but never carries it past the speed it can make the
corners ahead with."""

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.road import OPPONENT_BRAKE, AgentRoad
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family

DT, N = 0.2, 10


def _road(track: str) -> AgentRoad:
    return AgentRoad(
        ControllerSpec(
            track=track, ev_a_lat_max=15.0, ev_u_min=(-15.0, -0.6), ev_u_max=(10.0, 0.6), ev_du_max=(5.0, 0.2)
        )
    )


def _corner_speed(road: AgentRoad, x: float) -> float:
    assert road.track is not None
    return float(np.interp(x % road.track.length, road.track.s_grid, road._opponent_speed))


def test_constant_predicted_speed_is_the_constant_velocity_law_bit_for_bit():
    road = _road("Melbourne")
    tv = np.array([1164.8, 33.37, -1.9, 0.4])
    without = road.brake_for_corners(tv, N, DT)
    with_mean = road.brake_for_corners(tv, N, DT, np.full(N + 1, tv[1]))
    for a, b in zip(without, with_mean, strict=True):
        np.testing.assert_array_equal(a, b)
    assert without[1][-1] < -5.0  # it brakes into the corner ahead (the case the test is about)


def test_a_learned_acceleration_stops_at_the_corner_speed():
    # Melbourne, a blocker accelerating out of a corner at +10 m/s², 6 m/s² short of the braking zone
    # of the next (circuit seed 73's 1801227896): the predictor's mean keeps accelerating.
    road = _road("Melbourne")
    tv = np.array([1164.8, 33.37, -1.9, 0.4])
    mean_vx = tv[1] + 10.0 * DT * np.arange(N + 1)
    dx, dvx = road.brake_for_corners(tv, N, DT, mean_vx)
    vx = mean_vx + dvx
    x = tv[0] + np.concatenate([[0.0], np.cumsum(0.5 * DT * (mean_vx[:-1] + mean_vx[1:]))]) + dx
    for k in range(1, N + 1):
        allowed = max(_corner_speed(road, x[k - 1]), vx[k - 1] - OPPONENT_BRAKE * DT)
        assert vx[k] == pytest.approx(min(vx[k - 1] + 10.0 * DT, allowed), abs=1e-9)
    # One more step of the +10 fits under the corner speed (35.9 m/s at 1164 m); then it brakes.
    assert vx[1] == pytest.approx(mean_vx[1]) and np.all(vx[2:] < mean_vx[2:]) and vx[-1] < tv[1] - 5.0


def test_on_a_straight_the_learned_acceleration_is_kept():
    road = _road("straight")
    tv = np.array([100.0, 20.0, 0.0, 0.0])
    dx, dvx = road.brake_for_corners(tv, N, DT, tv[1] + 3.0 * DT * np.arange(N + 1))
    assert not dx.any() and not dvx.any()
    road = _road("Monza")  # the long straight after the start: the corner speed is far above 30 m/s
    tv = np.array([300.0, 30.0, 0.0, 0.0])
    assert _corner_speed(road, 300.0) > 60.0
    dx, dvx = road.brake_for_corners(tv, N, DT, tv[1] + 3.0 * DT * np.arange(N + 1))
    np.testing.assert_allclose(dvx, 0.0, atol=1e-12)
    np.testing.assert_allclose(dx, 0.0, atol=1e-9)


def test_following_a_blocker_that_brakes_for_the_next_corner_is_not_a_collision():
    # 0.15.0 predicted the blocker's +10 m/s² through the braking zone, followed 3 m behind its bumper
    # at +9 m/s², and, when it braked, swerved into it.
    env = get_family("circuit_melbourne").make_env()
    try:
        episode = run_episode(env, agents.make("gp_smpc", env), 1801227896)
    finally:
        env.close()
    assert episode.outcome == "overtaken"
