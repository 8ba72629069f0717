"""The recovery's plan of least violation against several opponents on the straight road is DAQP's exact
optimum (``QPTuning.exact_least_violation``): the same plan as OSQP run to a tight tolerance, whatever
OSQP solved before it, without OSQP; nowhere else; the option validated."""

from __future__ import annotations

import numpy as np
import pytest

from agents.smpc.qp import QPTuning

N = 10
XI0 = np.array([0.0, 1.5, 0.0, 50.0])  # the straight_qp fixture's reset state
U0 = np.zeros(2)
# Opponent 0's rows demand d >= 30 m from step 3 on: no plan meets them, the least violation is ~24 m.
SHUT = np.vstack([np.zeros((2, 3)), np.tile([-1.0, 0.0, 30.0], (N - 2, 1)), np.zeros((N, 3))])
SWERVE = np.vstack([np.zeros((3, 3)), np.tile([-1.0, 0.0, 2.5], (N - 3, 1)), np.zeros((N, 3))])


def test_the_plan_of_least_violation_is_the_exact_optimum(straight_qp):
    exact = straight_qp()
    tight = straight_qp(
        exact_least_violation=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=200_000, polish=True
    )
    a = exact.solve(XI0, U0, SHUT, min_violation=True)
    b = tight.solve(XI0, U0, SHUT, min_violation=True)
    assert a.solved and a.status == "solved (daqp)" and exact.exact_count == 1 and exact.solve_count == 0
    assert b.solved and "daqp" not in b.status and tight.exact_count == 0
    assert a.slack.max() > 20.0  # the rows cannot be met: the slack is the violation
    np.testing.assert_allclose(a.states, b.states, atol=1e-4)
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-4)
    assert a.objective == pytest.approx(b.objective, rel=1e-6)


def test_the_plan_does_not_depend_on_what_osqp_solved_before(straight_qp):
    fresh, used = straight_qp(), straight_qp()
    used.solve(XI0, U0, SWERVE)
    used.solve(XI0 + np.array([0.0, -1.0, 0.02, -5.0]), U0, np.zeros((2 * N, 3)))
    a, b = fresh.solve(XI0, U0, SHUT, min_violation=True), used.solve(XI0, U0, SHUT, min_violation=True)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.states, b.states)


@pytest.mark.parametrize(("opponents", "solve"), [(1, {"min_violation": True}), (2, {})])
def test_only_plans_of_least_violation_against_several_opponents_are_exact(straight_qp, opponents, solve):
    qp = straight_qp(opponents)
    rows = SWERVE if opponents == 2 else SWERVE[:N]
    result = qp.solve(XI0, U0, rows, **solve)
    assert result.solved and qp.exact_count == 0 and "daqp" not in result.status


def test_the_option_is_validated():
    with pytest.raises((TypeError, ValueError), match="exact_least_violation"):
        QPTuning(exact_least_violation=1)  # type: ignore[arg-type]
