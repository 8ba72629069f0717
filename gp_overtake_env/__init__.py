"""gp_overtake_env: the ``Overtake-v0`` Gymnasium environment.

Importing the package registers ``Overtake-v0``; ``gym.make("gp_overtake_env:Overtake-v0")``
works without the import. Rendering (:mod:`gp_overtake_env.rendering`) is the optional
``render`` extra (pygame, highway-env); everything else needs only numpy and Gymnasium.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from gp_overtake_env.config import OvertakeConfig, RewardWeights
from gp_overtake_env.env import OvertakeEnv
from gp_overtake_env.errors import ConfigError, OvertakeError, UnknownScenarioError
from gp_overtake_env.overlay import Overlay
from gp_overtake_env.scenarios import SCENARIOS

__all__ = [
    "ConfigError",
    "MAX_EPISODE_STEPS",
    "Overlay",
    "OvertakeConfig",
    "OvertakeEnv",
    "OvertakeError",
    "RewardWeights",
    "SCENARIOS",
    "UnknownScenarioError",
]
__version__ = "0.24.0"

MAX_EPISODE_STEPS = 150
"""Registered step limit: 150 steps of 0.2 s = 30 s."""

if "Overtake-v0" not in registry:
    register(
        id="Overtake-v0",
        entry_point="gp_overtake_env.env:OvertakeEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
