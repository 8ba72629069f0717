"""The training envs of the RL baselines: :class:`ScenarioMixture` and :func:`scenario_weights`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from gp_overtake_env.scenarios import get_scenario
from gp_overtake_env.wrappers import make_rl_env


class ScenarioMixture(gym.Env):
    """The RL view (:func:`make_rl_env`) of a mixture of scenario presets.

    At every ``reset`` the scenario is drawn from ``weights`` with this env's seeded ``np_random``
    and that scenario's env is reset with a seed drawn from the same generator, so an episode
    follows from the seed alone. ``info["scenario"]`` names it; ``info["is_success"]`` is
    ``info["overtaken"]`` (what SB3's loggers and ``EvalCallback`` count as a success).
    ``reset(options=...)`` is handed to the drawn env, which accepts only ``None`` or ``{}``.
    ``track_preview``, ``opponent_slots`` and ``max_episode_steps`` go to every member's
    :func:`make_rl_env` (``None``: the registered step limit); with ``opponent_slots`` the members
    may race different numbers of opponents (up to the slots).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        weights: Mapping[str, float],
        config: Mapping[str, Any] | None = None,
        track_preview: int = 0,
        max_episode_steps: int | None = None,
        opponent_slots: int = 0,
    ) -> None:
        if not weights:
            raise ValueError("a scenario mixture needs at least one scenario")
        for name, w in weights.items():
            get_scenario(name)  # UnknownScenarioError, naming the valid ones; parametrised ones too
            if not (math.isfinite(w) and w >= 0):
                raise ValueError(f"scenario weight must be >= 0, got {name}={w}")
        total = float(sum(weights.values()))
        if total <= 0:
            raise ValueError("scenario weights must not all be 0")
        self.names = list(weights)
        self.probs = np.array([weights[n] / total for n in self.names])
        self.envs = {
            n: make_rl_env(
                n, dict(config or {}), track_preview, opponent_slots, max_episode_steps=max_episode_steps
            )
            for n in self.names
        }  # gym.make: max_episode_steps=None keeps the registered limit
        first = self.envs[self.names[0]]
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self._active: gym.Env | None = None
        self._scenario = ""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        i = int(self.np_random.choice(len(self.names), p=self.probs)) if len(self.names) > 1 else 0
        self._scenario = self.names[i]
        self._active = self.envs[self._scenario]
        obs, info = self._active.reset(seed=int(self.np_random.integers(2**31 - 1)), options=options)
        info["scenario"] = self._scenario
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        if self._active is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self._active.step(action)
        info["scenario"] = self._scenario
        info["is_success"] = bool(info["overtaken"])
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def scenario_weights(scenario: str = "blocking", passive_fraction: float = 0.25) -> dict[str, float]:
    """The training mixture: ``scenario`` (one preset, or several comma-separated ones in equal shares)
    with a share ``passive_fraction`` of ``passive`` episodes."""
    if not 0.0 <= passive_fraction <= 1.0:
        raise ValueError(f"passive_fraction must be in [0, 1], got {passive_fraction}")
    names = [name.strip() for name in scenario.split(",")]
    if not all(names) or len(set(names)) != len(names):
        raise ValueError(f"scenario must name distinct presets, comma-separated, got {scenario!r}")
    if names == ["passive"] or passive_fraction == 0.0:
        return dict.fromkeys(names, 1.0 / len(names))
    if passive_fraction == 1.0:
        return {"passive": 1.0}
    if "passive" in names:
        raise ValueError("name 'passive' either in scenario or through passive_fraction, not both")
    return {**dict.fromkeys(names, (1.0 - passive_fraction) / len(names)), "passive": passive_fraction}
