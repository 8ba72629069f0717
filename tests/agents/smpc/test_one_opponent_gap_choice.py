"""The gap choice against one opponent on a circuit (option ``gap_choice``): a blocker that defends
the inside into a corner is passed on the side it leaves, not squeezed against the road edge."""

from __future__ import annotations

import gymnasium as gym
import pytest

import agents
from agents.episode import run_episode
from experiments.benchmark.families import get_family

# Norisring, a blocker 67 m ahead braking for the hairpin and drifting right (into the side the
# EV is on): the generator's own rule holds the right and the EV ends up braking beside it at the
# road edge (a collision at step 23 before 0.9.0).
FAMILY, SEED = "circuit_norisring", 3812880013


def _pass_sides(options: dict[str, object]) -> tuple[str, list[str]]:
    env = get_family(FAMILY).make_env()
    agent = agents.make("gp_smpc", env, **options)
    episode = run_episode(env, agent, seed=SEED, keep_diagnostics=True)
    return episode.outcome, [d.case + (d.side or "")[:1] for d in episode.diagnostics[:12]]


def test_on_a_circuit_the_side_the_blocker_leaves_is_chosen():
    outcome, cases = _pass_sides({})
    assert outcome == "overtaken"
    assert cases[8:12] == ["Bl"] * 4  # left of it: the side it is leaving

    _, without = _pass_sides({"gap_choice": False})
    assert without[8:12] == ["Cr"] * 4  # the generator's rule: the side the EV is on


def test_the_option_resolves_per_race_and_is_validated():
    straight = gym.make("Overtake-v0", scenario="blocking")
    circuit = get_family(FAMILY).make_env()
    assert agents.make("gp_smpc", straight)._uses_gap_choice is False  # the paper's agent
    assert agents.make("gp_smpc", circuit)._uses_gap_choice is True
    assert agents.make("mpc", circuit, gap_choice=False)._uses_gap_choice is False
    assert agents.make("mpc", straight, gap_choice=True)._uses_gap_choice is True
    with pytest.raises(ValueError, match="gap_choice"):
        agents.make("gp_smpc", circuit, gap_choice="yes")
