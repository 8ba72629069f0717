"""Long randomised runs: no exception, every observation finite and inside the observation space.

Half the episodes use uniformly random actions (they end quickly, mostly off the road); the
other half a random *driver*: it steers towards a randomly switching lateral target (anywhere
on the road) with random throttle, so episodes run long and the opponents are pushed to the
road edges, into collisions and into being passed.
"""

import gymnasium as gym
import numpy as np
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.scenarios import SCENARIOS

pytestmark = pytest.mark.soak


class RandomDriver:
    def __init__(self, rng, low, high):
        self.rng, self.low, self.high = rng, low, high
        self.target = 0.0

    def __call__(self, obs):
        if self.rng.random() < 0.05:
            self.target = self.rng.uniform(-5.5, 5.5)
        _, d, phi, _ = obs[:4]
        delta = -0.002 * (d - self.target) - 0.1 * phi + self.rng.normal(0.0, 0.01)
        return np.clip([self.rng.uniform(-6.0, 6.0), delta], self.low, self.high)


def _episode(env, seed, rng, driver):
    obs, info = env.reset(seed=seed)
    space = env.observation_space
    low, high = env.action_space.low, env.action_space.high
    d_max = env.unwrapped.config.d_max
    policy = RandomDriver(rng, low, high) if driver else (lambda _obs: rng.uniform(low, high))
    steps = 0
    while True:
        assert np.all(np.isfinite(obs)) and space.contains(obs), (seed, steps, obs)
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        assert np.isfinite(reward)
        road = env.unwrapped.road  # on a circuit the local widths bound it, not road_width
        if road is None:
            assert abs(info["tv_state"][2]) <= d_max, (seed, steps, "TV off the road")
        else:
            lo, hi = road.ev_limits(info["tv_state"][0])
            assert lo <= info["tv_state"][2] <= hi, (seed, steps, "TV off the road")
        if terminated:
            assert info["collision"] or info["off_road"] or info["overtaken"]
        if terminated or truncated:
            assert np.all(np.isfinite(obs)) and space.contains(obs), (seed, steps, obs)
            return steps, info


def _ends(results):
    return {k: sum(bool(info[k]) for _, info in results) for k in ("collision", "off_road", "overtaken")}


def test_random_preset_1000_seeds():
    env = gym.make("Overtake-v0", scenario="random")
    rng = np.random.default_rng(0)
    results = [_episode(env, seed, rng, driver=seed % 2 == 1) for seed in range(1000)]
    lengths = [n for n, _ in results]
    assert max(lengths) == 150 and sum(lengths) > 12_000
    ends = _ends(results)
    assert all(count >= 20 for count in ends.values()), ends  # every kind of ending occurred


@pytest.mark.parametrize("scenario", [s for s in SCENARIOS if s not in ("random", "blocking")])
def test_every_preset_500_seeds(scenario):
    env = gym.make("Overtake-v0", scenario=scenario)
    rng = np.random.default_rng(1)
    results = [_episode(env, seed, rng, driver=seed % 2 == 1) for seed in range(500)]
    assert sum(n for n, _ in results) > 5_000
