"""Bad actions are rejected with a message naming the problem; out-of-bounds actions are clipped."""

import gymnasium as gym
import numpy as np
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.env import OvertakeEnv


@pytest.fixture(params=["unwrapped", "make"])
def env(request):
    e = OvertakeEnv() if request.param == "unwrapped" else gym.make("Overtake-v0")
    e.reset(seed=0)
    return e


@pytest.mark.parametrize(
    "action",
    [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.1], np.array([np.nan, np.nan])],
    ids=["nan-a", "inf-delta", "-inf-a", "nan-both"],
)
def test_non_finite_action_is_rejected(env, action):
    with pytest.raises(ValueError, match="finite"):
        env.step(action)


@pytest.mark.parametrize(
    "action",
    [[0.0, 0.0, 0.0], [[0.0, 0.0]], 0.5, np.zeros((2, 1)), [], None],
    ids=["(3,)", "(1,2)", "scalar", "(2,1)", "empty", "None"],
)
def test_wrongly_shaped_action_is_rejected(env, action):
    with pytest.raises(ValueError, match="shape"):
        env.step(action)


@pytest.mark.parametrize(
    "action",
    [["a", "b"], "ab", [object(), 1.0], {"a": 1.0, "delta": 0.0}, np.array([1.0 + 1j, 0.0]), [1j, 0.0]],
    ids=["strings", "string", "object", "dict", "complex_array", "complex_list"],
)
def test_non_numeric_action_is_rejected(env, action):
    # a complex array was cast to real with only numpy's ComplexWarning (0.12.6)
    with pytest.raises(ValueError, match="numeric|shape|real"):
        env.step(action)


def test_rejected_action_does_not_advance_the_env():
    env = OvertakeEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step([np.nan, 0.0])
    obs, _, _, _, info = env.step([0.0, 0.0])
    assert info["step"] == 1
    assert obs[0] == pytest.approx(12.0)


def test_out_of_bounds_action_is_clipped_and_reported():
    env, ref = OvertakeEnv(), OvertakeEnv()
    env.reset(seed=0)
    ref.reset(seed=0)
    raw = np.array([100.0, -5.0])
    obs, reward, _, _, info = env.step(raw)
    np.testing.assert_array_equal(info["action_raw"], [100.0, -5.0])
    np.testing.assert_array_equal(info["action_applied"], [10.0, -0.2])
    obs_ref, reward_ref, *_ = ref.step([10.0, -0.2])
    np.testing.assert_array_equal(obs, obs_ref)
    assert reward == reward_ref
    raw[0] = 0.0  # the env keeps its own copy of the raw action
    assert info["action_raw"][0] == 100.0


def test_int_and_float32_actions_are_accepted():
    env = OvertakeEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1, 0]))
    np.testing.assert_array_equal(info["action_applied"], [1.0, 0.0])
    _, _, _, _, info = env.step(np.array([0.5, 0.1], dtype=np.float32))
    np.testing.assert_array_equal(
        info["action_applied"], np.array([0.5, 0.1], dtype=np.float32).astype(float)
    )


def test_enforce_input_rate_limits_the_change():
    env = gym.make("Overtake-v0", config={"enforce_input_rate": True, "ev_du_max": [5.0, 0.1]})
    env.reset(seed=0)
    applied = []
    for action in ([10.0, 0.2], [10.0, 0.2], [-15.0, -0.2], [-15.0, -0.2], [0.0, 0.0]):
        _, _, _, _, info = env.step(action)
        applied.append(info["action_applied"])
    np.testing.assert_allclose(
        applied, [[5.0, 0.1], [10.0, 0.2], [5.0, 0.1], [0.0, 0.0], [0.0, 0.0]], atol=1e-15
    )
    # The raw action is reported unchanged.
    np.testing.assert_array_equal(info["action_raw"], [0.0, 0.0])


def test_input_rate_not_enforced_by_default():
    env = gym.make("Overtake-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step([10.0, 0.2])
    np.testing.assert_array_equal(info["action_applied"], [10.0, 0.2])


def test_effort_reward_with_zero_bounds_is_finite():
    env = OvertakeEnv(config={"ev_u_min": [0.0, 0.0], "ev_u_max": [0.0, 0.0]})
    env.reset(seed=0)
    _, reward, _, _, info = env.step([5.0, 0.1])
    assert np.isfinite(reward) and info["rewards"]["effort"] == 0.0
