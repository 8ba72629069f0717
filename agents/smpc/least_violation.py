"""The plan of least violation against several opponents: the nearest one's rows first.

When no plan meets every collision row (the recovery's ``least_violation``,
:meth:`~agents.smpc.recovery.PlanRecovery._recover`), the QP softens the rows with one slack per
step, shared by every opponent's row at that step: it prices the *largest* violation at the step,
whichever car it is against. A metre inside the safety rectangle of the car the EV is beside is
contact; a metre inside that of a car 15–20 m further up the road is margin (its rear extent grows
with the closing speed, its spread with the prediction's uncertainty) that the next steps can still
make up. With the pass sides of two cars on opposite sides (right of the one the EV is beside, left
of the next) the equal price put the plan between the two, into the nearer car (``circuit_train``
2174529863, 80403306 and 2025750053 of 0.18.0).

So (option ``QPTuning.nearest_rows_weight`` < 1) the rows of every opponent but the nearest are
scaled by that weight in the solve: a metre of their violation costs that share of a metre of the
nearest car's. The slack reported for the plan is then recomputed from the rows as they are
(:func:`largest_violation`), so that planned violations are counted in metres, as everywhere.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from agents.smpc.fallback import row_values
from agents.smpc.qp_settings import QPResult


def row_weights(opponent_x: Sequence[float], s: float, horizon: int, weight: float) -> np.ndarray | None:
    """``(K N, 1)`` the factor of each opponent's ``N`` rows: 1 for the opponent whose predicted
    centre is nearest the EV's ``s`` (longitudinally), ``weight`` for the others; ``None`` when there
    is nothing to weigh (one opponent, or ``weight`` 1)."""
    if len(opponent_x) < 2 or weight >= 1.0:
        return None
    nearest = int(np.argmin([abs(float(x) - s) for x in opponent_x]))
    factors = np.full(len(opponent_x), weight)
    factors[nearest] = 1.0
    return np.repeat(factors, horizon)[:, None]


def largest_violation(rows: np.ndarray, states: np.ndarray) -> np.ndarray:
    """``(N,)`` the largest violation [m] of the active rows ``(K N, 3)`` at each step by the plan's
    states ``(N + 1, 4)`` (``[s, d, phi, v]`` from step 0), 0 where all hold: the slack the plan
    needs with the rows as they are."""
    n = states.shape[0] - 1
    count = rows.shape[0] // n
    value, active = row_values(rows, np.tile(states[1:], (count, 1)))  # each opponent's block: steps 1..N
    return np.maximum(np.where(active, value, 0.0).reshape(count, n).max(axis=0), 0.0)


def least_violation_plan(
    candidates: Sequence[np.ndarray],
    solve: Callable[[np.ndarray, np.ndarray], tuple[QPResult, Any]],
    weights: np.ndarray | None,
) -> tuple[QPResult, np.ndarray, Any] | None:
    """The plan of least total slack over the candidate rows ``(K N, 3)``, ``(result, rows, extra)``,
    or ``None`` if none solves. ``solve(rows, solved_rows) -> (result, extra)`` solves softly, where
    ``solved_rows`` are the rows scaled by ``weights`` (:func:`row_weights`; ``None``: as they are);
    the candidates are compared by the slack of that solve, and the result's ``slack`` is that of
    the rows as they are (:func:`largest_violation`)."""
    best: tuple[QPResult, np.ndarray, Any, float] | None = None
    for rows in candidates:
        result, extra = solve(rows, rows if weights is None else rows * weights)
        if not result.solved:
            continue
        score = float(result.slack.sum())
        if weights is not None:
            result = dataclasses.replace(result, slack=largest_violation(rows, result.states))
        if best is None or score < best[3]:
            best = (result, rows, extra, score)
    return None if best is None else best[:3]
