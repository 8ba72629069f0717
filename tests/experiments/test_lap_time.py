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


@pytest.mark.parametrize("track", ["BrandsHatch", "Monza"])
def test_the_rule_keeps_its_target_on_the_road_that_narrows_ahead(track):
    # With the TV far ahead the rule holds its passing line beside it; until 0.12.6 that line was
    # clipped to the road at the EV and at the TV only, and the road narrowing on the way sent the
    # car off it (Brands Hatch at 568 m, Monza at 942 m).
    lap, outcome, _ = solo_lap("rule", track)
    assert outcome == "lap", outcome
    assert 1.0 <= lap / grip_lap_time(track) <= 1.12


def test_the_table_covers_every_shipped_circuit():
    from experiments.lap_time import default_tracks
    from gp_overtake_env.tracks import available

    names = default_tracks()
    assert set(available()) - {"straight"} <= set(names) and "straight" not in names
    assert any(name.startswith("procedural:") for name in names)
