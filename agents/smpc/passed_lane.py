"""Not cutting into the lane of a car the EV has passed (option ``passed_lane``, :class:`~agents.smpc.constraint_tuning.ConstraintTuning`).

Once the EV is past an opponent, the paper's cases give that opponent no row (case A): the plan
may brake and swerve anywhere in front of it. In traffic the opponents keep their order with the
responsibility-sensitive-safety distance, and the EV counts as a car ahead for an opponent behind
it *in its lane* (:mod:`gp_overtake_env.traffic`: centres within ``veh_width + LANE_MARGIN``) — a
rule that protects the EV only when it is in that lane with the room the car behind needs to brake
for it. A plan that brakes hard for the car ahead and then moves over into the lane of the faster
car it has just passed takes that room away (``circuit_train`` 3523458637 of traffic seed 69: 7 m
ahead of the passed car, 14 m/s slower, across its lane to pass the next car on the other side;
2889529378 of seed 60: braking hard for a corner while crossing the passed car's lane).

So for an opponent behind the EV (its centre behind the EV's) and the EV beside its lane now, at
every step ``k`` where the EV's expected progress does not leave the car behind the distance its
own order keeping asks for (a car length plus ``SPACING_MARGIN``, ``HEADWAY`` at its speed, and the
difference of the two braking distances at the EV's full braking, assumed for both), the EV stays
out of its lane on the side it is on: ``|d_k - y_k| >= veh_width + LANE_MARGIN + margin``, as one
levelled row. Where the EV is in that lane already the rows cannot take it out (none are made:
the car behind brakes for it there, by the env's rule).
"""

from __future__ import annotations

import numpy as np

from agents.spec import ControllerSpec
from gp_overtake_env.traffic import LANE_MARGIN, SPACING_MARGIN, spacing_margin


def room_needed(car_speed: np.ndarray, ev_speed: np.ndarray, spec: ControllerSpec) -> np.ndarray:
    """The gap [m] between centres, EV ahead, that an opponent's order keeping needs behind the EV:
    where the env's :func:`~gp_overtake_env.traffic.spacing_margin` is 0 along the road (``veh_length +
    SPACING_MARGIN + HEADWAY v_f + max(0, (v_f² - v_ev²) / (2 b))``), ``b`` the EV's full braking
    (assumed for the opponent too)."""
    brake, gap_min = -float(spec.ev_u_min[0]), spec.veh_length + SPACING_MARGIN
    return np.array(
        [
            -spacing_margin((0.0, v_f, 0.0, 0.0), (0.0, v_ev, 0.0, 0.0), brake, brake, gap_min, factor=1.0)
            for v_f, v_ev in zip(np.asarray(car_speed).tolist(), np.asarray(ev_speed).tolist(), strict=True)
        ]
    )


def passed_lane_rows(
    ev_expected: np.ndarray, tv_mean: np.ndarray, spec: ControllerSpec, margin: float
) -> np.ndarray | None:
    """Rows ``(N, 3)`` keeping the EV out of the lane of the opponent behind it (module doc), or
    ``None`` where none apply: the opponent not behind the EV, the EV in its lane already, or the EV
    far enough ahead at every step. ``ev_expected``, ``tv_mean``: ``(N + 1, 4)`` from step 0."""
    s0, d0 = float(ev_expected[0, 0]), float(ev_expected[0, 1])
    x0, y0 = float(tv_mean[0, 0]), float(tv_mean[0, 2])
    half = spec.veh_width + LANE_MARGIN + margin
    if x0 >= s0 or abs(d0 - y0) < half:
        return None
    close = ev_expected[1:, 0] - tv_mean[1:, 0] < room_needed(tv_mean[1:, 1], ev_expected[1:, 3], spec)
    if not np.any(close):
        return None
    sign = 1.0 if d0 > y0 else -1.0  # +1: stay left of its lane, d_k >= y_k + half
    rows = np.zeros((len(close), 3))
    rows[close, 0] = -sign
    rows[close, 2] = sign * tv_mean[1:, 2][close] + half
    return rows
