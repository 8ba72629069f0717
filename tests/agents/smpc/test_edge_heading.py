"""Headings the grip can still take back before the road's edge (``QPTuning.edge_heading``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.road import AgentRoad
from agents.smpc.circuit_stages import TERMINAL_HEADING, circuit_stages
from agents.smpc.edge_heading import MAX_ALLOWANCE, edge_heading_bounds
from agents.spec import ControllerSpec

N = 10
A_LAT = 15.0


def _road() -> AgentRoad:
    spec = ControllerSpec(
        track="procedural:3",
        ev_a_lat_max=A_LAT,
        ev_u_min=(-15.0, -0.6),
        ev_u_max=(10.0, 0.6),
        ev_du_max=(5.0, 0.2),
    )
    return AgentRoad(spec)


def _straight_stretch(road: AgentRoad) -> float:
    """An arc length from which the next 150 m are straight (κ = 0)."""
    assert road.track is not None
    s = np.arange(0.0, road.track.length, 1.0)
    flat = road.kappa_along(s) == 0.0
    for i in range(len(s) - 150):
        if flat[i : i + 150].all():
            return float(s[i])
    raise AssertionError("the procedural track has no straight 150 m")


def _plan(s0: float, d: float, phi: float, v: float) -> np.ndarray:
    """A plan ``(N+1, 4)`` holding ``d``, ``phi`` and ``v`` from ``s0``."""
    return np.column_stack(
        [s0 + 0.2 * v * np.arange(N + 1), np.full(N + 1, d), np.full(N + 1, phi), np.full(N + 1, v)]
    )


def _bounds_on_a_straight(d: float, phi: float, v: float) -> tuple[np.ndarray, np.ndarray]:
    """The bounds along a plan holding ``d``, ``phi``, ``v`` on a straight 10 m wide, from rest inputs."""
    road = _road()
    plan = _plan(_straight_stretch(road), d, phi, v)
    kappa, grip = road.kappa_along(plan[:, 0]), road.grip_steering_along(plan[:N, 3])
    return edge_heading_bounds(
        road, plan[0], plan, np.zeros(2), np.full(N, -5.0), np.full(N, 5.0), kappa, grip
    )


def test_the_bound_is_the_heading_whose_lateral_speed_the_grip_stops_before_the_edge():
    phi_lo, phi_hi = _bounds_on_a_straight(2.0, 0.0, 40.0)
    # 3 m to the left edge, 7 m to the right one, the whole grip spare on a straight
    np.testing.assert_allclose(phi_hi, math.sqrt(2.0 * A_LAT * 3.0) / 40.0)
    np.testing.assert_allclose(phi_lo, -min(math.sqrt(2.0 * A_LAT * 7.0) / 40.0, MAX_ALLOWANCE))
    # at the edge no room is left: the heading must be the curve's (0 here), which the car can take
    np.testing.assert_array_equal(_bounds_on_a_straight(5.0, 0.0, 40.0)[1], 0.0)


def test_a_heading_the_car_cannot_take_back_in_time_eases_the_bound_to_what_it_can_reach():
    # 0.3 rad towards an edge 1 m away at 50 m/s: no steering gets that back by the first stage
    phi_lo, phi_hi = _bounds_on_a_straight(4.0, 0.3, 50.0)
    assert phi_hi[0] > 0.25  # eased: the hardest turn right from 0.3 rad leaves about that
    assert np.all(np.diff(phi_hi[:3]) < 0.0)  # ... and less at each stage as it turns
    assert np.all(phi_lo <= phi_hi)


def test_the_stages_carry_the_bounds_only_when_asked_and_keep_the_terminal_heading():
    road = _road()
    s0 = _straight_stretch(road)
    plan = _plan(s0, 3.0, 0.02, 45.0)
    off = circuit_stages(road, plan[0], plan, None, np.zeros(2), 0.05)
    on = circuit_stages(road, plan[0], plan, None, np.zeros(2), 0.05, edge_heading=True)
    assert np.all(np.isinf(off.phi_hi[:-1])) and np.all(np.isfinite(on.phi_hi))
    assert on.phi_hi[-1] <= TERMINAL_HEADING + 1e-12 and on.phi_lo[-1] >= -TERMINAL_HEADING - 1e-12
    room = on.d_hi[:-1] - 3.0
    np.testing.assert_allclose(on.phi_hi[:-1], np.sqrt(2.0 * A_LAT * room) / 45.0)
    on.check(N)


@pytest.mark.slow
def test_a_plan_that_races_along_the_edge_to_pass_keeps_a_way_back(episode_outcome):
    # circuit_train 2203489331 of traffic seed 108 (first run this session, 0.19.0): at 51 m/s, 3.4 m
    # left of the centre and heading 0.10 rad to the edge (6.1 m), the plan accelerated to 56 m/s along
    # the edge to pass a car on its left; the next step had no solution, and braking and holding the
    # lane left the road at step 88. With the heading bounded the EV passes at step 152.
    assert episode_outcome("circuit_train", 2203489331, edge_heading=False) == "off_road"
    assert episode_outcome("circuit_train", 2203489331) == "overtaken"
