"""Agents for testing the benchmark machinery (importable by pool and Ray workers).

Not registered by default; a test registers them, e.g.
``agents.register("crash_test", "experiments.benchmark.testing:CrashAgent")`` — the runner passes the
registry entry on to its workers.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent


@dataclass(frozen=True)
class CrashOptions:
    crash_step: int = 3
    """``act`` raises at this step (1-based) of every episode."""
    crash_seeds: tuple[int, ...] | None = None
    """Only in episodes with these seeds (None: all)."""
    kill_process: bool = False
    """Instead of raising, end the whole process (``os._exit``), like a segfault would."""


class CrashAgent(Agent):
    """Drives straight at constant speed and raises ``RuntimeError`` at ``crash_step``."""

    name = "crash_test"
    Options = CrashOptions

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._step = 0

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        self._step += 1
        crash_seeds = self.options.crash_seeds
        if self._step >= self.options.crash_step and (crash_seeds is None or self._seed in crash_seeds):
            if self.options.kill_process:
                os._exit(3)
            raise RuntimeError(f"crash_test agent crashed at step {self._step}")
        return np.zeros(2)


class UnbuildableAgent(Agent):
    """Raises ``ImportError`` when built (stands in for an agent whose dependency is missing)."""

    name = "unbuildable_test"

    def __init__(self, env: gym.Env, **options: Any) -> None:
        raise ImportError("unbuildable_test needs a package that is not installed")

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError
