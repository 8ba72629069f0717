"""The rule-based baselines on circuits (issue 11), and bit-identity on the straight road."""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.road import agent_road

CIRCUIT_STEPS = 300
RULE_SEEDS = (0, 4, 5, 12, 13, 16, 18, 19)
"""Several circuits (Spielberg, Silverstone, Sepang, São Paulo, Suzuka, Oschersleben, Sakhir)."""
IDLE_SEEDS = (0, 1, 9, 14)

# sha256 (first 16 hex digits) of the float64 actions of seeds 0, 1, 2 in a row, computed with
# agents/rule.py as it was before the circuit support: the straight road must stay bit for bit.
STRAIGHT_DIGESTS = {
    ("rule", "paper"): "426dd384c4751e07",
    ("rule", "random"): "636ab5f6e0925b8f",
    ("rule", "passive"): "2b8993b069cf309e",
    ("rule", "multi_blocker"): "aa000cfa042649f4",
    ("rule", "weaver"): "e8f17416195d65e2",
    ("rule", "noisy"): "d04ac7603238624f",
    ("idle", "paper"): "35106914909f5853",
    ("idle", "random"): "58d4700c082b5c8e",
    ("idle", "noisy"): "197bc8c492b39809",
}


def _circuit(name: str, **options):
    env = gym.make("Overtake-v0", scenario="circuit", max_episode_steps=CIRCUIT_STEPS)
    return env, agents.make(name, env, **options)


def _check_clean(env, agent, episode, seed: int, collision_allowed: bool = False) -> None:
    """On the road at every step, steering within the grip limit, and (unless allowed) no collision.

    ``rule`` is a baseline: a blocker that closes the inside onto it alongside can hit it (the
    benchmark counts that); leaving the road or steering past the grip is a bug in it."""
    allowed = ("overtaken", "timeout", "collision") if collision_allowed else ("overtaken", "timeout")
    assert episode.outcome in allowed, f"seed {seed}: {episode.outcome}"
    road = agent_road(agent.spec)
    assert road.circuit
    ev = episode.ev_states
    lo, hi = road.limits_along(ev[:, 0])
    assert np.all((ev[:, 1] >= lo) & (ev[:, 1] <= hi)), f"seed {seed}: left the road"
    grip = np.array([road.grip_steering(v) for v in ev[:-1, 3]])
    assert np.all(np.abs(episode.actions[:, 1]) <= grip + 1e-12), f"seed {seed}: steering beyond grip"


@pytest.mark.parametrize(("name", "scenario"), sorted(STRAIGHT_DIGESTS))
def test_straight_road_actions_are_bit_identical_to_before(name, scenario):
    env = gym.make("Overtake-v0", scenario=scenario)
    agent = agents.make(name, env)
    digest = hashlib.sha256()
    for seed in range(3):
        episode = agents.run_episode(env, agent, seed=seed)
        digest.update(np.ascontiguousarray(episode.actions, dtype="<f8").tobytes())
    assert digest.hexdigest()[:16] == STRAIGHT_DIGESTS[(name, scenario)]


def test_straight_road_uses_no_circuit_road():
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("rule", env)
    agent.reset(0)
    assert agent._road is None


def test_rule_overtakes_on_the_road_on_fixed_circuit_seeds():
    env, agent = _circuit("rule")
    outcomes = []
    for seed in RULE_SEEDS:
        episode = agents.run_episode(env, agent, seed=seed)
        _check_clean(env, agent, episode, seed, collision_allowed=True)
        outcomes.append(episode.outcome)
    assert outcomes.count("overtaken") >= len(RULE_SEEDS) - 2, outcomes


def test_rule_on_a_named_narrow_circuit():
    env = gym.make(
        "Overtake-v0", scenario="circuit", config={"track": "Monza"}, max_episode_steps=CIRCUIT_STEPS
    )
    agent = agents.make("rule", env)
    for seed in (0, 1):
        episode = agents.run_episode(env, agent, seed=seed)
        assert agent.spec.track == "Monza"
        _check_clean(env, agent, episode, seed)


def test_idle_follows_on_circuits_without_leaving_the_road():
    env, agent = _circuit("idle")
    for seed in IDLE_SEEDS:
        episode = agents.run_episode(env, agent, seed=seed)
        _check_clean(env, agent, episode, seed)
        assert episode.outcome == "timeout", f"seed {seed}: idle must follow, got {episode.outcome}"
        assert np.all(episode.ev_states[:, 0] < episode.tv_states[:, 0]), f"seed {seed}: passed"


@pytest.mark.parametrize("option", [{"speed_samples": 0}, {"speed_gain": 0.0}, {"inside_scale": 1.5}])
def test_circuit_options_are_validated(option):
    env = gym.make("Overtake-v0", scenario="circuit")
    with pytest.raises(agents.AgentOptionError):
        agents.make("rule", env, **option)


@pytest.mark.soak
@pytest.mark.parametrize("name", ["rule", "idle"])
def test_soak_circuit_sweep_never_leaves_the_road(name):
    env, agent = _circuit(name)
    outcomes = []
    for seed in range(100):
        episode = agents.run_episode(env, agent, seed=seed)
        road = agent_road(agent.spec)
        assert road.track is not None
        _check_clean(env, agent, episode, seed, collision_allowed=name == "rule")
        outcomes.append(episode.outcome)
    if name == "idle":
        assert set(outcomes) == {"timeout"}
    else:
        assert outcomes.count("overtaken") >= 0.8 * len(outcomes), outcomes
