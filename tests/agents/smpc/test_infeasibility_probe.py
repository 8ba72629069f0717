"""DAQP's infeasibility probe (``QPTuning.infeasibility_probe``): against several opponents on the
straight road with hard rows it certifies an infeasible QP without (or before the end of) OSQP's
iterations, leaves every problem it can solve to OSQP, keeps OSQP's warm start, applies nowhere else,
and its options are validated."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.smpc.exact_qp import PROBED_INFEASIBLE
from agents.smpc.qp import QPTuning

N = 10
XI0 = np.array([0.0, 1.5, 0.0, 50.0])  # the straight_qp fixture's reset state
U0 = np.zeros(2)
FREE = np.zeros((2 * N, 3))
# Opponent 0's hard rows demand d >= 30 m at every step: no plan on the 12 m road meets them.
SHUT = np.vstack([np.tile([-1.0, 0.0, 30.0], (N, 1)), np.zeros((N, 3))])
# A reachable demand (d >= 2.5 m from step 4 on): the plan must swerve, so OSQP needs iterations.
SWERVE = np.vstack([np.zeros((3, 3)), np.tile([-1.0, 0.0, 2.5], (N - 3, 1)), np.zeros((N, 3))])


def test_an_expected_failure_is_certified_before_osqp_runs(straight_qp):
    qp = straight_qp()
    result = qp.solve(XI0, U0, SHUT, probe=True)
    assert not result.solved and result.status == PROBED_INFEASIBLE
    assert qp.probe_count == 1 and qp.solve_count == 0  # OSQP never ran


def test_a_solve_not_expected_to_fail_is_probed_after_probe_after_iterations(straight_qp):
    qp = straight_qp(probe_after=1)
    result = qp.solve(XI0, U0, SHUT)
    assert not result.solved and result.status == PROBED_INFEASIBLE
    assert qp.probe_count == 1 and qp.solve_count == 1 and result.iterations > 1


def test_without_the_probe_osqp_decides_alone(straight_qp):
    qp = straight_qp(infeasibility_probe=False, probe_after=1)
    result = qp.solve(XI0, U0, SHUT, probe=True)
    assert not result.solved and "daqp" not in result.status
    assert qp.probe_count == 0 and qp.solve_count == 1


def test_a_feasible_problem_is_osqps_to_answer_bit_for_bit(straight_qp):
    probed, plain = straight_qp(), straight_qp(infeasibility_probe=False)
    a = probed.solve(XI0, U0, SWERVE, probe=True)
    b = plain.solve(XI0, U0, SWERVE, probe=True)
    assert a.solved and probed.probe_count == 1 and "daqp" not in a.status
    assert a.status == b.status and a.iterations == b.iterations
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.states, b.states)


def test_after_a_probe_that_finds_a_solution_osqp_goes_on_to_it(straight_qp):
    """The swerve takes OSQP ~125 iterations. ``probe_after`` 100: OSQP stops at 100, DAQP finds the
    problem feasible, OSQP goes on from its own iterate and converges to the plan of an uninterrupted
    solve (to its tolerance); ``probe_after`` 20: it may go on for only 20 more, and fails unfinished."""
    split, whole = straight_qp(probe_after=100), straight_qp(infeasibility_probe=False)
    a, b = split.solve(XI0, U0, SWERVE), whole.solve(XI0, U0, SWERVE)
    assert b.solved and 100 < b.iterations < 200
    assert a.solved and split.probe_count == 1 and 100 < a.iterations <= 200
    assert a.states[4:, 1].min() >= 2.5 - 1e-4  # the swerve the rows ask for
    np.testing.assert_allclose(a.states, b.states, atol=1e-3)
    short = straight_qp(probe_after=20)
    c = short.solve(XI0, U0, SWERVE)
    assert not c.solved and c.status == "maximum iterations reached" and c.iterations == 40


def test_osqps_warm_start_is_kept_when_it_does_not_run(straight_qp):
    """A certified solve between two others leaves the next one exactly as if it had not happened."""
    with_gap, without = straight_qp(), straight_qp()
    for qp in (with_gap, without):
        qp.solve(XI0, U0, FREE)
    with_gap.solve(XI0, U0, SHUT, probe=True)
    a, b = with_gap.solve(XI0, U0, SWERVE), without.solve(XI0, U0, SWERVE)
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.inputs, b.inputs)


@pytest.mark.parametrize(
    ("opponents", "tuning", "solve"),
    [
        (1, {}, {}),  # one opponent: hard rows get the exact rescue instead
        (2, {"soft_collision": True}, {}),  # soft rows always have a solution
        (2, {}, {"min_violation": True}),  # so does the plan of least violation
    ],
)
def test_the_probe_applies_to_hard_rows_against_several_opponents_only(straight_qp, opponents, tuning, solve):
    qp = straight_qp(opponents, probe_after=1, **tuning)
    rows = SHUT if opponents == 2 else SHUT[:N]
    qp.solve(XI0, U0, rows, probe=True, **solve)
    assert qp.probe_count == 0


def test_the_options_are_validated_and_reach_the_agent():
    env = gym.make("Overtake-v0", scenario="train")
    agent = agents.make("mpc", env, infeasibility_probe=False, probe_after=50)
    assert agent.options.qp.infeasibility_probe is False and agent.options.qp.probe_after == 50
    with pytest.raises(ValueError, match="probe_after"):
        QPTuning(probe_after=0)
    with pytest.raises((TypeError, ValueError), match="infeasibility_probe"):
        QPTuning(infeasibility_probe="yes")  # type: ignore[arg-type]


def test_a_train_of_three_is_probed_and_a_circuit_never():
    """In traffic on the straight road the recovery's expected failures are certified by the probe and
    its plans of least violation are exact (``exact_least_violation``); on a circuit (the exact rescue's
    road) neither runs."""
    counts = {}
    for scenario in ("train", "circuit_train"):
        env = gym.make("Overtake-v0", scenario=scenario)
        agent = agents.make("mpc", env)
        agents.run_episode(env, agent, seed=1000)
        counts[scenario] = (agent.qp.probe_count, agent.qp.exact_count)
        env.close()
    assert min(counts["train"]) > 0 and counts["circuit_train"] == (0, 0)
