"""The MPC QP: tracking, constraint satisfaction, failure reporting, fixed sparsity."""

from __future__ import annotations

import numpy as np
import pytest

from agents.smpc.prediction_model import linearize_discretize
from agents.smpc.qp import OvertakeQP, QPTuning, VehicleLimits
from gp_overtake_env.dynamics import ev_jacobians, ev_step

N = 10


def _solve(tuning: QPTuning, xi0, rows=None, u_prev=(0.0, 0.0)):
    qp = OvertakeQP(tuning)
    qp.reset(np.asarray(xi0, float))
    rows = np.zeros((N, 3)) if rows is None else rows
    return qp, qp.solve(np.asarray(xi0, float), np.asarray(u_prev, float), rows)


def test_unconstrained_solution_tracks_references():
    _, res = _solve(QPTuning(), [0.0, 1.5, 0.0, 55.0])
    assert res.solved and res.status == "solved"
    assert res.inputs[0, 0] > 0.0, "below v_ref: accelerate"
    assert res.inputs[0, 1] < 0.0, "left of d_ref = 0: steer right"
    assert abs(res.states[-1, 3] - 60.0) < abs(55.0 - 60.0)
    assert abs(res.states[-1, 1]) < 1.5


def test_at_reference_it_holds_still():
    _, res = _solve(QPTuning(), [0.0, 0.0, 0.0, 60.0])
    assert res.solved
    np.testing.assert_allclose(res.inputs, 0.0, atol=1e-6)


def test_a_lateral_reference_replaces_d_ref_for_the_solve():
    qp, held = _solve(QPTuning(), [0.0, 0.0, 0.0, 60.0])
    qp.lateral_reference = np.full(N, 2.0)  # pressure while following shows a wheel this way
    moved = qp.solve(np.array([0.0, 0.0, 0.0, 60.0]), np.zeros(2), np.zeros((N, 3)))
    assert held.solved and moved.solved
    assert abs(held.states[-1, 1]) < 1e-6
    assert moved.states[-1, 1] > 0.5 and moved.inputs[0, 1] > 0.0


def test_bounds_and_rates_hold_at_the_solution():
    st = VehicleLimits()
    _, res = _solve(QPTuning(), [0.0, 4.0, 0.1, 20.0], u_prev=(0.0, 0.05))
    assert res.solved
    u = res.inputs
    tol = 1e-5
    assert np.all(u >= np.array(st.u_min) - tol) and np.all(u <= np.array(st.u_max) + tol)
    du = np.diff(np.vstack([[0.0, 0.05], u]), axis=0)
    assert np.all(np.abs(du) <= np.array(st.du_max) + 1e-4)
    assert np.all(np.abs(res.states[1:, 1]) <= st.d_max + 1e-4)
    assert np.all(res.states[1:, 3] >= -1e-4)


def test_states_follow_the_discrete_model():
    xi0 = np.array([3.0, -1.0, 0.05, 58.0])
    _, res = _solve(QPTuning(), xi0)
    model = linearize_discretize(xi0, 0.2, 2.0, 2.0)
    np.testing.assert_allclose(res.states, model.rollout(res.inputs), atol=1e-4)


def test_exact_discretisation_matches_the_nonlinear_model_where_euler_does_not():
    xi0 = np.array([0.0, 0.0, 0.0, 60.0])
    model = linearize_discretize(xi0, 0.2, 2.0, 2.0)
    u = np.array([0.5, 0.01])
    truth = ev_step(xi0, u, 0.2, 200, 2.0, 2.0)
    np.testing.assert_allclose(model.step(xi0, u), truth, atol=1e-2)
    # Euler on the same linearisation misses the heading's share of d (about 4x at 60 m/s).
    a_c, b_c = ev_jacobians(xi0, np.zeros(2), 2.0, 2.0)
    euler_d = 0.2 * (b_c @ u)[1]
    assert abs(euler_d - truth[1]) > 0.5 * abs(truth[1])
    assert abs(model.step(xi0, u)[1] - truth[1]) < 0.02 * abs(truth[1])


def test_collision_rows_hold_at_the_solution():
    # d_k >= 2 for every step: -d + 2 <= 0.
    rows = np.tile([-1.0, 0.0, 2.0], (N, 1))
    rows[0] = 0.0  # step 1 cannot move 2 m from d=0 under the rate bounds; leave it free
    _, res = _solve(QPTuning(soft_collision=False), [0.0, 0.0, 0.0, 60.0], rows)
    assert res.solved
    d = res.states[1:, 1]
    assert np.all(d[1:] >= 2.0 - 1e-4)


def test_hard_infeasible_problem_is_reported_not_returned():
    rows = np.tile([-1.0, 0.0, 20.0], (N, 1))  # d_k >= 20: beyond the road
    _, res = _solve(QPTuning(soft_collision=False), [0.0, 0.0, 0.0, 60.0], rows)
    assert not res.solved
    assert "infeasible" in res.status
    assert res.inputs.size == 0


def test_soft_rows_turn_infeasibility_into_reported_slack():
    rows = np.tile([-1.0, 0.0, 20.0], (N, 1))
    _, res = _solve(QPTuning(soft_collision=True), [0.0, 0.0, 0.0, 60.0], rows)
    assert res.solved
    assert np.all(res.slack > 10.0)
    assert np.all(np.abs(res.states[1:, 1]) <= 5.0 + 1e-4)


def test_soft_penalty_is_exact_when_the_hard_problem_is_feasible():
    rows = np.tile([-1.0, 0.0, 1.0], (N, 1))
    rows[0] = 0.0
    _, hard = _solve(QPTuning(soft_collision=False), [0.0, 0.0, 0.0, 60.0], rows)
    _, soft = _solve(QPTuning(soft_collision=True), [0.0, 0.0, 0.0, 60.0], rows)
    assert hard.solved and soft.solved
    np.testing.assert_allclose(soft.slack, 0.0, atol=1e-5)
    np.testing.assert_allclose(soft.inputs, hard.inputs, atol=1e-4)


def test_update_keeps_the_pattern_when_entries_pass_through_zero():
    """At phi = 0 several Jacobian entries are exactly 0; after phi != 0 they are not.

    The solver must see the new values (a dropped pattern entry would silently keep a stale
    matrix): the solution after re-linearising must match a freshly set-up solver.
    """
    st = QPTuning(soft_collision=True)  # the rows below need their slack
    qp = OvertakeQP(st)
    qp.reset(np.array([0.0, 0.0, 0.0, 60.0]))
    rows = np.tile([-0.1, 0.995, -30.0], (N, 1))
    qp.solve(np.array([0.0, 0.0, 0.0, 60.0]), np.zeros(2), rows)
    xi = np.array([10.0, 1.0, 0.08, 57.0])
    warm = qp.solve(xi, np.array([0.3, 0.02]), rows)
    _, fresh = _solve(st, xi, rows, u_prev=(0.3, 0.02))
    assert warm.solved and fresh.solved
    np.testing.assert_allclose(warm.inputs, fresh.inputs, atol=1e-4)


def test_bad_rows_are_rejected():
    qp = OvertakeQP(QPTuning())
    qp.reset(np.array([0.0, 0.0, 0.0, 60.0]))
    with pytest.raises(ValueError, match="collision_rows"):
        qp.solve(np.array([0.0, 0.0, 0.0, 60.0]), np.zeros(2), np.zeros((N - 1, 3)))
    with pytest.raises(ValueError, match="collision_rows"):
        qp.solve(np.array([0.0, 0.0, 0.0, 60.0]), np.zeros(2), np.full((N, 3), np.nan))
