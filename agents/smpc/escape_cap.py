"""The control step's bound on the plan's first acceleration: the way back behind the opponents
(:mod:`agents.smpc.escape`) that the options ask it for.

* ``keep_escape``: behind every opponent, each at its estimated speed;
* ``escape_while_learning``: the same, behind an opponent whose GP is still learning;
* ``escape_braking``: behind every opponent that brakes, against its
  assumed braking speeds (:meth:`~agents.smpc.opponent_model.OpponentModel.braking_speeds`);
* ``escape_closing_speed``: behind an opponent moving sideways toward the EV at least that fast.

The first that applies decides; with none, no bound (``inf``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from agents.smpc.constraint_tuning import ConstraintTuning
from agents.smpc.escape import escape_accel_cap, needs_way_back
from agents.smpc.opponent_model import OpponentModel
from agents.spec import ControllerSpec


def first_accel_cap(
    ev: np.ndarray,
    a_prev: float,
    models: Sequence[OpponentModel],
    estimates: Sequence[np.ndarray],
    tracked: Sequence[tuple[np.ndarray, Any, np.ndarray]],
    spec: ControllerSpec,
    tuning: ConstraintTuning,
    circuit: bool,
) -> float:
    """[m/s²] The bound on the first acceleration (module doc); ``a_prev`` the last applied one,
    ``tracked`` per opponent ``(estimate, prediction, variance)`` as the constraints use them;
    ``circuit``: the road is a circuit (where ``escape_closing_speed`` ``None`` applies, against one
    opponent)."""
    learning = tuning.escape_while_learning
    closing = tuning.closing_speed(circuit, len(models))
    opponents: list[tuple[np.ndarray, float]] = []
    speeds: list[np.ndarray] | None = None
    if tuning.keep_escape or learning:
        opponents = [
            (estimate, m.lateral_acceleration())
            for m, estimate in zip(models, estimates, strict=True)
            if tuning.keep_escape or 0 <= m.gp_points() < learning
        ]
    elif tuning.escape_braking:
        speeds = []
        for m, estimate, (_, prediction, _) in zip(models, estimates, tracked, strict=True):
            lateral = m.lateral_acceleration()
            if not needs_way_back(ev, estimate, lateral, spec, tuning.far_gap, tuning.escape_lateral_accel):
                continue  # the bound passes over it: no speeds to spell out (~0.1 ms each)
            assumed = m.braking_speeds(estimate, prediction)
            if assumed is not None:
                opponents.append((estimate, lateral))
                speeds.append(assumed)
    elif closing > 0.0:
        opponents = [
            (estimate, m.lateral_acceleration())
            for m, estimate in zip(models, estimates, strict=True)
            if closing_in(ev, estimate, closing)
        ]
    else:
        return math.inf
    cap = escape_accel_cap(ev, a_prev, opponents, spec, tuning.far_gap, tuning.escape_lateral_accel, speeds)
    return math.inf if cap is None else cap


def closing_in(ev: np.ndarray, estimate: np.ndarray, speed: float) -> bool:
    """Does the opponent ``estimate = [x, vx, y, vy]`` move sideways toward the EV ``ev = [s, d, phi, v]``
    at ``speed`` [m/s] or more (a blocker closing the side the EV would pass on)?"""
    toward = 1.0 if float(ev[1]) > float(estimate[2]) else -1.0
    return toward * float(estimate[3]) >= speed
