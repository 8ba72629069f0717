"""The defender's training env and trainer: a real (tiny) PPO run, its card, and the model as an opponent."""

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

pytest.importorskip("stable_baselines3")
pytest.importorskip("pettingzoo")

from experiments.defender import DefenderEnv, train  # noqa: E402
from gp_overtake_env.policies import SB3Policy  # noqa: E402


def test_defender_env_is_a_gymnasium_env_with_seeded_attackers():
    env = DefenderEnv(attackers=("rule", "idle"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    drawn = []
    for seed in range(8):
        env.reset(seed=seed)
        drawn.append(env.attacker_name)
    assert set(drawn) == {"rule", "idle"}
    again = []
    for seed in range(8):
        env.reset(seed=seed)
        again.append(env.attacker_name)
    assert again == drawn


def test_holding_an_idle_attacker_is_a_success_and_the_reward_is_the_defenders():
    env = DefenderEnv(attackers=("idle",), max_episode_steps=40)
    env.reset(seed=1)
    total = 0.0
    while True:
        _, reward, terminated, truncated, info = env.step(np.zeros(2))
        total += reward
        if terminated or truncated:
            break
    assert truncated and info["is_success"]
    assert total == pytest.approx(0.05 * 40)  # the hold term, every step


def test_a_tiny_training_run_ships_a_model_the_env_can_race(tmp_path):
    card = train(timesteps=256, attackers=("rule",), n_envs=1, out_dir=tmp_path, log_dir=tmp_path / "log",
                 eval_episodes=1, eval_freq=128)  # fmt: skip
    model, card_path = tmp_path / "learned_defender.zip", tmp_path / "learned_defender.json"
    assert model.is_file() and json.loads(card_path.read_text())["observation"] == "relative"
    assert card["timesteps"] >= 256 and card["attackers"] == ["rule"]
    policy = SB3Policy(model)
    assert policy.observation == "relative"
    env = gym.make("Overtake-v0", scenario="blocking", config={"tv_behavior": f"sb3:{model}"})
    env.reset(seed=0)
    for _ in range(5):
        *_, info = env.step(np.zeros(2))
    assert np.all(np.abs(info["tv_action"]) <= [15.0, 0.4])
