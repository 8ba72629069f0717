"""Fixtures of the MPC agent tests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

import agents
from agents.episode import run_episode
from experiments.benchmark.families import get_family


@pytest.fixture
def episode_outcome() -> Callable[..., str]:
    """``episode_outcome(family, seed, agent="gp_smpc", **options)``: how the benchmark family's
    episode of that seed ends with the agent built with ``options`` (the pinned-episode tests)."""

    def outcome(family: str, seed: int, agent: str = "gp_smpc", **options: Any) -> str:
        env = get_family(family).make_env()
        try:
            return run_episode(env, agents.make(agent, env, **options), seed=seed).outcome
        finally:
            env.close()

    return outcome
