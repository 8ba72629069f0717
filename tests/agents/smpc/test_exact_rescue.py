"""The exact second solve (DAQP) of a QP OSQP leaves unfinished: same optimum, infeasibility
certified, only where it is meant to apply, counted, and its options validated."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp

import agents
from agents.smpc.exact_qp import dense_hessian, solve_exactly
from agents.smpc.qp import OvertakeQP, QPTuning

N = 10


@pytest.fixture(scope="module")
def circuit_problem():
    """A real circuit solve: the MPC agent's QP data one step into a Monza episode."""
    env = gym.make("Overtake-v0", scenario="circuit", config={"track": "Monza"})
    agent = agents.make("mpc", env)
    obs, info = env.reset(seed=4)
    agent.reset(4)
    obs, *_, info = env.step(agent.act(obs, info))
    agent.act(obs, info)
    ev = np.asarray(obs[:4], dtype=float)
    return agent.qp.limits, ev, np.asarray(agent._u_prev, float), agent._stages


def _qp(limits, **tuning) -> OvertakeQP:
    return OvertakeQP(dataclasses.replace(QPTuning(), **tuning), limits)


def _solve(qp: OvertakeQP, problem, rows=None):
    _, ev, u_prev, stages = problem
    rows = np.zeros((N, 3)) if rows is None else rows
    qp.reset(ev, u_prev)
    return qp.solve(ev, u_prev, rows, stages=stages)


def test_a_solve_osqp_leaves_unfinished_is_solved_exactly(circuit_problem):
    limits = circuit_problem[0]
    reference = _solve(
        _qp(limits, exact_rescue=False, eps_abs=1e-9, eps_rel=1e-9, max_iter=100000), circuit_problem
    )
    assert reference.solved and "daqp" not in reference.status
    qp = _qp(limits, rescue_after=1)  # default exact_rescue: on circuits
    rescued = _solve(qp, circuit_problem)
    assert rescued.solved and rescued.status.startswith("solved (daqp, after ")
    assert qp.rescue_count == 1
    np.testing.assert_allclose(rescued.inputs, reference.inputs, atol=1e-6)
    np.testing.assert_allclose(rescued.states, reference.states, atol=1e-5)
    assert rescued.objective == pytest.approx(reference.objective, rel=1e-7)


def test_without_the_rescue_the_capped_solve_fails(circuit_problem):
    qp = _qp(circuit_problem[0], exact_rescue=False, max_iter=1)
    result = _solve(qp, circuit_problem)
    assert not result.solved and qp.rescue_count == 0


def test_an_infeasible_problem_is_certified_not_solved(circuit_problem):
    # Hard rows demanding d >= 30 m at every step: no plan on the road meets them.
    rows = np.tile([-1.0, 0.0, 30.0], (N, 1))
    qp = _qp(circuit_problem[0], soft_collision=False, rescue_after=1)
    result = _solve(qp, circuit_problem, rows)
    assert not result.solved
    assert result.status.startswith("primal infeasible (daqp")
    assert qp.rescue_count == 1


def test_one_opponent_on_the_straight_road_is_rescued_with_hard_rows_only():
    """Hard rows (the default): an unfinished solve goes to DAQP; soft rows keep OSQP alone (the
    paper's solver, bit for bit as before 0.13.0)."""
    xi0 = np.array([0.0, 1.5, 0.0, 50.0])
    for soft in (None, True):
        qp = OvertakeQP(QPTuning(max_iter=1, soft_collision=soft))
        qp.reset(xi0)
        result = qp.solve(xi0, np.zeros(2), np.zeros((N, 3)))
        hard = not soft
        assert result.solved == hard and qp.rescue_count == int(hard), f"soft_collision={soft}"
        if hard:
            assert result.status.startswith("solved (daqp, after ")


def test_solve_exactly_matches_a_known_optimum():
    # min (x0 - 1)^2 + (x1 - 2)^2  s.t.  x0 + x1 = 1, x0 >= 0.2: optimum (0.2, 0.8) (without the
    # bound: (0, 1)).
    hessian = dense_hessian(sp.csc_matrix(np.diag([2.0, 2.0])))
    a = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0]]))
    result = solve_exactly(
        hessian, np.array([-2.0, -4.0]), a, a.data, np.array([1.0, 0.2]), np.array([1.0, np.inf]), 100
    )
    assert result.solved and result.status == "solved"
    np.testing.assert_allclose(result.x, [0.2, 0.8], atol=1e-9)


def test_dense_hessian_mirrors_the_upper_triangle():
    upper = sp.triu(sp.csc_matrix(np.array([[2.0, 1.0], [1.0, 3.0]])), format="csc")
    np.testing.assert_array_equal(dense_hessian(upper), [[2.0, 1.0], [1.0, 3.0]])


@pytest.mark.parametrize(
    ("name", "value"), [("exact_rescue", "yes"), ("rescue_after", 0), ("rescue_max_iter", 0.5)]
)
def test_bad_rescue_options_are_refused(name, value):
    env = gym.make("Overtake-v0", scenario="paper")
    with pytest.raises(agents.AgentOptionError, match=name):
        agents.make("gp_smpc", env, **{name: value})


def test_several_opponents_on_the_straight_road_are_rescued_only_when_asked():
    xi0 = np.array([0.0, 1.5, 0.0, 50.0])
    for asked in (None, True):
        qp = OvertakeQP(QPTuning(max_iter=1, exact_rescue=asked), opponents=3)
        qp.reset(xi0)
        result = qp.solve(xi0, np.zeros(2), np.zeros((3 * N, 3)))
        assert result.solved == bool(asked) and qp.rescue_count == int(bool(asked))
