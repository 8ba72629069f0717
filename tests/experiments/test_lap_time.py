"""The lap-time study (issue 11): the grip-limited reference and one solo lap."""

from __future__ import annotations

import math

import pytest

from experiments.lap_time import grip_lap_time, solo_lap, solo_lap_config
from gp_overtake_env.tracks import load


def test_grip_lap_time_is_the_profile_integral_and_below_the_top_speed_lap():
    track = load("procedural:1")
    t_grip = grip_lap_time("procedural:1")
    assert t_grip > track.length / 60.0  # corners cost time against a lap at top speed
    assert t_grip < track.length / 10.0


def test_the_solo_lap_parks_the_tv_out_of_reach():
    cfg = solo_lap_config("Norisring")
    assert cfg["tv_init"][0] > 100 * load("Norisring").length
    assert cfg["track_start"] == 0.0


@pytest.mark.slow
def test_mpc_laps_a_procedural_circuit_near_the_grip_limit():
    lap, outcome, _ = solo_lap("mpc", "procedural:1")
    assert outcome == "lap" and math.isfinite(lap)
    assert 1.0 <= lap / grip_lap_time("procedural:1") <= 1.06
