"""``scripts/bench_opponents.py --prefill`` (``bench_agent.PrefilledGPSMPC``): every opponent's GP holds the
budget's points from each reset."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _bench_agent():  # type: ignore[no-untyped-def]
    """``scripts/bench_agent.py`` as a module (the scripts are no package)."""
    spec = importlib.util.spec_from_file_location("bench_agent", SCRIPTS / "bench_agent.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_prefill_puts_the_points_in_every_opponents_gp_at_each_reset():
    env = gym.make("Overtake-v0", scenario="train[opponents=2]", max_episode_steps=300)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    data = (rng.normal(size=(30, 7)), 1e-3 * rng.normal(size=(30, 4)))
    agent = _bench_agent().PrefilledGPSMPC(env)
    agent.prefill = data
    for seed in (0, 1):  # a reset empties the GPs, the prefill fills them again
        agent.reset(seed=seed)
        assert [m.gp_points() for m in agent.opponent_models] == [30, 30]
    # it is the agent in every other respect: it acts, and its GPs learn on top of the points
    obs, info = env.reset(seed=1)
    for _ in range(2):  # the first transition is complete at the second step
        action = agent.act(obs, info)
        assert np.all(np.isfinite(action))
        obs, _, _, _, info = env.step(action)
    assert [m.gp_points() for m in agent.opponent_models] == [31, 31]
