"""RL baselines (``agents.rl``): shipped models, the adapter's exact mappings, a tiny training run."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from agents import rl  # noqa: E402
from gp_overtake_env.config import RewardWeights  # noqa: E402
from gp_overtake_env.wrappers import make_rl_env  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "train_rl.py"
TINY = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
    "sac": {
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 2_000,
        "policy_kwargs": {"net_arch": [32, 32]},
    },
}


def _load_script():
    spec = importlib.util.spec_from_file_location("train_rl_cli", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _episode(env, agent, seed):
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    actions, infos = [], []
    while True:
        action = agent.act(obs, info)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        if terminated or truncated:
            return np.array(actions), infos


# --- the shipped models ------------------------------------------------------------------------
@pytest.mark.parametrize("algo", rl.ALGOS)
def test_shipped_model_is_small_and_documented(algo):
    path = rl.default_model_path(algo)
    assert path.is_file(), f"shipped model missing: {path}"
    assert path.stat().st_size < 5e6
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algo"] == algo
    for key in ("hyperparameters", "timesteps", "wall_time_s", "seed", "scenario_mix", "versions"):
        assert key in meta
    assert "replay_buffer" not in __import__("zipfile").ZipFile(path).namelist()


@pytest.mark.parametrize("algo", rl.ALGOS)
def test_shipped_model_acts_deterministically_within_bounds(algo):
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make(algo, env)
    assert isinstance(agent, rl.PPOAgent if algo == "ppo" else rl.SACAgent)
    first, infos = _episode(env, agent, seed=7)
    model = agent.model
    second, _ = _episode(env, agent, seed=7)
    assert agent.model is model  # loaded once, reset keeps it
    assert first.dtype == np.float64 and first.shape[1] == 2
    np.testing.assert_array_equal(first, second)  # bitwise
    low, high = env.action_space.low, env.action_space.high
    assert np.all(first >= low) and np.all(first <= high)
    # The env did not have to clip anything.
    np.testing.assert_array_equal(np.array([i["action_applied"] for i in infos]), first)


@pytest.mark.parametrize("algo", rl.ALGOS)
def test_shipped_model_overtakes_a_passive_car(algo):
    env = gym.make("Overtake-v0", scenario="passive")
    agent = agents.make(algo, env)
    results = [_episode(env, agent, seed)[1][-1]["overtaken"] for seed in range(5)]
    assert sum(results) >= 4


def test_model_is_loaded_lazily_and_once(monkeypatch):
    calls = []
    real = rl.load_model
    monkeypatch.setattr(rl, "load_model", lambda algo, path: calls.append(path) or real(algo, path))
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make("ppo", env)
    assert calls == []
    _episode(env, agent, seed=0)
    agent.reset(seed=1)
    _episode(env, agent, seed=1)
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
    with pytest.raises(FileNotFoundError, match=r"nope\.zip.*train_rl\.py"):
        agents.make("sac", env, model_path=str(missing))


def test_missing_sb3_raises_import_error_with_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    env = gym.make("Overtake-v0")
    with pytest.raises(ImportError, match=r"pip install 'gp-overtake\[rl\]'"):
        agents.make("ppo", env)


def test_unknown_option_is_rejected():
    with pytest.raises(ValueError, match="model_path"):
        agents.make("ppo", gym.make("Overtake-v0"), temperature=1.0)


# --- training ----------------------------------------------------------------------------------
def test_scenario_mixture_is_seeded_and_mixes():
    env = rl.ScenarioMixture(rl.scenario_weights("blocking", 0.5))
    drawn = []
    for seed in range(40):
        obs, info = env.reset(seed=seed)
        obs2, info2 = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, obs2)
        assert info["scenario"] == info2["scenario"]
        drawn.append(info["scenario"])
    assert set(drawn) == {"blocking", "passive"}
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["is_success"] is False
    assert rl.scenario_weights("blocking", 0.0) == {"blocking": 1.0}
    with pytest.raises(ValueError):
        rl.scenario_weights("blocking", 1.5)


def test_tiny_training_run_end_to_end(tmp_path):
    cli = _load_script()
    out, docs = tmp_path / "models", tmp_path / "docs"
    argv = [
        "--algo", "ppo", "sac", "--timesteps", "256", "300", "--n-envs", "2", "--seed", "3",
        "--out", str(out), "--docs-dir", str(docs), "--log-dir", str(tmp_path / "logs"),
        "--eval-freq", "128", "--eval-episodes", "2", "--hyperparams", json.dumps(TINY), "--quiet",
    ]  # fmt: skip
    assert cli.main(argv) == 0
    for algo in rl.ALGOS:
        meta = json.loads((out / f"{algo}.json").read_text())
        assert meta["timesteps"] >= 256 and meta["seed"] == 3 and meta["n_envs"] == 2
        assert meta["scenario_mix"] == {"blocking": 0.5, "passive": 0.5}
        assert meta["env_config"] == {}
        assert meta["reward_weights"] == dataclasses.asdict(RewardWeights())
        assert meta["versions"]["stable_baselines3"]
        assert meta["evaluations"]
        assert (docs / f"{algo}_learning_curve.png").stat().st_size > 0
        assert (tmp_path / "logs" / algo / "progress.csv").is_file()
        env = gym.make("Overtake-v0", scenario="passive")
        agent = agents.make(algo, env, model_path=str(out / f"{algo}.zip"))
        actions, _ = _episode(env, agent, seed=0)
        assert np.all(np.isfinite(actions))


def test_training_is_seeded(tmp_path):
    import torch

    params = []
    for run in ("a", "b"):
        cfg = rl.TrainConfig(
            algo="ppo", timesteps=128, n_envs=2, seed=5, hyperparams=TINY["ppo"], eval_freq=128,
            eval_episodes=1, verbose=False,
        )  # fmt: skip
        result = rl.train(cfg, out_dir=tmp_path / run, log_dir=tmp_path / f"logs_{run}")
        params.append(rl.load_model("ppo", result.model_path).policy.state_dict())
    assert params[0].keys() == params[1].keys()
    for key in params[0]:
        assert torch.equal(params[0][key], params[1][key]), key
