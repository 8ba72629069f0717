"""gp_overtake_env: the ``Overtake-v0`` Gymnasium environment.

Importing the package registers ``Overtake-v0``; ``gym.make("gp_overtake_env:Overtake-v0")``
works without the import.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from gp_overtake_env.config import ConfigError, OvertakeConfig, RewardWeights
from gp_overtake_env.env import OvertakeEnv
from gp_overtake_env.scenarios import SCENARIOS

__all__ = ["ConfigError", "OvertakeConfig", "OvertakeEnv", "RewardWeights", "SCENARIOS", "MAX_EPISODE_STEPS"]
__version__ = "0.1.0"

MAX_EPISODE_STEPS = 150
"""Registered step limit: 150 steps of 0.2 s = 30 s."""

if "Overtake-v0" not in registry:
    register(
        id="Overtake-v0",
        entry_point="gp_overtake_env.env:OvertakeEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
