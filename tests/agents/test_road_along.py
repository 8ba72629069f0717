"""The agent road's look-ups along a plan (``*_along``) equal its scalar ones at every point,
one by one for a horizon's few points and in numpy for many (``SHORT_ALONG``)."""

import numpy as np
import pytest

from agents.road import SHORT_ALONG, AgentRoad
from agents.spec import ControllerSpec

RTOL = 1e-12


def _both_ways(along, x, *more):
    """``along`` of all of ``x`` at once (numpy) and of horizons of 10 (one by one), each ``(len(x),)``."""
    assert len(x) > SHORT_ALONG
    chunks = [
        along(*parts) for parts in zip(*(np.array_split(a, len(x) // 10) for a in (x, *more)), strict=True)
    ]
    return along(x, *more), np.concatenate(chunks)


def _spec(track: str, a_lat: float | None = 15.0) -> ControllerSpec:
    # The circuit scenario's car: steering lock 0.6 rad, which binds below ~9.4 m/s at 15 m/s².
    return ControllerSpec(
        track=track, ev_a_lat_max=a_lat, ev_u_min=(-15.0, -0.6), ev_u_max=(10.0, 0.6), ev_du_max=(5.0, 0.2)
    )


def _arc_lengths(road: AgentRoad, rng: np.random.Generator) -> np.ndarray:
    length = 1000.0 if road.track is None else road.track.length
    nodes = 0.0 if road.track is None else road.track.ds * np.arange(0, 400)
    return np.concatenate([np.atleast_1d(nodes), rng.uniform(0.0, 3.0 * length, 4000)])


@pytest.mark.parametrize(
    "track",
    # procedural:3 has straights with κ = 0 exactly (and dκ = 0 inside them) between its corners.
    ["procedural:3", "Monza", "straight"],
)
def test_track_lookups_along_a_plan_are_the_scalar_ones(track):
    road = AgentRoad(_spec(track))
    s = _arc_lengths(road, np.random.default_rng(1))
    for along, scalar in (
        (road.kappa_along, road.kappa),
        (road.dkappa_along, road.dkappa),
        (road.speed_limit_along, road.speed_limit),
        (road.steering_along, road.steering_for),
    ):
        expected = [scalar(float(x)) for x in s]
        for got in _both_ways(along, s):
            np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0.0)
    expected = np.array([road.limits(float(x)) for x in s])
    for got in _both_ways(lambda x: np.column_stack(road.limits_along(x)), s):
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0.0)
    kappa = road.kappa_along(s)
    np.testing.assert_array_equal(road.steering_along(s, kappa), road.steering_along(s))
    if track == "procedural:3":  # the straights and the corners are both exercised
        assert np.any(kappa == 0.0) and np.any(kappa != 0.0)
        assert np.any(road.dkappa_along(s) == 0.0) and np.any(road.dkappa_along(s) != 0.0)


@pytest.mark.parametrize("a_lat", [15.0, 3.0, None])
@pytest.mark.parametrize("track", ["procedural:3", "straight"])
def test_grip_lookups_along_a_plan_are_the_scalar_ones(track, a_lat):
    road = AgentRoad(_spec(track, a_lat))
    rng = np.random.default_rng(2)
    # Standstill, below and at the speed where the steering lock stops binding, random speeds.
    v = np.concatenate([[0.0, 1e-9, 0.5, 5.0, 9.0, 9.37, 9.4, 9.5], rng.uniform(0.0, 95.0, 3000)])
    expected_steering = [road.grip_steering(float(x)) for x in v]
    expected_slope = [road.grip_slope(float(x)) for x in v]
    for steering in _both_ways(road.grip_steering_along, v):
        np.testing.assert_allclose(steering, expected_steering, rtol=RTOL, atol=0.0)
    for slope in (*_both_ways(road.grip_slope_along, v), *_both_ways(road.grip_slope_along, v, steering)):
        np.testing.assert_allclose(slope, expected_slope, rtol=RTOL, atol=0.0)
    if a_lat is not None:  # the lock branch (slope 0) and the grip branch are both exercised
        assert np.any((slope == 0.0) & (v > 0.0)) and np.any(slope < 0.0)
    else:
        assert np.all(slope == 0.0) and np.all(steering == 0.6)


@pytest.mark.parametrize("track", ["procedural:3", "Monza"])
def test_lateral_reach_is_that_of_the_scalar_curvature(track):
    road, rng = AgentRoad(_spec(track)), np.random.default_rng(6)
    for _ in range(50):
        s = rng.uniform(0.0, 2.0 * road.track.length) + np.cumsum(rng.uniform(0.0, 15.0, 11))
        expected = np.column_stack([s, np.zeros(11), np.zeros(11), rng.uniform(0.0, 70.0, 11)])
        used = max(v * v * abs(road.kappa(float(x))) for x, v in zip(s, expected[:, 3], strict=True))
        t = 0.2 * np.arange(1, 11)
        reach = 0.5 * max(15.0 - used, 0.0) * t * t
        np.testing.assert_allclose(road.lateral_reach(expected, 0.2), reach, rtol=RTOL, atol=0.0)
