"""One interface for every controller of ``Overtake-v0``, and the registry behind ``agents.make``.

    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, beta=0.95)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)                 # after env.reset: the agent reads the episode's config
    while True:
        action = agent.act(obs, info)   # physical [a, delta]
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    agent.diagnostics                   # the last step's internals (agent-specific dataclass)

``agent.predict(obs, state, episode_start, deterministic)`` follows stable-baselines3's
``BasePolicy.predict`` so ``stable_baselines3.common.evaluation.evaluate_policy`` can drive any
agent (one env at a time for stateful agents). Options are a frozen dataclass per agent;
unknown options raise ``ValueError`` naming the valid ones.
"""

from __future__ import annotations

import dataclasses
import importlib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from gp_overtake_env.config import OvertakeConfig

# name -> "module:Class"; imported on first use so that e.g. SB3 is only needed for "ppo".
AGENTS: dict[str, str] = {}


def register(name: str, target: str) -> None:
    """Register an agent class under ``name`` (``target`` = ``"package.module:Class"``)."""
    AGENTS[name] = target


def agent_class(name: str) -> type[Agent]:
    try:
        target = AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; registered agents are: {', '.join(AGENTS)}") from None
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)


def make(name: str, env: gym.Env, **options: Any) -> Agent:
    """Build the agent ``name`` for ``env`` with validated ``options``."""
    return agent_class(name)(env, **options)


def build_options(options_cls: type, options: Mapping[str, Any]) -> Any:
    """``options_cls(**options)``, rejecting unknown names with the list of valid ones."""
    valid = [f.name for f in dataclasses.fields(options_cls)]
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for {options_cls.__name__}; valid options are: {', '.join(valid)}"
        )
    return options_cls(**options)


@dataclasses.dataclass(frozen=True)
class NoOptions:
    """For agents without options."""


class Agent(ABC):
    """Base class of all controllers. Subclasses set ``name``, ``Options`` and implement ``act``."""

    name: ClassVar[str] = "agent"
    Options: ClassVar[type] = NoOptions

    def __init__(self, env: gym.Env, **options: Any) -> None:
        self.env = env
        self.options = build_options(self.Options, options)
        self.diagnostics: Any = None
        self._seed: int | None = None

    @property
    def config(self) -> OvertakeConfig:
        """The env's configuration of the current episode (re-read at every reset)."""
        return self.env.unwrapped.config

    def reset(self, seed: int | None = None) -> None:
        """Start of an episode; call it after ``env.reset``."""
        self._seed = seed
        self.diagnostics = None

    @abstractmethod
    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        """The physical action ``[a, delta]`` for the measured observation ``obs``."""

    def overlay(self) -> Any:
        """Drawings of the last step for the env renderer (``env.unwrapped.set_overlay``), or None."""
        return None

    # --- stable-baselines3 compatibility ------------------------------------------------
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style ``predict``: batched observations ``(n_env, 8)`` in, actions ``(n_env, 2)`` out."""
        obs = np.asarray(observation, dtype=float)
        batched = obs.ndim == 2
        obs = obs.reshape(-1, obs.shape[-1])
        if len(obs) != 1:
            raise ValueError(
                f"{type(self).__name__}.predict drives one env at a time, got {len(obs)} observations"
            )
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset(self._seed)  # the VecEnv has already reset the env for this episode
        action = self.act(obs[0], {})
        return (action[None, :] if batched else action), state
