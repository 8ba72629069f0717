"""The time before the EV is alongside an opponent it can no longer fall in behind is bounded by its
hardest braking (``ConstraintTuning.alongside_by_braking``, :func:`agents.smpc.escape.time_behind`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.smpc.escape import has_way_back, time_behind
from agents.smpc.gap_choice import OpponentGap, choose_sides
from agents.spec import ControllerSpec

SPEC = ControllerSpec()  # dt 0.2, a in [-15, 10], 5 m/s² per step, cars 5 x 2 m


def test_the_time_behind_is_where_the_hardest_braking_reaches_the_margin():
    steady = np.full(11, 20.0)
    # 30 m/s behind a car at 20, from a standstill acceleration: step 0 brakes at -5 and closes
    # 10 * 0.2 - 0.5 * 5 * 0.04 = 1.9 m, so from 2.5 m between the bumpers the 1 m margin goes at 0.2 s.
    assert time_behind(7.5, 30.0, 0.0, steady, SPEC) == pytest.approx(0.2)
    assert not has_way_back(7.5, 30.0, 0.0, steady, SPEC)
    assert time_behind(5.5, 30.0, 0.0, steady, SPEC) == 0.0  # already within the margin
    assert math.isinf(time_behind(60.0, 30.0, 0.0, steady, SPEC))  # braking stops the closing
    assert has_way_back(60.0, 30.0, 0.0, steady, SPEC)
    # A car braking ahead takes the time away: from full throttle 2 m/s faster, 5 m between the
    # bumpers are safe behind a steady car, not behind one braking at 5 m/s² (alongside in 1.2 s).
    braking = 20.0 - 5.0 * np.arange(11) * SPEC.dt
    assert math.isinf(time_behind(10.0, 22.0, 10.0, steady, SPEC))
    assert time_behind(10.0, 22.0, 10.0, braking, SPEC) == pytest.approx(1.2)


def _gap(time_behind_s: float) -> OpponentGap:
    # The EV at the left edge (d = 4) with its nose 2.6 m behind a car on the right (y = -3) at a
    # walking closing speed: 5.2 s at that speed, ample for the 8.5 m across behind it at 5 m/s;
    # the left needs 0.5 m more room than the road leaves.
    return OpponentGap(
        x=7.6, vx=24.9, left_target=4.0, right_target=-4.5, rear=5.0, front=8.2, room=(-5.0, 3.5),
        held="left", locked=False, time_behind=time_behind_s,
    )  # fmt: skip


def test_a_crossing_behind_a_car_is_only_chosen_while_the_ev_can_stay_behind_it():
    assert choose_sides([_gap(math.inf)], 0.0, 4.0, 25.4, 5.0) == ("right",)  # 0.17.0: across
    # Braking at its hardest the EV is alongside within 0.6 s: 3 m of the 8.5 across, the crossing
    # misses 5.5 m of lateral time, more than the left's room.
    assert choose_sides([_gap(0.6)], 0.0, 4.0, 25.4, 5.0) == ("left",)


def test_beside_a_braking_car_the_ev_keeps_its_side_instead_of_crossing_behind_it(episode_outcome):
    # circuit_train 1145092136 of traffic seed 73: from the left edge, its nose 2.6 m behind the
    # first car's tail at 0.5 m/s closing, that car braking and drifting left at 1 m/s. Every side
    # combination misses room (the drift's trend reaches the road limit); at the constant closing
    # speed crossing behind the car "missed no time" and won, the recovery steered across at up to
    # 13 m/s sideways while braking, into the car (collision at step 49). Bounded by the braking,
    # the crossing misses time too, the EV keeps the left and passes later.
    assert episode_outcome("circuit_train", 1145092136, alongside_by_braking=True) == "overtaken"
    assert (
        episode_outcome("circuit_train", 1145092136, alongside_by_braking=False, edge_heading=False)
        == "collision"
    )
