"""The plan of least violation against several opponents, the nearest one's rows first
(``QPTuning.nearest_rows_weight``, :mod:`agents.smpc.least_violation`)."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.smpc.least_violation import largest_violation, least_violation_plan, row_weights
from agents.smpc.qp_settings import QPResult
from experiments.benchmark.families import get_family


def test_the_nearest_opponent_keeps_its_rows_and_the_others_are_scaled():
    weights = row_weights([40.0, 12.0, 70.0], 10.0, 2, 0.25)
    assert weights is not None
    np.testing.assert_array_equal(weights[:, 0], [0.25, 0.25, 1.0, 1.0, 0.25, 0.25])
    assert row_weights([40.0], 10.0, 2, 0.25) is None  # one opponent: nothing to weigh
    assert row_weights([40.0, 12.0], 10.0, 2, 1.0) is None  # all alike
    np.testing.assert_array_equal(row_weights([-3.0, 12.0], 0.0, 1, 0.5)[:, 0], [1.0, 0.5])  # behind counts


def test_the_largest_violation_is_that_of_the_rows_as_they_are():
    states = np.array([[0.0, 0.0, 0.0, 20.0], [4.0, 1.0, 0.0, 20.0], [8.0, 2.0, 0.0, 20.0]])
    rows = np.array(
        [
            [1.0, 0.0, -0.5],  # opponent 0, step 1: d <= 0.5, violated by 0.5
            [1.0, 0.0, -3.0],  # step 2: d <= 3, holds
            [0.0, 1.0, -7.0],  # opponent 1, step 1: s <= 7, holds
            [0.0, 1.0, -6.0],  # step 2: s <= 6, violated by 2
        ]
    )
    np.testing.assert_allclose(largest_violation(rows, states), [0.5, 2.0])
    rows[3] = 0.0  # an inactive row asks nothing, whatever its offset
    np.testing.assert_allclose(largest_violation(rows, states), [0.5, 0.0])


def _plan(slack: list[float], d: float) -> QPResult:
    states = np.array([[0.0, 0.0, 0.0, 20.0], [4.0, d, 0.0, 20.0]])
    return QPResult(
        solved=True, status="solved", inputs=np.zeros((1, 2)), states=states, slack=np.array(slack)
    )


def test_the_candidates_are_compared_by_the_weighted_slack_and_report_the_true_one():
    near_row = np.array([[1.0, 0.0, -0.5]])  # candidate 0: d <= 0.5 (one opponent, one step)
    far_row = np.array([[1.0, 0.0, -0.2]])
    plans = {0: (_plan([0.3], 0.8), "a"), 1: (_plan([0.2], 0.6), "b")}
    calls: list[np.ndarray] = []

    def solve(rows: np.ndarray, solved: np.ndarray) -> tuple[QPResult, str]:
        calls.append(solved)
        return plans[0 if rows is near_row else 1]

    result, rows, extra = least_violation_plan([near_row, far_row], solve, None) or (None, None, None)
    assert extra == "b" and rows is far_row and result is not None and result.slack[0] == 0.2  # as solved
    weighted = least_violation_plan([near_row, far_row], solve, np.array([[0.5]]))
    assert weighted is not None and weighted[2] == "b"
    np.testing.assert_allclose(calls[-1], far_row * 0.5)  # solved scaled
    np.testing.assert_allclose(weighted[0].slack, [0.4])  # reported in metres: 0.6 - 0.2
    unsolved = QPResult(solved=False, status="infeasible", inputs=np.zeros((1, 2)), states=np.zeros((2, 4)))
    assert least_violation_plan([near_row], lambda rows, solved: (unsolved, None), None) is None


def test_between_two_cars_on_opposite_sides_the_plan_keeps_clear_of_the_nearer(episode_outcome):
    # circuit_train 2025750053 of traffic seed 89 (a collision of 0.18.0 on a seed first run in this
    # release's session): left of the first car of a train braking into a corner, the next two to be
    # passed on the right, the QP had no solution; the plan of least violation, one slack
    # per step pricing the largest violation whoever it was against, split it between the first car's
    # rows and the next cars' and moved into the first (collision at step 35). With the nearer car's
    # rows first the EV stays clear of it and passes at step 125.
    assert episode_outcome("circuit_train", 2025750053, nearest_rows_weight=0.25) == "overtaken"
    assert (
        episode_outcome("circuit_train", 2025750053, nearest_rows_weight=1.0, edge_heading=False)
        == "collision"
    )


@pytest.mark.parametrize("value", [0.0, -0.5, 1.5, "half"])
def test_the_weight_is_checked(value: object):
    env = get_family("circuit_train").make_env()
    with pytest.raises(ValueError, match="nearest_rows_weight"):
        agents.make("gp_smpc", env, nearest_rows_weight=value)
    env.close()
