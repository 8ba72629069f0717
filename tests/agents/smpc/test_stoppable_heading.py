"""Headings the steering's rate can still take back before the straight road's edge
(``QPTuning.stoppable_heading``: several opponents, the straight road)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import agents
from agents.road import AgentRoad
from agents.smpc.edge_heading import MAX_ALLOWANCE, lateral_stop, stoppable_heading_bounds, stopping_at_once
from agents.smpc.qp import QPTuning
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family
from gp_overtake_env.dynamics import ev_advance

N = 10
SPEC = ControllerSpec()


def _peak_excursion(v: float, phi: float) -> float:
    """The env's own model, finely stepped: steering away from ``phi`` at the rate limit from
    straight wheels, how far the centre moves sideways before it turns back."""
    du, lock, dt = SPEC.ev_du_max[1], SPEC.ev_u_max[1], SPEC.dt
    d, heading, delta, peak = 0.0, phi, 0.0, 0.0
    for _ in range(20):
        delta = max(delta - du, -lock)
        for _ in range(100):  # 2 ms substeps: the peak inside a period, not only at its end
            _, d, heading, _ = ev_advance(0.0, d, heading, v, 0.0, delta, dt / 100, 1, SPEC.l_f, SPEC.l_r)
            peak = max(peak, d)
        if heading < -0.2:
            return peak
    raise AssertionError("never turned back")


@pytest.mark.parametrize("v", [15.0, 30.0, 45.0, 60.0])
@pytest.mark.parametrize("phi", [0.03, 0.1, 0.2, 0.3, 0.45])
def test_the_lateral_stop_is_the_env_models_sideways_excursion(v, phi):
    stop = float(lateral_stop(np.array(v), np.array(phi), SPEC.dt, 0.1, 0.2, SPEC.l_f, SPEC.l_r))
    assert stop == pytest.approx(_peak_excursion(v, phi), abs=0.01)


def test_the_lateral_stop_grows_with_heading_and_speed_and_is_zero_below_the_first_turn():
    phi = np.linspace(0.0, MAX_ALLOWANCE, 26)
    slow, fast = (lateral_stop(np.array(v), phi, SPEC.dt, 0.1, 0.2, SPEC.l_f, SPEC.l_r) for v in (30.0, 60.0))
    assert np.all(np.diff(slow) >= 0.0) and np.all(np.diff(fast) >= 0.0)
    assert np.all(fast >= slow)
    # below the first step's slip angle (|alpha| = atan(tan(0.1) / 2) = 0.05 rad) nothing moves sideways
    assert np.all(slow[phi <= 0.05] == 0.0)


def _plan(d: float, phi: float, v: float) -> np.ndarray:
    return np.column_stack(
        [0.2 * v * np.arange(N + 1), np.full(N + 1, d), np.full(N + 1, phi), np.full(N + 1, v)]
    )


def test_a_heading_is_bounded_where_its_sideways_motion_would_not_stop_before_the_edge():
    road, d_max = AgentRoad(SPEC), 4.99
    plan = _plan(3.0, 0.0, 50.0)  # 2 m from the left edge, 8 m from the right one
    lo, hi = stoppable_heading_bounds(road, plan[0], plan, np.zeros(2), d_max)
    stop = lateral_stop(np.array(50.0), hi, SPEC.dt, 0.1, 0.2, SPEC.l_f, SPEC.l_r)
    assert np.allclose(stop, d_max - 3.0, atol=0.05)  # the heading whose stop just fits
    assert np.all((hi > 0.3) & (hi < 0.45))
    assert np.all(np.isinf(lo))  # every heading up to MAX_ALLOWANCE stops within 8 m


def test_a_bound_is_eased_to_the_heading_the_car_can_still_reach():
    # at the edge, heading 0.45 rad into it: the bound gives way to the hardest turn away from now,
    # so the heading bound alone never makes the QP infeasible
    road, d_max = AgentRoad(SPEC), 4.99
    plan = _plan(4.9, 0.45, 50.0)
    _, hi = stoppable_heading_bounds(road, plan[0], plan, np.zeros(2), d_max)
    assert hi[0] > 0.15  # eased: 9 cm from the edge only 0.06 rad would stop in time
    heading, delta = 0.45, 0.0
    for k in range(N):
        delta = max(delta - 0.1, -0.2)
        heading += SPEC.dt * 50.0 / SPEC.l_r * math.sin(math.atan(0.5 * math.tan(delta)))
        assert hi[k] >= heading + 0.01 - 1e-9


def test_no_bound_is_tighter_than_the_heading_that_stops_at_once():
    # the road check skips its bounds for a rollout within stopping_at_once (+ the tolerance):
    # exact only if no bound ever lies inside it, at any offset and speed
    road, d_max = AgentRoad(SPEC), 4.99
    assert stopping_at_once(SPEC) == pytest.approx(0.05)
    for d in np.linspace(-d_max, d_max, 21):
        for v in (0.0, 5.0, 20.0, 47.3, 60.0, 90.0):
            lo, hi = stoppable_heading_bounds(
                road, np.array([0.0, d, 0.0, v]), _plan(d, 0.0, v), np.zeros(2), d_max
            )
            assert np.all(hi >= stopping_at_once(SPEC)) and np.all(lo <= -stopping_at_once(SPEC))


def test_the_option_is_checked():
    with pytest.raises((TypeError, ValueError), match="stoppable_heading"):
        QPTuning(stoppable_heading=1)  # type: ignore[arg-type]


@pytest.mark.parametrize("family", ["paper", "circuit_train"])
def test_one_opponent_or_a_circuit_never_bounds_the_headings(family):
    # one opponent (bit for bit 0.23.0's) and circuits (their own edge_heading) keep their QPs
    env = get_family(family).make_env()
    agent = agents.make("gp_smpc", env)
    obs, info = env.reset(seed=7)
    agent.reset(seed=7)
    for _ in range(20):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        assert agent.qp.heading_bounds is None
        if terminated or truncated:
            break
    env.close()
    assert agent.counters["stoppable_resolved"] == 0


def test_the_swerve_across_the_road_now_stays_on_it(episode_outcome):
    # train 3571017499 (benchmark seed 110), GP-SMPC, three blockers: behind the second one, plans of
    # least violation swung the car from 2.9 m right of the centre to 0.36 rad at 45 m/s toward the
    # left edge, from where no input kept it on the road (step 26). The first plan's heading bounds
    # stood at the expected plan's offsets, far from the swerve: the road check bounds the rollout's.
    assert episode_outcome("train", 3571017499, stoppable_heading=False) == "off_road"
    assert episode_outcome("train", 3571017499) == "overtaken"
