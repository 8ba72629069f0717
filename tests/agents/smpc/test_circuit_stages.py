"""A circuit's per-stage QP data, computed for all stages at once, is the stage-by-stage one."""

import dataclasses

import numpy as np
import pytest

from agents.road import AgentRoad
from agents.smpc.circuit_stages import GRIP_SHARE, circuit_stages
from agents.smpc.prediction_model import discretize_affine, linearize_along
from agents.spec import ControllerSpec
from gp_overtake_env.frenet import ev_derivative_frenet, ev_jacobians_frenet

RTOL = 1e-12
N = 10


def _road(track: str) -> AgentRoad:
    return AgentRoad(
        ControllerSpec(
            track=track, ev_a_lat_max=15.0, ev_u_min=(-15.0, -0.6), ev_u_max=(10.0, 0.6), ev_du_max=(5.0, 0.2)
        )
    )


def _plan(road: AgentRoad, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A plan ``(N+1, 4)`` and its inputs ``(N, 2)`` somewhere on the lap, slow ones included
    (where the steering lock, not the grip, binds)."""
    assert road.track is not None
    v0 = rng.choice([0.0, rng.uniform(0.0, 9.0), rng.uniform(9.0, 80.0)])
    v = np.maximum(v0 + np.cumsum(rng.uniform(-3.0, 2.0, N + 1)), 0.0)
    s = rng.uniform(0.0, 2.0 * road.track.length) + np.concatenate([[0.0], np.cumsum(0.2 * v[:-1] + 0.1)])
    states = np.column_stack([s, rng.uniform(-4.0, 4.0, N + 1), rng.uniform(-0.3, 0.3, N + 1), v])
    inputs = np.column_stack([rng.uniform(-15.0, 10.0, N), rng.uniform(-0.6, 0.6, N)])
    return states, inputs


def _linearize_stage_by_stage(road, states, inputs):
    """The reference: the scalar Frenet model at each stage, then the same exact discretisation."""
    spec, states = road.spec, states[:N]
    a_c, b_c, f0 = np.empty((N, 4, 4)), np.empty((N, 4, 2)), np.empty((N, 4))
    for k in range(N):
        s = float(states[k, 0])
        k_s, dk_s = road.kappa(s), road.dkappa(s)
        a_c[k], b_c[k] = ev_jacobians_frenet(states[k], inputs[k], k_s, dk_s, spec.l_f, spec.l_r)
        f0[k] = ev_derivative_frenet(states[k], inputs[k], k_s, spec.l_f, spec.l_r)
        f0[k, 3] = inputs[k, 0]
    return discretize_affine(a_c, b_c, f0, states, inputs, spec.dt)


@pytest.mark.parametrize("track", ["procedural:3", "Monza"])
def test_linearising_all_stages_at_once_is_linearising_each(track):
    road, rng = _road(track), np.random.default_rng(4)
    spec = road.spec
    on_straights = 0
    for _ in range(100):
        states, inputs = _plan(road, rng)
        s = states[:N, 0]
        kappa = road.kappa_along(s)
        on_straights += int(np.sum(kappa == 0.0))
        got = linearize_along(states[:N], inputs, spec.dt, spec.l_f, spec.l_r, kappa, road.dkappa_along(s))
        for x, y in zip(got, _linearize_stage_by_stage(road, states, inputs), strict=True):
            np.testing.assert_allclose(x, y, rtol=RTOL, atol=1e-15)
    assert on_straights > 0 or track == "Monza"


@pytest.mark.parametrize("track", ["procedural:3", "Monza"])
def test_circuit_stages_bounds_and_references_are_the_scalar_lookups(track):
    road, rng = _road(track), np.random.default_rng(5)
    for i in range(100):
        expected, inputs = _plan(road, rng)
        ev, u_prev = expected[0], np.array([rng.uniform(-15.0, 10.0), 0.0])
        stages = circuit_stages(road, ev, expected, inputs[1:] if i % 2 else None, u_prev, 0.3)
        stages.check(N)
        s_now, s_next, v_bar = expected[:N, 0], expected[1:, 0], expected[:N, 3]
        steer = [road.steering_for(float(x)) for x in s_now]
        np.testing.assert_allclose(stages.u_ref[:, 1], steer, rtol=RTOL, atol=0.0)
        profile = np.array([road.speed_limit(float(x)) for x in s_next])
        np.testing.assert_allclose(stages.v_ref, np.minimum(profile, road.spec.ev_v_ref), rtol=RTOL)
        assert np.all(stages.v_max >= profile)
        grip = [road.grip_steering(float(v)) * GRIP_SHARE for v in v_bar]
        np.testing.assert_allclose(stages.delta_max, grip, rtol=RTOL, atol=0.0)
        slope = [road.grip_slope(float(v)) * GRIP_SHARE for v in v_bar]
        np.testing.assert_allclose(stages.grip_slope, slope, rtol=RTOL, atol=0.0)
        # Stage k is linearised at the plan's state k with its input (the previous plan's, where given).
        given = np.column_stack([np.zeros(N), steer])
        if i % 2:
            given[: N - 1] = inputs[1:]
        reference = _linearize_stage_by_stage(road, expected, given)
        for x, y in zip((stages.a_d, stages.b_d, stages.c_d), reference, strict=True):
            np.testing.assert_allclose(x, y, rtol=RTOL, atol=1e-15)


def _stages():
    road = _road("Monza")
    states, inputs = _plan(road, np.random.default_rng(9))
    return circuit_stages(road, states[0], states, inputs, np.zeros(2), 0.5)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("c_d", (3, 1), r"CircuitStages\.c_d holds NaN"),
        ("d_hi", (2,), r"CircuitStages\.d_hi holds NaN"),
        ("grip_slope", (4,), r"CircuitStages\.grip_slope holds NaN"),
    ],
)
def test_stages_check_names_the_field_that_holds_nan(field, value, message):
    stages = _stages()
    stages.check(N)
    bad = np.array(getattr(stages, field), dtype=float)
    bad[value] = np.nan
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(stages, **{field: bad}).check(N)


def test_stages_check_lets_bounds_be_infinite_but_not_the_model():
    stages = _stages()
    open_road = np.full(N, np.inf)
    dataclasses.replace(stages, d_hi=open_road, v_max=open_road).check(N)  # bounds may be open
    bad = stages.v_bar.copy()
    bad[7] = np.inf
    with pytest.raises(ValueError, match=r"CircuitStages\.v_bar must be finite"):
        dataclasses.replace(stages, v_bar=bad).check(N)
    with pytest.raises(ValueError, match=r"CircuitStages\.u_ref must have shape \(10, 2\)"):
        dataclasses.replace(stages, u_ref=stages.u_ref[:9]).check(N)
    with pytest.raises(ValueError, match="bounds are empty"):
        dataclasses.replace(stages, d_lo=stages.d_hi + 1.0).check(N)
