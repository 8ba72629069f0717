"""Agents for testing the benchmark machinery (importable by pool and Ray workers).

Not registered by default; a test registers them, e.g.
``agents.register("crash_test", "experiments.benchmark.testing:CrashAgent")`` — the runner passes the
registry entry on to its workers.

* :class:`CrashAgent` raises (or ends its process, like a segfault) at a given step;
* :class:`HangAgent` sleeps at a given step (a hung solver);
* :class:`UnbuildableAgent` cannot be built (a missing dependency).

``once_file``: the fault happens only while that file does not exist, and creates it first — a
fault that does not come back when the episode is retried (a flaky node).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent


def _fault_now(once_file: str) -> bool:
    """True if the fault should happen (always without ``once_file``; else only the first time)."""
    if not once_file:
        return True
    path = Path(once_file)
    if path.exists():
        return False
    path.write_text(str(os.getpid()))
    return True


@dataclass(frozen=True)
class CrashOptions:
    crash_step: int = 3
    """``act`` raises at this step (1-based) of every episode."""
    crash_seeds: tuple[int, ...] | None = None
    """Only in episodes with these seeds (None: all)."""
    kill_process: bool = False
    """Instead of raising, end the whole process (``os._exit``), like a segfault would."""
    once_file: str = ""
    """If set: crash only while this file does not exist (created at the crash)."""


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
        if (
            self._step == self.options.crash_step
            and (crash_seeds is None or self._seed in crash_seeds)
            and _fault_now(self.options.once_file)
        ):
            if self.options.kill_process:
                os._exit(3)
            raise RuntimeError(f"crash_test agent crashed at step {self._step}")
        return np.zeros(2)


@dataclass(frozen=True)
class HangOptions:
    hang_step: int = 2
    """``act`` sleeps at this step (1-based)."""
    hang_seeds: tuple[int, ...] | None = None
    """Only in episodes with these seeds (None: all)."""
    hang_seconds: float = 3600.0
    once_file: str = ""
    """If set: hang only while this file does not exist (created when it hangs)."""


class HangAgent(Agent):
    """Drives straight at constant speed; sleeps ``hang_seconds`` at ``hang_step`` (a hung agent)."""

    name = "hang_test"
    Options = HangOptions

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._step = 0

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        self._step += 1
        seeds = self.options.hang_seeds
        if (
            self._step == self.options.hang_step
            and (seeds is None or self._seed in seeds)
            and _fault_now(self.options.once_file)
        ):
            time.sleep(self.options.hang_seconds)
        return np.zeros(2)


class UnbuildableAgent(Agent):
    """Raises ``ImportError`` when built (stands in for an agent whose dependency is missing)."""

    name = "unbuildable_test"

    def __init__(self, env: gym.Env, **options: Any) -> None:
        raise ImportError("unbuildable_test needs a package that is not installed")

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError
