"""A blocker that accelerates sideways for seconds (into a corner's inside) closes a side faster than
the predictors' lateral means say: the gap choice judges the sides against that trend too, and a
locked side that can no longer be passed yields to one that can."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc import opponent_model
from agents.smpc.gap_choice import OpponentGap, choose_sides, lateral_trend
from experiments.benchmark.families import get_family

NO_LIMITS = (np.full(10, -1e9), np.full(10, 1e9))


def test_the_trend_keeps_the_acceleration_until_the_lateral_speed_is_spent():
    t = 0.2 * np.arange(1, 11)
    np.testing.assert_allclose(lateral_trend(0.0, 0.5, 0.4, t, NO_LIMITS), 0.5 * t + 0.2 * t * t)
    # Braking its sideways motion (0.5 m/s at -0.5 m/s²): it stops after 1 s and holds, it does
    # not come back.
    braking = lateral_trend(1.0, 0.5, -0.5, t, NO_LIMITS)
    np.testing.assert_allclose(braking[4:], 1.25)
    assert np.all(np.diff(braking) >= 0.0)
    # Within the road: its centre stops at the limit.
    edge = (np.full(10, -3.0), np.full(10, 1.5))
    assert np.max(lateral_trend(1.0, 0.5, 0.4, t, edge)) == pytest.approx(1.5)


def _gap(left: float, right: float, *, held: str, locked: bool, x: float = 30.0) -> OpponentGap:
    return OpponentGap(
        x=x, vx=40.0, left_target=left, right_target=right, rear=5.0, front=8.0, room=(-4.0, 4.0),
        held=held, locked=locked,
    )  # fmt: skip


def test_a_locked_side_yields_only_to_a_side_that_misses_nothing():
    # Locked left, which the blocker closes (target beyond the room); the right is open and
    # there is the time to get there: switch.
    assert choose_sides([_gap(4.8, -2.0, held="left", locked=True)], 0.0, 0.0, 50.0, 5.0) == ("right",)
    # Both sides miss room: the lock holds (no swerve between two closed doors).
    assert choose_sides([_gap(4.8, -4.5, held="left", locked=True)], 0.0, 0.0, 50.0, 5.0) == ("left",)
    # The right is open but too far to reach before alongside: the lock holds.
    late = _gap(4.8, -3.5, held="left", locked=True, x=8.0)
    assert choose_sides([late], 0.0, 2.0, 50.0, 5.0) == ("left",)


def test_the_option_resolves_per_race_and_is_validated():
    straight = gym.make("Overtake-v0", scenario="blocking")
    circuit = get_family("circuit_norisring").make_env()
    assert agents.make("gp_smpc", straight).opponent_models[0].uses_lateral_trend is False
    assert agents.make("gp_smpc", circuit).opponent_models[0].uses_lateral_trend is True
    assert agents.make("mpc", circuit, lateral_trend=False).opponent_models[0].uses_lateral_trend is False
    with pytest.raises(ValueError, match="lateral_trend"):
        agents.make("gp_smpc", circuit, lateral_trend=1)


def _outcome(family: str, seed: int, **options: object) -> tuple[str, list[str]]:
    env = get_family(family).make_env()
    episode = run_episode(env, agents.make("gp_smpc", env, **options), seed=seed, keep_diagnostics=True)
    return episode.outcome, [d.case + (d.side or "")[:1] for d in episode.diagnostics]


def test_a_blocker_drifting_into_the_pass_side_is_passed_on_the_other():
    # The seeded circuit, a blocker 34 m ahead drifting left at a growing 0.1 -> 1.4 m/s into the
    # corner while the EV closes at 15 m/s on its left: without the trend the mean said the left
    # stayed open until the EV was locked there, braking beside the blocker at the road edge.
    # (Since 0.12.7 the recovery's dropping back behind it saves the EV without the trend too.)
    outcome, _ = _outcome("circuit", 4125734476)
    assert outcome == "overtaken"
    assert _outcome("circuit", 4125734476, lateral_trend=False)[0] == "overtaken"
    assert _outcome("circuit", 4125734476, lateral_trend=False, drop_back=False)[0] == "collision"


def test_a_locked_side_that_closes_is_given_up():
    # A procedural circuit: the blocker starts on the right and drifts left, into the side the EV
    # chose and was locked on 34 m behind it (the rectangle's rear extent at 15 m/s closing). The
    # lock held while the left closed and the right opened: a collision at step 28 before. (With
    # the trend the EV does not take the left at all; without it the lock must yield. Since 0.14.0
    # the EV first falls in behind for four steps, by the way back, option follow_way_back.)
    outcome, cases = _outcome("circuit_proc1", 3961720253, lateral_trend=False)
    assert outcome == "overtaken"
    assert cases[1:12] == ["Bl"] * 11 and cases[17:20] == ["Cr"] * 3


def test_the_side_must_hold_until_the_ev_is_past(monkeypatch):
    # Silverstone, circuit seed 70's 2370481473: the EV closes at 10-17 m/s from 45 m on a blocker
    # braking for a corner and drifting right at a growing 0.1 -> 1.5 m/s, into the side the EV
    # takes. Over the QP's 2 s the right stays open; the pass takes longer (both brake). Judged over
    # the horizon only, the EV is committed there before the blocker closes it: a plan of least
    # violation beside it, squeezed to the road edge (d = -6.1), collision at step 30. Judged until it
    # is past, it falls in behind and passes on the left. (The witness until 0.15.0 was Spa 667204198
    # of seed 0; with 0.16.0's corner speeds capping the learned acceleration it passes both ways.
    # Since 0.17.0 the recovery's dropping back behind the blocker's body saves it over the horizon
    # too: the collision is that of the drop-back of 0.16.0.)
    outcome, cases = _outcome("circuit_silverstone", 2370481473)
    assert outcome == "overtaken" and "Bl" in cases
    monkeypatch.setattr(opponent_model, "PAST_HORIZONS", 1)
    assert _outcome("circuit_silverstone", 2370481473)[0] == "overtaken"
    assert _outcome("circuit_silverstone", 2370481473, drop_back_spread=False)[0] == "collision"


def test_into_a_slow_corner_the_gain_on_the_opponent_stalls():
    # Norisring's hairpin (radius ~10 m at s ~ 1650): from 150 m before it at 50 m/s against a
    # blocker at 41 m/s 50 m ahead, both profiles brake to the corner's speed, so the EV's gain
    # stalls at ~35 m after 3.4 s (then shrinks: the EV brakes later and harder), where today's
    # 9 m/s closing speed says 54 m in the 6 s.
    env = gym.make("Overtake-v0", scenario="circuit", config={"track": "Norisring"})
    agent = agents.make("gp_smpc", env)
    gain = agent.road.progress_on_profiles((1500.0, 50.0), (1550.0, 41.0), 30, 0.2)
    per_step = np.diff(gain)
    assert np.all(per_step[:10] > 1.5) and np.all(per_step[15:26] < 0.5)
    assert 30.0 < gain.max() < 0.7 * 9.0 * 6.0
    straight = gym.make("Overtake-v0")
    assert (
        not agents.make("gp_smpc", straight)
        .road.progress_on_profiles((0.0, 50.0), (30.0, 40.0), 5, 0.2)
        .any()
    )
    env.close()
    straight.close()


def test_a_pass_into_a_slow_corner_is_judged_until_the_ev_is_past_on_the_profiles(monkeypatch):
    # Shanghai, circuit seed 70's 2376844634: the EV closes at 16 m/s on a blocker that brakes from
    # 29 to 8 m/s for the hairpin and takes its inside line. At today's closing speed the pass looked
    # done within the horizon and the inside (right) open; both cars then slowed to the hairpin's
    # speed with the EV beside the blocker on the inside, where the blocker turned into it
    # (collision at step 43). On the profiles the EV stays behind into the hairpin and passes at
    # step 19 after it. (The witness until 0.15.0 was Norisring 4143422355 of seed 3, where the
    # closing-speed rule now times out instead. Since 0.17.0 the closing-speed rule times out here
    # too, the recovery dropping back behind the blocker's body: the collision is with 0.16.0's.)
    assert _outcome("circuit_shanghai", 2376844634)[0] == "overtaken"
    until_past = opponent_model.OpponentModel._until_past
    monkeypatch.setattr(  # today's closing speed instead of the profiles (0.10.0)
        opponent_model.OpponentModel,
        "_until_past",
        lambda self, mean, rect, to_pass, closing, ev=None: until_past(self, mean, rect, to_pass, closing),
    )
    assert _outcome("circuit_shanghai", 2376844634)[0] == "timeout"
    assert (
        _outcome("circuit_shanghai", 2376844634, drop_back_spread=False, edge_heading=False)[0] == "collision"
    )
