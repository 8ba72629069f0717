"""The one interface, checked on every registered agent: the same errors for the same misuse."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401
from gp_overtake_env.wrappers import make_rl_env

ALL = sorted(agents.AGENTS)


@pytest.mark.parametrize("name", ALL)
def test_act_before_reset_is_a_runtime_error(name):
    env = gym.make("Overtake-v0", scenario="paper")
    obs, info = env.reset(seed=0)
    agent = agents.make(name, env)
    with pytest.raises(RuntimeError, match="reset"):
        agent.act(obs, info)


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize(
    "bad", [np.full(8, np.nan), np.r_[np.zeros(7), np.inf], np.zeros(4), np.zeros((1, 8))]
)
def test_a_bad_observation_is_a_value_error_naming_it(name, bad):
    env = gym.make("Overtake-v0", scenario="paper")
    obs, info = env.reset(seed=0)
    agent = agents.make(name, env)
    agent.reset(seed=0)
    with pytest.raises(ValueError, match="observation"):
        agent.act(bad, info)
    assert np.all(np.isfinite(agent.act(obs, info))), "a good observation still works afterwards"


@pytest.mark.parametrize("name", ALL)
def test_an_env_with_other_spaces_is_refused(name):
    with pytest.raises(agents.AgentError, match="physical"):
        agents.make(name, make_rl_env("paper"))


def test_the_errors_are_value_errors_of_the_projects_own_type():
    from gp_overtake_env.errors import OvertakeError

    for cls in (agents.UnknownAgentError, agents.AgentOptionError):
        assert issubclass(cls, ValueError) and issubclass(cls, OvertakeError)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_loading_a_model_leaves_torchs_global_rng_alone(algo):
    torch = pytest.importorskip("torch")
    from agents.sb3 import default_model_path, load_model

    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    load_model(algo, default_model_path(algo))
    assert torch.equal(torch.rand(3), expected)


@pytest.mark.parametrize("bad", [0, -5, 2.5, True, "10"])
def test_run_episode_refuses_a_step_limit_that_is_no_positive_int(bad):
    # 0.12.6: max_steps=0 ran the env's 150 steps, -5 ran none and reported a timeout
    env = gym.make("Overtake-v0")
    with pytest.raises(ValueError, match="max_steps must be a positive int"):
        agents.run_episode(env, agents.make("idle", env), seed=0, max_steps=bad)
    assert agents.run_episode(env, agents.make("idle", env), seed=0, max_steps=3).steps == 3


@pytest.mark.parametrize("name", ["rule", "idle", "mpc"])
def test_the_envs_curvature_preview_is_dropped_by_every_agent(name):
    # 0.12.6: every agent refused the (8 + P,) observation of obs_curvature_preview=P at its first act
    actions = []
    for preview in (0, 3):
        env = gym.make(
            "Overtake-v0", scenario="circuit", config={"obs_curvature_preview": preview}, max_episode_steps=15
        )
        actions.append(agents.run_episode(env, agents.make(name, env), seed=1).actions)
    assert np.array_equal(actions[0], actions[1])


def test_run_episode_refuses_an_agent_made_for_another_env():
    # 0.12.6: an mpc made for the straight road drove a circuit episode as if it were straight
    agent = agents.make("mpc", gym.make("Overtake-v0", scenario="paper"))
    with pytest.raises(ValueError, match="was made for another env"):
        agents.run_episode(gym.make("Overtake-v0", scenario="circuit"), agent, seed=0)
    env = gym.make("Overtake-v0", scenario="paper", max_episode_steps=3)
    assert (
        agents.run_episode(env, agents.make("mpc", env.unwrapped), seed=0).steps == 3
    )  # the same env, wrapped


def test_numpy_scalars_are_options_like_python_numbers():
    # 0.12.6: horizon=np.int64(8) was "not an integer" (sweeps over np.arange failed)
    env = gym.make("Overtake-v0")
    agent = agents.make("gp_smpc", env, horizon=np.int64(8), n_samples=np.int64(20), beta=np.float64(0.9))
    assert agent.options.qp.horizon == 8 and type(agent.options.qp.horizon) is int
    assert type(agent.options.gp.n_samples) is int and type(agent.options.constraints.beta) is float
    with pytest.raises(ValueError, match="horizon"):
        agents.make("mpc", env, horizon=np.int64(0))
