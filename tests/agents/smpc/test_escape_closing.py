"""Keeping the way back behind a blocker that closes the EV's side (``escape_closing_speed``)."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc.constraint_tuning import CLOSING_SPEED, ConstraintTuning
from agents.smpc.escape_cap import closing_in
from experiments.benchmark.families import get_family


def test_an_opponent_closes_in_when_it_moves_toward_the_ev_sideways_fast_enough():
    ev = np.array([0.0, 1.0, 0.0, 50.0])  # left of the opponents below
    assert closing_in(ev, np.array([20.0, 45.0, -2.0, 0.3]), 0.25)  # moving left, toward the EV
    assert not closing_in(ev, np.array([20.0, 45.0, -2.0, 0.2]), 0.25)  # too slow
    assert not closing_in(ev, np.array([20.0, 45.0, -2.0, -0.6]), 0.25)  # moving away
    right = np.array([0.0, -3.0, 0.0, 50.0])  # now right of it: leftward motion is away
    assert not closing_in(right, np.array([20.0, 45.0, -2.0, 0.6]), 0.25)
    assert closing_in(right, np.array([20.0, 45.0, -2.0, -0.6]), 0.25)


def test_the_speed_is_validated_and_resolved_per_road():
    assert ConstraintTuning().escape_closing_speed is None  # the default: one opponent on a circuit
    with pytest.raises(ValueError, match="escape_closing_speed"):
        ConstraintTuning(escape_closing_speed=-0.1)
    default = ConstraintTuning(escape_closing_speed=None)
    assert default.closing_speed(circuit=True, opponents=1) == CLOSING_SPEED
    assert default.closing_speed(circuit=False, opponents=1) == 0.0  # the paper's road: bit for bit
    assert default.closing_speed(circuit=True, opponents=3) == 0.0  # traffic: not by default
    assert ConstraintTuning(escape_closing_speed=0.4).closing_speed(circuit=False, opponents=3) == 0.4
    env = get_family("circuit_melbourne").make_env()
    with pytest.raises(ValueError, match="escape_closing_speed"):
        agents.make("gp_smpc", env, escape_closing_speed="fast")


@pytest.mark.parametrize(
    ("family", "seed"),
    [
        # Never-run circuit seed 89 (0.20.0): 9 m behind a blocker that moves into the EV's side at
        # 0.5-1.5 m/s, the plan passes "just in time" and accelerates at +10 m/s² for 10 steps;
        # the way back is gone at step 43, the side at 45, and the plan of least violation crosses
        # behind the blocker's tail into it.
        ("circuit_silverstone", 2582895229),
        # Circuit seed 25: the same at 24 m, the blocker sliding in at 0.3-0.6 m/s (keep_escape's case).
        ("circuit_melbourne", 855001687),
    ],
)
def test_the_way_back_is_kept_behind_a_blocker_closing_the_side(family: str, seed: int, capped_episode):
    env = get_family(family).make_env()
    off = run_episode(env, agents.make("gp_smpc", env, escape_closing_speed=0.0), seed=seed)
    assert off.outcome == "collision"
    agent = agents.make("gp_smpc", env, escape_closing_speed=CLOSING_SPEED)
    outcome, held = capped_episode(env, agent, seed)
    assert outcome == "overtaken"
    assert held and all(a <= cap + 1e-6 for cap, a in held)
    assert any(a >= cap - 1e-3 for cap, a in held)  # the bound is what held it back
