"""Opponents as policies: the registry, the protocol's checks, seeds, and trained SB3 policies."""

import gymnasium as gym
import numpy as np
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env import policies
from gp_overtake_env.errors import ConfigError
from gp_overtake_env.opponents import BEHAVIORS


class Swerver:
    """The module doc's example: steers towards the EV's side at full lateral authority."""

    def reset(self, seed, config):
        self.uy_max = config.tv_u_max[1]

    def act(self, observation):
        ev_d, own_y = observation[1], observation[6]
        return [0.0, self.uy_max if ev_d > own_y else -self.uy_max]


class Jitter:
    """Random inputs from its own seed."""

    def reset(self, seed, config):
        self.rng = np.random.default_rng(seed)

    def act(self, observation):
        return self.rng.uniform(-0.4, 0.4, size=2)


class Broken:
    def __init__(self, output):
        self.output = output

    def reset(self, seed, config):
        pass

    def act(self, observation):
        return self.output


@pytest.fixture(autouse=True)
def _clean_registry():
    yield
    for name in list(policies.registered()):
        if name not in BEHAVIORS:
            policies.unregister(name)


def _episode(env, seed, steps=40):
    obs, info = env.reset(seed=seed)
    rows = [obs]
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(np.array([0.0, 0.0]))
        rows.append(np.concatenate([obs, info["tv_action"]]))
        if term or trunc:
            break
    return np.concatenate(rows)


def test_builtins_are_members_and_a_user_policy_is_a_dozen_lines():
    assert set(BEHAVIORS) <= set(policies.registered())
    policies.register("swerver", Swerver)
    assert "swerver" in policies.registered()
    env = gym.make("Overtake-v0", scenario="blocking", config={"tv_behavior": "swerver"})
    env.reset(seed=0)
    *_, info = env.step(np.array([0.0, 0.0]))
    assert abs(info["tv_action"][1]) == pytest.approx(0.4)


def test_a_builtin_through_the_protocol_acts_as_in_the_env():
    env = gym.make("Overtake-v0", scenario="multi_blocker")
    env.reset(seed=4)
    policy = policies.make_policy(env.unwrapped.config.tv_behavior)
    policy.reset(0, env.unwrapped.config)
    ev, tv = env.unwrapped._ev, env.unwrapped._tvs[0]
    for _ in range(20):
        wanted = policy.act(np.array([*ev, *tv]))
        *_, info = env.step(np.array([0.0, 0.05]))
        assert np.array_equal(info["tv_action"], wanted)
        ev, tv = tuple(info["ev_state"]), tuple(info["tv_state"])


def test_registry_rejects_bad_names_and_replacing():
    with pytest.raises(ValueError, match="built-in"):
        policies.register("paper_blocker", Swerver)
    with pytest.raises(ValueError, match="plain non-empty"):
        policies.register("sb3:x", Swerver)
    with pytest.raises(TypeError, match="callable"):
        policies.register("x", 3)
    policies.register("swerver", Swerver)
    with pytest.raises(ValueError, match="already registered"):
        policies.register("swerver", Jitter)
    policies.register("swerver", Jitter, overwrite=True)
    with pytest.raises(ConfigError, match="must be one of .*'swerver'.* or 'sb3:<path.zip>', got 'nope'"):
        gym.make("Overtake-v0", config={"tv_behavior": "nope"})
    with pytest.raises(ConfigError, match="no SB3 model file"):
        gym.make("Overtake-v0", config={"tv_behavior": "sb3:/no/such/model.zip"})


@pytest.mark.parametrize(
    ("output", "message"),
    [
        ([np.nan, 0.0], "opponent 0 \\('broken'\\) must be finite"),
        ([1.0, 2.0, 3.0], "must be two numbers"),
        ("fast", "must be numeric"),
    ],
)
def test_a_bad_policy_output_raises_naming_the_opponent(output, message):
    policies.register("broken", lambda: Broken(output))
    env = gym.make("Overtake-v0", config={"tv_behavior": "broken"})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(np.array([0.0, 0.0]))


def test_a_factory_returning_no_policy_raises():
    policies.register("nothing", lambda: object())
    env = gym.make("Overtake-v0", config={"tv_behavior": "nothing"})
    with pytest.raises(TypeError, match="lacks reset/act"):
        env.reset(seed=0)


def test_policy_seeds_follow_the_env_seed_and_leave_its_stream_alone():
    policies.register("jitter", Jitter)
    env = gym.make("Overtake-v0", scenario="noisy", config={"tv_behavior": "jitter"})
    a, b, c = _episode(env, 5), _episode(env, 5), _episode(env, 6)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # The env's own draws (the start, the sensor noise) do not depend on what the policy draws.
    passive = gym.make("Overtake-v0", scenario="noisy", config={"tv_behavior": "passive"})
    obs_j, _ = env.reset(seed=9)
    obs_p, _ = passive.reset(seed=9)
    assert np.array_equal(obs_j, obs_p)


def test_an_sb3_policy_is_an_opponent(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    box = gym.spaces.Box(-np.inf, np.inf, shape=(8,), dtype=np.float32)
    action = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    class Dummy(gym.Env):
        observation_space, action_space = box, action

    model = sb3.PPO("MlpPolicy", Dummy(), n_steps=8, batch_size=8, seed=0, device="cpu")
    path = tmp_path / "defender.zip"
    model.save(path)
    env = gym.make("Overtake-v0", scenario="blocking", config={"tv_behavior": f"sb3:{path}"})
    env.reset(seed=0)
    for _ in range(10):
        *_, info = env.step(np.array([0.0, 0.0]))
        assert np.all(info["tv_action"] >= np.array([-15.0, -0.4])) and np.all(
            info["tv_action"] <= [10.0, 0.4]
        )
    expected, _ = model.predict(
        np.asarray(env.unwrapped._ev + env.unwrapped._tvs[0], np.float32), deterministic=True
    )
    *_, info = env.step(np.array([0.0, 0.0]))
    lo, hi = np.array([-15.0, -0.4]), np.array([10.0, 0.4])
    wanted = lo + (np.clip(expected, -1, 1) + 1) * 0.5 * (hi - lo)
    assert info["tv_action"][0] == pytest.approx(
        wanted[0]
    )  # mapped from [-1, 1] (the road keeper acts on uy)
    # Trained for one opponent, raced against three: a clear error.
    opponents = [{"init": (40.0 + 30.0 * i, 45.0, 0.0, 0.0)} for i in range(3)]
    env = gym.make("Overtake-v0", config={"tv_behavior": f"sb3:{path}", "opponents": opponents})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(8,\), the env gives \(16,\)"):
        env.step(np.array([0.0, 0.0]))


def test_a_trained_opponent_leaves_the_global_generators_alone_and_the_env_pickles():
    # 0.12.6: loading an SB3 model reseeded numpy's and Python's global generators with its training
    # seed, and the schedules it was loaded with (lambdas) made a reset env unpicklable.
    pytest.importorskip("stable_baselines3")
    import pickle
    import random

    np.random.seed(1)
    random.seed(1)
    env = gym.make("Overtake-v0", scenario="blocking", config={"tv_behavior": "learned_defender"})
    env.reset(seed=0)
    drawn = (np.random.random(), random.random())
    np.random.seed(1)
    random.seed(1)
    assert drawn == (np.random.random(), random.random())
    env.step(np.zeros(2))
    copy = pickle.loads(pickle.dumps(env.unwrapped))
    action = np.array([1.0, 0.01])
    assert np.array_equal(copy.step(action)[0], env.unwrapped.step(action)[0])
