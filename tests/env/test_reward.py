"""The default reward is learnable: overtaking pays, tailgating a slow TV does not.

With the earlier weights (speed 0.1, overtake 50) PPO and SAC both learned to brake behind the
TV, follow it and run out the clock (experiments/rl_training.py, "Reward"): following was
nearly free and a pass attempt only paid if it collided less than a third of the time. These tests pin the
property that fixed it, on scripted drivers, so a reward change cannot silently bring it back.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401
from gp_overtake_env.config import RewardWeights


def _episode_return(agent_name: str, scenario: str, seed: int) -> tuple[float, dict]:
    env = gym.make("Overtake-v0", scenario=scenario)
    agent = agents.make(agent_name, env)
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
        total += reward
        if terminated or truncated:
            return total, info


def _crash_return(seed: int) -> tuple[float, dict]:
    """Drive flat out straight at the TV's lateral position: a collision."""
    env = gym.make("Overtake-v0", scenario="passive")
    obs, info = env.reset(seed=seed)
    total = 0.0
    while True:
        d, phi, y = obs[1], obs[2], obs[6]
        obs, reward, terminated, truncated, info = env.step(
            [10.0, float(np.clip(0.05 * (y - d) - 0.5 * phi, -0.2, 0.2))]
        )
        total += reward
        if terminated or truncated:
            return total, info


def test_defaults_are_the_learnable_weights():
    w = RewardWeights()
    assert (w.speed, w.overtake, w.collision) == (1.0, 100.0, 100.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_overtaking_beats_tailgating_even_at_even_odds_of_a_crash(seed):
    overtake, info = _episode_return("rule", "passive", seed)
    assert info["overtaken"]
    tailgate, info = _episode_return("idle", "passive", seed)
    assert not info["overtaken"] and not info["collision"], "idle follows to the end"
    crash, info = _crash_return(seed)
    assert info["collision"]
    assert overtake > tailgate
    # A pass attempt that ends in a crash half of the time still beats following.
    assert 0.5 * (overtake + crash) > tailgate, (overtake, crash, tailgate)
