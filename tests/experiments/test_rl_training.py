"""Training the RL baselines (``experiments.rl_training``): the scenario mixture, seeded training, the CLI."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from agents.episode import run_episode  # noqa: E402
from agents.sb3 import ALGOS, load_model  # noqa: E402
from experiments import rl_training as rl  # noqa: E402
from experiments import train_cli  # noqa: E402
from experiments.benchmark.families import CIRCUIT_FAMILIES  # noqa: E402
from gp_overtake_env.config import RewardWeights  # noqa: E402

TINY = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
    "sac": {
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 2_000,
        "policy_kwargs": {"net_arch": [32, 32]},
    },
}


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


def test_scenario_weights_and_bad_mixtures():
    assert rl.scenario_weights("blocking", 0.0) == {"blocking": 1.0}
    assert rl.scenario_weights("blocking", 1.0) == {"passive": 1.0}
    assert rl.scenario_weights("weaver", 0.25) == {"weaver": 0.75, "passive": 0.25}
    with pytest.raises(ValueError):
        rl.scenario_weights("blocking", 1.5)
    assert rl.scenario_weights("train,mixed_traffic", 0.0) == {"train": 0.5, "mixed_traffic": 0.5}
    assert rl.scenario_weights("train, blocking", 0.5) == {"train": 0.25, "blocking": 0.25, "passive": 0.5}
    for bad in ("train,train", "train,", "blocking,passive"):
        with pytest.raises(ValueError, match="scenario|passive"):
            rl.scenario_weights(bad, 0.5)
    with pytest.raises(ValueError, match="unknown scenario"):
        rl.ScenarioMixture({"nope": 1.0})
    with pytest.raises(ValueError, match="all be 0"):
        rl.ScenarioMixture({"blocking": 0.0})
    with pytest.raises(RuntimeError, match="reset"):
        rl.ScenarioMixture({"blocking": 1.0}).step(np.zeros(2, dtype=np.float32))


def test_train_config_defaults_and_validation():
    cfg = rl.TrainConfig(algo="sac", seed=4)
    assert (cfg.timesteps, cfg.n_envs, cfg.eval_freq, cfg.eval_seed) == (
        rl.DEFAULT_TIMESTEPS["sac"], rl.DEFAULT_N_ENVS["sac"], rl.DEFAULT_EVAL_FREQ["sac"], 10_004,
    )  # fmt: skip
    assert rl.TrainConfig(algo="ppo", hyperparams={"n_steps": 8}).resolved_hyperparams()["n_steps"] == 8
    with pytest.raises(ValueError, match="unknown algorithm"):
        rl.TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="ship"):
        rl.TrainConfig(algo="ppo", ship="latest")
    assert rl.TrainConfig(algo="ppo").name == "ppo"
    for bad in ({"name": "../x"}, {"name": ""}, {"track_preview": -1}, {"track_preview": 2.0},
                {"max_episode_steps": 0}):  # fmt: skip
        with pytest.raises(ValueError, match=next(iter(bad)) if bad != {"name": ""} else "name"):
            rl.TrainConfig(algo="ppo", **bad)


def test_cli_circuit_flag_sets_the_circuit_training_and_keeps_overrides():
    args = train_cli.parse_args(["--algo", "sac", "--circuit"])
    assert (args.scenario, args.passive_fraction, args.track_preview, args.max_episode_steps) == (
        "circuit", 0.0, rl.CIRCUIT_TRACK_PREVIEW, 300,
    )  # fmt: skip
    assert train_cli.model_name(args, "sac") == "sac_circuit"
    assert args.families == list(CIRCUIT_FAMILIES)
    mine = train_cli.parse_args(["--circuit", "--track-preview", "4", "--passive-fraction", "0.2"])
    assert (mine.track_preview, mine.passive_fraction) == (4, 0.2)
    plain = train_cli.parse_args([])
    assert (plain.scenario, plain.passive_fraction, plain.track_preview, plain.max_episode_steps) == (
        "blocking", 0.5, None, None,
    )  # fmt: skip
    assert train_cli.model_name(plain, "ppo") == "ppo"
    with pytest.raises(SystemExit):
        train_cli.parse_args(["--track-preview", "-2"])


def test_cli_parses_the_documented_flags(tmp_path):
    args = train_cli.parse_args(
        ["--algo", "sac", "--timesteps", "300", "--seed", "2", "--out", str(tmp_path), "--evaluate-only",
         "--families", "blocking", "passive", "--episodes", "3", "--hyperparams", '{"sac": {"batch_size": 8}}']
    )  # fmt: skip
    assert args.algo == ["sac"] and args.timesteps == [300] and args.seed == 2 and args.evaluate_only
    assert args.families == ["blocking", "passive"] and args.hyperparams == {"sac": {"batch_size": 8}}
    defaults = train_cli.parse_args([])
    assert defaults.algo == list(ALGOS) and defaults.families == list(rl.EVAL_FAMILIES)
    assert defaults.docs_dir is None, "the docs are written only when asked for"
    with pytest.raises(SystemExit):
        train_cli.parse_args(["--algo", "ppo", "sac", "--timesteps", "1", "2", "3"])
    with pytest.raises(SystemExit):
        train_cli.parse_args(["--timesteps", "0"])


@pytest.mark.slow
def test_tiny_training_run_end_to_end(tmp_path):
    out, docs = tmp_path / "models", tmp_path / "docs"
    argv = [
        "--algo", "ppo", "sac", "--timesteps", "256", "300", "--n-envs", "2", "--seed", "3",
        "--out", str(out), "--docs-dir", str(docs), "--log-dir", str(tmp_path / "logs"),
        "--eval-freq", "128", "--eval-episodes", "2", "--hyperparams", json.dumps(TINY), "--quiet",
        "--evaluate", "--families", "passive", "--episodes", "2",
    ]  # fmt: skip
    assert train_cli.main(argv) == 0
    for algo in ALGOS:
        meta = json.loads((out / f"{algo}.json").read_text())
        assert meta["timesteps"] >= 256 and meta["seed"] == 3 and meta["n_envs"] == 2
        assert meta["eval_seed"] == 10_003 and meta["eval"]["freq_steps"] == 128
        assert meta["scenario_mix"] == {"blocking": 0.5, "passive": 0.5}
        assert meta["env_config"] == {}
        assert meta["reward_weights"] == dataclasses.asdict(RewardWeights())
        assert meta["versions"]["stable_baselines3"]
        assert meta["evaluations"] and meta["evaluations"][0]["timesteps"] == 128
        assert (docs / f"{algo}_learning_curve.png").stat().st_size > 0
        assert (tmp_path / "logs" / algo / "progress.csv").is_file()
        env = gym.make("Overtake-v0", scenario="passive")
        agent = agents.make(algo, env, model_path=str(out / f"{algo}.zip"))
        episode = run_episode(env, agent, seed=0)
        low, high = env.action_space.low, env.action_space.high
        assert np.all(episode.actions >= low) and np.all(episode.actions <= high)
    evaluation = json.loads((docs / "evaluation.json").read_text())
    assert [(s["agent"], s["family"], s["n"]) for s in evaluation["summaries"]] == [
        ("ppo", "passive", 2), ("sac", "passive", 2),
    ]  # fmt: skip
    assert "| ppo | 2 |" in (docs / "evaluation.md").read_text()


@pytest.mark.slow
def test_tiny_circuit_training_ships_a_circuit_policy_the_agent_drives(tmp_path):
    out = tmp_path / "models"
    argv = [
        "--algo", "ppo", "--circuit", "--track-preview", "3", "--timesteps", "256", "--n-envs", "2",
        "--out", str(out), "--log-dir", str(tmp_path / "logs"), "--eval-freq", "128", "--eval-episodes", "1",
        "--hyperparams", json.dumps(TINY), "--quiet",
    ]  # fmt: skip
    assert train_cli.main(argv) == 0
    meta = json.loads((out / "ppo_circuit.json").read_text())
    assert meta["scenario_mix"] == {"circuit": 1.0} and meta["track_preview"] == 3
    assert meta["max_episode_steps"] == 300 and "14 features: track_preview=3" in meta["observation"]
    env = gym.make("Overtake-v0", scenario="circuit", config={"track": "Norisring"})
    agent = agents.make("ppo", env, model_path=str(out / "ppo_circuit.zip"))
    assert agent.model.observation_space.shape == (14,)
    episode = run_episode(env, agent, seed=0, max_steps=20)
    assert len(episode.actions) >= 1


@pytest.mark.slow
def test_tiny_traffic_training_ships_a_traffic_policy_the_agent_drives(tmp_path):
    out = tmp_path / "models"
    argv = [
        "--algo", "ppo", "--traffic", "--timesteps", "256", "--n-envs", "2",
        "--out", str(out), "--log-dir", str(tmp_path / "logs"), "--eval-freq", "128", "--eval-episodes", "1",
        "--hyperparams", json.dumps(TINY), "--quiet",
    ]  # fmt: skip
    assert train_cli.main(argv) == 0
    meta = json.loads((out / "ppo_traffic.json").read_text())
    third = 0.8 / 3  # the shipped models' mix is the default
    assert meta["scenario_mix"] == {"train": third, "mixed_traffic": third, "blocking": third, "passive": 0.2}
    assert meta["opponent_slots"] == 4
    assert meta["max_episode_steps"] == 300 and "27 features" in meta["observation"]
    env = gym.make("Overtake-v0", scenario="mixed_traffic")
    agent = agents.make("ppo", env, model_path=str(out / "ppo_traffic.zip"))
    episode = run_episode(env, agent, seed=0, max_steps=20)
    assert len(episode.actions) >= 1 and agent.model.observation_space.shape == (27,)


@pytest.mark.slow
def test_training_continues_from_a_model_and_refuses_one_of_another_observation(tmp_path):
    base = ["--algo", "ppo", "--timesteps", "256", "--n-envs", "2", "--eval-freq", "128", "--eval-episodes", "1",
            "--hyperparams", json.dumps(TINY), "--quiet"]  # fmt: skip
    assert (
        train_cli.main([*base, "--traffic", "--out", str(tmp_path / "a"), "--log-dir", str(tmp_path / "la")])
        == 0
    )
    first = tmp_path / "a" / "ppo_traffic.zip"
    argv = [*base, "--traffic", "--start-from", str(first), "--scenario", "train[opponents=2],blocking", "--passive-fraction", "0",
            "--out", str(tmp_path / "b"), "--log-dir", str(tmp_path / "lb"), "--ship", "final"]  # fmt: skip
    assert train_cli.main(argv) == 0
    meta = json.loads((tmp_path / "b" / "ppo_traffic.json").read_text())
    assert meta["start_from"] == "ppo_traffic.zip"
    assert meta["scenario_mix"] == {"train[opponents=2]": 0.5, "blocking": 0.5}
    # the continued weights are the first run's, trained on: not a fresh policy
    sb3_lib = pytest.importorskip("stable_baselines3")
    before, after = (
        sb3_lib.PPO.load(p, device="cpu").policy.state_dict()
        for p in (first, tmp_path / "b" / "ppo_traffic.zip")
    )
    fresh = sb3_lib.PPO(
        "MlpPolicy", rl.ScenarioMixture({"train": 1.0}, opponent_slots=4), seed=0, device="cpu",
        policy_kwargs=meta["hyperparameters"]["policy_kwargs"],
    )  # fmt: skip
    key = "mlp_extractor.policy_net.0.weight"
    assert not np.allclose(before[key].numpy(), after[key].numpy())
    assert (
        np.abs(after[key].numpy() - before[key].numpy()).max()
        < np.abs(after[key].numpy() - fresh.policy.state_dict()[key].numpy()).max()
    )
    with pytest.raises(ValueError, match="start_from ppo_traffic.zip takes"):
        train_cli.main(
            [
                *base,
                "--start-from",
                str(first),
                "--out",
                str(tmp_path / "c"),
                "--log-dir",
                str(tmp_path / "lc"),
            ]
        )


@pytest.mark.slow
def test_training_is_seeded(tmp_path):
    import torch

    params = []
    for run in ("a", "b"):
        cfg = rl.TrainConfig(
            algo="ppo", timesteps=128, n_envs=2, seed=5, hyperparams=TINY["ppo"], eval_freq=128,
            eval_episodes=1, verbose=False,
        )  # fmt: skip
        result = rl.train(cfg, out_dir=tmp_path / run, log_dir=tmp_path / f"logs_{run}")
        params.append(load_model("ppo", result.model_path).policy.state_dict())
    assert params[0].keys() == params[1].keys()
    for key in params[0]:
        assert torch.equal(params[0][key], params[1][key]), key


@pytest.mark.slow
def test_training_leaves_the_thread_settings_alone(tmp_path):
    import torch

    before = torch.get_num_threads()
    cfg = rl.TrainConfig(
        algo="ppo", timesteps=64, n_envs=1, seed=0, hyperparams=TINY["ppo"], eval_freq=64, eval_episodes=1,
        verbose=False,
    )  # fmt: skip
    rl.train(cfg, out_dir=tmp_path, log_dir=tmp_path / "logs")
    assert torch.get_num_threads() == before


@pytest.mark.slow
def test_train_writes_only_into_out_and_takes_the_requested_steps(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a stray docs/rl would appear here
    out, logs = tmp_path / "models", tmp_path / "logs"
    # 200 steps with rollouts of 64 * 2 = 128: PPO alone would take 256.
    argv = [
        "--algo", "ppo", "--timesteps", "200", "--n-envs", "2", "--seed", "1", "--out", str(out),
        "--log-dir", str(logs), "--eval-freq", "128", "--eval-episodes", "1",
        "--hyperparams", json.dumps(TINY["ppo"]), "--quiet",
    ]  # fmt: skip
    assert train_cli.main(argv) == 0
    meta = json.loads((out / "ppo.json").read_text())
    assert meta["timesteps"] == 200 and meta["timesteps_requested"] == 200
    assert meta["timesteps_learned_from"] == 128, "the partial last rollout is not learned from"
    assert sorted(p.name for p in out.iterdir()) == ["ppo.json", "ppo.zip"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs", "models"], "nothing written elsewhere"
    assert (logs / "ppo" / "learning_curve.png").stat().st_size > 0
