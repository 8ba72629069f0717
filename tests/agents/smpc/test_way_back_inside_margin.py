"""The way back from closer than its margin behind a car (``ConstraintTuning.way_back_inside_margin``,
:func:`agents.smpc.escape.time_behind`'s ``inside_margin``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.smpc.escape import time_behind
from agents.spec import ControllerSpec

SPEC = ControllerSpec()  # dt 0.2, a in [-15, 10], 5 m/s² per step, cars 5 x 2 m


def test_inside_the_margin_the_way_back_is_to_get_no_closer():
    pulling_away = np.full(11, 15.0)
    # 0.5 m between the bumpers, the car 2.5 m/s faster: no way back by the margin, one without it.
    assert time_behind(5.5, 12.5, 0.0, pulling_away, SPEC) == 0.0
    assert math.isinf(time_behind(5.5, 12.5, 0.0, pulling_away, SPEC, inside_margin=True))
    # Closing, however slowly, from inside the margin: gone within the first step.
    assert time_behind(5.5, 15.5, 0.0, pulling_away, SPEC, inside_margin=True) == pytest.approx(0.2)
    # Pulling away now but predicted to brake to a stop at 15 m/s² from step 2 on, the EV coming
    # off full throttle: the gap closes again within 1.4 s.
    stopping = np.maximum(15.0 - 15.0 * SPEC.dt * np.arange(-2, 9).clip(0), 0.0)
    assert time_behind(5.5, 12.5, 10.0, stopping, SPEC, inside_margin=True) == pytest.approx(1.4)
    # Overlapping bodies (in arc length) have no way back either way.
    assert time_behind(4.9, 12.5, 0.0, pulling_away, SPEC, inside_margin=True) == 0.0
    # Outside the margin nothing changes.
    for gap in (6.5, 12.0, 30.0):
        assert time_behind(gap, 20.0, 5.0, pulling_away, SPEC, inside_margin=True) == time_behind(
            gap, 20.0, 5.0, pulling_away, SPEC
        )


def test_behind_a_car_pulling_away_in_a_hairpin_the_ev_falls_in_behind_it(episode_outcome):
    # circuit_train 2551765289 of traffic seed 70: in a hairpin the EV's nose 1.5-2.4 m behind the
    # last car's tail in s, less than 1 m with the body's stretch on the inside, the car 2-3 m/s
    # faster and drifting toward the EV. Both sides missed room, and "no way back" (inside the
    # margin) ruled out falling in behind: the locked pass won, the EV accelerated from 12.5 to
    # 16.7 m/s into the car (collision at step 78). With the way back to get no closer it follows.
    assert episode_outcome("circuit_train", 2551765289, way_back_inside_margin=True) == "overtaken"
    assert (
        episode_outcome("circuit_train", 2551765289, way_back_inside_margin=False, edge_heading=False)
        == "collision"
    )
