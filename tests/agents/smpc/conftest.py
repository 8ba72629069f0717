"""Fixtures of the MPC agent tests."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc.qp import OvertakeQP, QPTuning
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


@pytest.fixture
def capped_episode() -> Callable[..., tuple[str, list[tuple[float, float]]]]:
    """``capped_episode(env, agent, seed)``: the episode's outcome and, at every step whose first
    acceleration had a bound (the way back, :mod:`agents.smpc.escape_cap`), ``(bound, applied)``."""

    def run(env: Any, agent: Any, seed: int) -> tuple[str, list[tuple[float, float]]]:
        caps: list[tuple[float, float]] = []

        def record(step: Any) -> None:
            if np.isfinite(agent.qp.first_accel_cap):
                caps.append((agent.qp.first_accel_cap, float(step.action[0])))

        return run_episode(env, agent, seed=seed, callback=record).outcome, caps

    return run


STRAIGHT_XI0 = np.array([0.0, 1.5, 0.0, 50.0])
"""The EV's state of the QP-level tests on the straight road: 1.5 m left of the centre at 50 m/s."""


@pytest.fixture
def straight_qp() -> Callable[..., OvertakeQP]:
    """``straight_qp(opponents=2, **tuning)``: a straight-road :class:`OvertakeQP` with those
    ``QPTuning`` fields, reset at :data:`STRAIGHT_XI0` with no last input."""

    def make(opponents: int = 2, **tuning: Any) -> OvertakeQP:
        qp = OvertakeQP(dataclasses.replace(QPTuning(), **tuning), opponents=opponents)
        qp.reset(STRAIGHT_XI0, np.zeros(2))
        return qp

    return make
