"""The stable-baselines3 adapter (``agents.sb3``): shipped models, the exact mappings, errors."""

from __future__ import annotations

import json
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from agents import sb3  # noqa: E402
from agents.episode import run_episode  # noqa: E402
from gp_overtake_env.wrappers import make_rl_env  # noqa: E402


# --- the shipped models ------------------------------------------------------------------------
@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_shipped_model_is_small_and_documented(algo):
    path = sb3.default_model_path(algo)
    assert path.is_file(), f"shipped model missing: {path}"
    assert path.stat().st_size < 5e6
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algo"] == algo
    for key in ("hyperparameters", "timesteps", "wall_time_s", "seed", "scenario_mix", "versions"):
        assert key in meta
    assert "replay_buffer" not in zipfile.ZipFile(path).namelist()


@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_shipped_model_acts_deterministically_within_bounds(algo):
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make(algo, env)
    assert isinstance(agent, sb3.PPOAgent if algo == "ppo" else sb3.SACAgent)
    first = run_episode(env, agent, seed=7)
    model = agent.model
    second = run_episode(env, agent, seed=7)
    assert agent.model is model  # loaded once, reset keeps it
    assert first.actions.dtype == np.float64 and first.actions.shape[1] == 2
    np.testing.assert_array_equal(first.actions, second.actions)  # bitwise
    low, high = env.action_space.low, env.action_space.high
    assert np.all(first.actions >= low) and np.all(first.actions <= high)
    # The env did not have to clip anything.
    np.testing.assert_array_equal(first.applied, first.actions)


@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_shipped_model_overtakes_a_passive_car(algo):
    env = gym.make("Overtake-v0", scenario="passive")
    agent = agents.make(algo, env)
    outcomes = [run_episode(env, agent, seed).outcome for seed in range(5)]
    assert outcomes.count("overtaken") >= 4, outcomes


def test_model_is_loaded_lazily_and_once(monkeypatch):
    calls = []
    real = sb3.load_model
    monkeypatch.setattr(sb3, "load_model", lambda algo, path: calls.append(path) or real(algo, path))
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make("ppo", env)
    assert calls == []
    run_episode(env, agent, seed=0)
    run_episode(env, agent, seed=1)
    assert len(calls) == 1


# --- the adapter's mappings are the wrappers' ---------------------------------------------------
@pytest.mark.parametrize("scenario", ["blocking", "noisy", "weaver"])
def test_adapter_matches_the_rl_wrappers_along_an_episode(scenario):
    raw = gym.make("Overtake-v0", scenario=scenario)
    wrapped = make_rl_env(scenario)
    agent = agents.make("ppo", raw)
    rng = np.random.default_rng(0)
    for seed in range(3):
        obs, _ = raw.reset(seed=seed)
        wobs, _ = wrapped.reset(seed=seed)
        agent.reset(seed=seed)
        for _ in range(40):
            np.testing.assert_array_equal(agent.observation(obs), wobs)
            assert agent.observation(obs).dtype == wobs.dtype == np.float32
            u = rng.uniform(-1, 1, 2).astype(np.float32)  # SB3 hands the env float32 actions
            physical = agent.to_physical(u)
            np.testing.assert_array_equal(physical, wrapped.action(u))
            obs, _, term, trunc, _ = raw.step(physical)
            wobs, _, wterm, wtrunc, _ = wrapped.step(u)
            assert (term, trunc) == (wterm, wtrunc)
            if term or trunc:
                break


def test_adapter_maps_random_states_and_actions_exactly():
    raw = gym.make("Overtake-v0", scenario="blocking")
    wrapped = make_rl_env("blocking")
    raw.reset(seed=0)
    wrapped.reset(seed=0)
    agent = agents.make("sac", raw)
    rng = np.random.default_rng(1)
    obs_wrapper = wrapped.env  # the RelativeObservation layer
    for _ in range(200):
        state = np.concatenate(
            [rng.uniform(-50, 500, 1), rng.uniform(-8, 8, 1), rng.uniform(-np.pi, np.pi, 1), rng.uniform(0, 90, 1),
             rng.uniform(-50, 500, 1), rng.uniform(0, 80, 1), rng.uniform(-8, 8, 1), rng.uniform(-3, 3, 1)]
        )  # fmt: skip
        np.testing.assert_array_equal(agent.observation(state), obs_wrapper.observation(state))
        for u in (rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2).astype(np.float32)):
            np.testing.assert_array_equal(agent.to_physical(u), wrapped.action(u))
    for u, expected in (([-1, -1], raw.action_space.low), ([1, 1], raw.action_space.high)):
        np.testing.assert_allclose(agent.to_physical(np.array(u, dtype=np.float32)), expected, atol=1e-12)


# --- errors ------------------------------------------------------------------------------------
def test_missing_model_file_raises_file_not_found(tmp_path):
    env = gym.make("Overtake-v0")
    missing = tmp_path / "nope.zip"
    with pytest.raises(FileNotFoundError, match=r"nope\.zip.*gp-overtake train --algo sac"):
        agents.make("sac", env, model_path=str(missing))


def test_missing_sb3_raises_import_error_with_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    env = gym.make("Overtake-v0")
    with pytest.raises(ImportError, match=r"pip install 'gp-overtake\[rl\]'"):
        agents.make("ppo", env)


def test_unknown_option_is_rejected():
    with pytest.raises(ValueError, match="model_path"):
        agents.make("ppo", gym.make("Overtake-v0"), temperature=1.0)
