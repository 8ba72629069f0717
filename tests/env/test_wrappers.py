"""RL views: the relative, normalised observation and ``make_rl_env``."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.wrappers import FEATURE_NAMES, RelativeObservation, make_rl_env, relative_observation


def test_relative_observation_is_float32_and_in_its_space():
    env = RelativeObservation(gym.make("Overtake-v0", scenario="noisy"))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    seen = 0
    for _ in range(500):
        assert obs.dtype == np.float32 and obs.shape == (len(FEATURE_NAMES),)
        assert env.observation_space.contains(obs)
        obs, _, terminated, truncated, _ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        seen += 1
        if terminated or truncated:
            obs, _ = env.reset()
    assert seen == 500


def test_relative_observation_formula():
    cfg = OvertakeConfig()
    obs = np.array([10.0, 1.0, 0.1, 58.0, 60.0, 50.0, -2.5, 0.4])
    expected = [50.0 / 50, -8.0 / 10, -2.0 / 10, 1.0 / 5, -2.5 / 5, -3.5 / 5, 0.1 / 0.2, 0.4 / 2]
    np.testing.assert_allclose(relative_observation(obs, cfg), expected, rtol=1e-6)
    far = obs.copy()
    far[4] = 1e6  # clipped to the space
    assert relative_observation(far, cfg)[0] == 10.0


@pytest.mark.parametrize("shift", [1.0, 123.456, 1e4, -777.0])
def test_relative_observation_is_translation_invariant(shift):
    cfg = OvertakeConfig()
    rng = np.random.default_rng(1)
    for _ in range(100):
        obs = rng.normal(size=8) * [100, 3, 0.1, 10, 100, 10, 3, 1] + [0, 0, 0, 60, 50, 50, 0, 0]
        moved = obs.copy()
        moved[[0, 4]] += shift
        np.testing.assert_allclose(
            relative_observation(moved, cfg), relative_observation(obs, cfg), atol=1e-6
        )


def test_relative_observation_uses_the_episode_config():
    env = RelativeObservation(gym.make("Overtake-v0", scenario="random"))
    obs, _ = env.reset(seed=3)
    raw = env.unwrapped._observe()
    np.testing.assert_array_equal(obs, relative_observation(raw, env.unwrapped.config))


def test_make_rl_env_passes_gymnasium_check_env():
    env = make_rl_env("random")
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    unexpected = [
        str(w.message) for w in caught if "is different from the unwrapped version" not in str(w.message)
    ]
    assert unexpected == []


def test_make_rl_env_passes_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(make_rl_env("noisy"))
    unexpected = [str(w.message) for w in caught if "dtype float64" not in str(w.message)]
    assert unexpected == []


def test_make_rl_env_rescales_the_action_to_the_bounds():
    env = make_rl_env("paper")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 1.0]))
    np.testing.assert_allclose(info["action_applied"], [10.0, 0.2])
    _, _, _, _, info = env.step(np.array([-1.0, -1.0]))
    np.testing.assert_allclose(info["action_applied"], [-15.0, -0.2])
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    np.testing.assert_allclose(info["action_applied"], [-2.5, 0.0], atol=1e-15)


def test_make_rl_env_recreates_from_its_spec():
    env = make_rl_env("weaver")
    clone = env.spec.make()
    a, _ = env.reset(seed=5)
    b, _ = clone.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    assert type(clone) is type(env)
