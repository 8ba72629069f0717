"""Against several opponents on the straight road: a plan its own rollout breaks is re-solved along it.

The straight road's QP is the paper's: the EV model linearised once, at the current state and
``u = 0`` (:func:`~agents.smpc.prediction_model.linearize_discretize`), the same model at every
step of the horizon. Behind one opponent the plans are smooth and that model is close. In traffic
they slalom between cars, the heading swinging by a quarter of a radian within the horizon at
60 m/s, and the model drifts by metres: over 20 GP-SMPC ``train`` episodes (three opponents,
benchmark seed 101, 0.22.0) the plan's lateral offset and the one the car's own model gives for
the same inputs (:func:`~agents.smpc.fallback.rollout_ev`) differed by 1.5 m at p95 of the steps
and 4.3 m at p99 (largest over the horizon), and at 14 % of the steps with active collision rows
the rollout broke a row by more than 5 cm that the plan met (``mpc``, seed 66: 13 %). In ``train``
2572234930 a plan passing on the left met its row 0.4 s ahead with nothing to spare, its rollout
missed it by 0.23 m, the next step's problem was infeasible with the heading already committed, and
the EV hit the blocker.

:func:`rollout_excess` measures that (on :func:`~agents.smpc.fallback.rollout_ev`'s rollout);
:func:`model_along` is the model linearised at each stage of the rollout (its states and the plan's
inputs: one SQP step), which
:meth:`~agents.smpc.qp.OvertakeQP.solve` takes as ``along``. The agent re-solves once, when the
excess passes :data:`ROW_TOLERANCE` (``QPTuning.relinearize_rollout``).
"""

from __future__ import annotations

import numpy as np

from agents.smpc.prediction_model import StageModel, linearize_along
from agents.spec import ControllerSpec

ROW_TOLERANCE = 0.05
"""[m] A rollout that breaks a collision row by more than this beyond the plan re-solves the plan."""


def rollout_excess(rows: np.ndarray, plan_states: np.ndarray, rolled: np.ndarray) -> float:
    """How much further than the plan the rollout breaks the collision rows [m] (``-inf`` if none is active).

    ``rows (K N, 3)`` (normalised: ``q_y d + q_x s + q_t`` is a distance, ``> 0`` broken), the plan's
    states ``plan_states (N + 1, 4)`` (``xi_0`` first) and the rollout of its inputs ``rolled (N, 4)``;
    per active row, its value along the rollout less the plan's own violation (``>= 0``).
    """
    n = len(rolled)
    active = np.any(rows != 0.0, axis=1)
    if not np.any(active):
        return -np.inf
    count = len(rows) // n
    planned, actual = np.tile(plan_states[1:], (count, 1)), np.tile(rolled, (count, 1))

    def value(states: np.ndarray) -> np.ndarray:
        return rows[:, 0] * states[:, 1] + rows[:, 1] * states[:, 0] + rows[:, 2]

    excess = value(actual) - np.maximum(value(planned), 0.0)
    return float(np.max(excess[active]))


def model_along(ev: np.ndarray, rolled: np.ndarray, inputs: np.ndarray, spec: ControllerSpec) -> StageModel:
    """The straight road's model (``κ = 0``) linearised at each stage of the rollout ``rolled (N, 4)``
    of ``inputs (N, 2)`` from ``ev`` (:func:`~agents.smpc.fallback.rollout_ev`): stage ``k`` at state
    ``k`` of the rollout (``ev`` for ``k = 0``) and input ``k``."""
    states = np.vstack([np.asarray(ev, dtype=float)[None], rolled[:-1]])
    flat = np.zeros(len(inputs))
    a_d, b_d, c_d = linearize_along(states, inputs, spec.dt, spec.l_f, spec.l_r, flat, flat)
    return StageModel(a_d=a_d, b_d=b_d, c_d=c_d)
