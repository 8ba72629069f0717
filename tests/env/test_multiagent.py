"""The PettingZoo ParallelEnv (gp_overtake_env.multiagent): PettingZoo's own API and seed tests, the
single-agent episode bit for bit under the opponents' own policies, the defender rewards, bad input."""

from __future__ import annotations

import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import data_equivalence

pytest.importorskip("pettingzoo")
with warnings.catch_warnings():  # pettingzoo.test imports its example envs by the deprecated API
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import parallel_api_test, parallel_seed_test

import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from gp_overtake_env import docs  # noqa: E402
from gp_overtake_env.errors import ConfigError  # noqa: E402
from gp_overtake_env.multiagent import DEFENDER_TERMS, DefenderReward, parallel_env  # noqa: E402
from gp_overtake_env.traffic import opponent_observation  # noqa: E402

FREE = {"terminate_on_collision": False, "terminate_on_off_road": False, "terminate_on_overtake": False}
OPTIONS_WARNING = "ignores reset options"


def _drive(obs, side):
    """A simple EV driver: hold 70 m/s, steer to ``d = 3.8 side`` (passes a TV on the other side)."""
    _, d, phi, v = obs[:4]
    return np.array(
        [np.clip(0.5 * (70.0 - v), -15.0, 10.0), np.clip(0.004 * (3.8 * side - d) - 0.15 * phi, -0.2, 0.2)]
    )


def _own_policies(env, info):
    """Each TV agent's action: what the core's own opponent policy does on its true observation."""
    ev_state, tv_states = info["ev_state"], info["tv_states"]
    return {
        f"tv_{i}": env.core.traffic.policies[i].act(opponent_observation(ev_state, tv_states, i))
        for i in range(env.opponent_count)
    }


def _passive(env):
    return {f"tv_{i}": np.zeros(2) for i in range(env.opponent_count)}


def _episode(env, seed, ev_policy, tv_policy):
    """(ev observations, rewards per agent, infos) of one episode until no agent is left."""
    obs, infos = env.reset(seed=seed)
    observations, rewards, all_infos = [obs["ev"]], [], [infos]
    while env.agents:
        actions = {"ev": ev_policy(obs["ev"]), **tv_policy(env, infos["ev"])}
        obs, rew, term, trunc, infos = env.step(actions)
        observations.append(obs["ev"])
        rewards.append(rew)
        all_infos.append(infos)
        assert set(term.values()) | set(trunc.values()) <= {True, False}
    return observations, rewards, all_infos


# --- PettingZoo's own tests ----------------------------------------------------------------------
@pytest.mark.parametrize("scenario", ["paper", "train", "circuit_train"])
def test_parallel_api_test_passes(scenario):
    env = parallel_env(scenario=scenario)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=200)
    # The API test reports a broken contract (an agent missing from a dict, ...) as a warning.
    problems = [str(w.message) for w in caught if OPTIONS_WARNING not in str(w.message)]
    assert not problems, problems


@pytest.mark.parametrize("scenario", ["paper", "train", "noisy", "mixed_traffic"])
def test_parallel_seed_test_passes(scenario):
    parallel_seed_test(
        lambda: parallel_env(scenario=scenario, config=FREE, max_episode_steps=40), num_cycles=40
    )


def test_reset_with_a_seed_reproduces_the_episode_bit_for_bit():
    env = parallel_env(scenario="noisy", config=FREE, max_episode_steps=60)
    for agent in env.possible_agents:
        env.action_space(agent).seed(0)
    actions = [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(60)]
    runs = []
    for _ in range(2):
        out = [env.reset(seed=7)]
        out += [env.step(a) for a in actions]
        runs.append(out)
        env.reset(seed=8)  # another episode in between
    for first, second in zip(*runs, strict=True):
        for a, b in zip(first, second, strict=True):
            assert data_equivalence(a, b)


# --- the single-agent episode --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("scenario", "config", "seed", "side"),
    [
        ("paper", {}, 0, 1),
        ("paper", {}, 1, -1),  # the EV overtakes
        ("paper", FREE, 0, 1),  # runs to the step limit
        ("train", {}, 2, 1),
        ("train", {}, 5, -1),
        ("train", FREE, 3, 1),  # all three passed, then the step limit
    ],
)
def test_own_policies_as_agents_give_the_single_agent_episode(scenario, config, seed, side):
    single = gym.make("Overtake-v0", scenario=scenario, config=config)
    obs, _ = single.reset(seed=seed)
    expected_obs, expected = [obs], []
    done = False
    while not done:
        obs, reward, term, trunc, info = single.step(_drive(obs, side))
        expected_obs.append(obs)
        expected.append((reward, term, trunc, info["tv_actions"], info["overtaken_count"]))
        done = term or trunc

    multi = parallel_env(scenario=scenario, config=config)
    observations, rewards, infos = _episode(multi, seed, lambda o: _drive(o, side), _own_policies)
    assert len(observations) == len(expected_obs)
    for got, want in zip(observations, expected_obs, strict=True):
        np.testing.assert_array_equal(got, want)
    for rew, inf, (reward, *_, tv_actions, passed) in zip(rewards, infos[1:], expected, strict=True):
        assert rew["ev"] == reward
        np.testing.assert_array_equal(inf["ev"]["tv_actions"], tv_actions)
        assert inf["ev"]["overtaken_count"] == passed
    assert infos[-1]["ev"]["step"] == len(expected)
    if config:
        assert len(expected) == 150 and expected[-1][2]  # truncated by the registered limit


def test_tv_observations_are_the_opponent_observations():
    env = parallel_env(scenario="train")
    obs, infos = env.reset(seed=4)
    obs, *_, infos = env.step({"ev": np.array([1.0, 0.01]), **_passive(env)})
    ev_state, tv_states = infos["ev"]["ev_state"], infos["ev"]["tv_states"]
    for i in range(3):
        np.testing.assert_array_equal(obs[f"tv_{i}"], opponent_observation(ev_state, tv_states, i))
        np.testing.assert_array_equal(obs[f"tv_{i}"][4:8], infos[f"tv_{i}"]["tv_state"])
        assert env.observation_space(f"tv_{i}").contains(obs[f"tv_{i}"])
    np.testing.assert_array_equal(env.state(), np.concatenate([ev_state, tv_states.ravel()]))
    assert env.state_space.contains(env.state())


# --- defender rewards ----------------------------------------------------------------------------
def test_a_passed_tv_pays_the_passing_penalty_exactly_once():
    weights = DefenderReward()
    env = parallel_env(scenario="train", config={"terminate_on_overtake": False}, max_episode_steps=80)
    _, rewards, infos = _episode(env, 3, lambda o: _drive(o, 1), lambda e, _: _passive(e))
    assert infos[-1]["ev"]["overtaken_count"] == 3 and not infos[-1]["ev"]["collision"]
    for i in range(3):
        name = f"tv_{i}"
        terms = [inf[name]["rewards"] for inf in infos[1:]]
        passing = [t["passed"] for t in terms]
        assert passing.count(-weights.passed) == 1 and passing.count(0.0) == len(passing) - 1
        first = passing.index(-weights.passed)
        assert infos[1 + first][name]["passed"] and not infos[first][name]["passed"]
        behind = sum(not inf[name]["passed"] for inf in infos[1:])
        assert behind == first  # held until passed, and the EV stays ahead
        assert sum(r[name] for r in rewards) == pytest.approx(behind * weights.hold - weights.passed)
        assert all(t["collision"] == 0.0 for t in terms)
        for r, t in zip(rewards, terms, strict=True):
            assert r[name] == sum(t[k] for k in DEFENDER_TERMS)


def _crash_env(**kwargs):
    """The EV 30 m behind tv_0 in its lane and 20 m/s faster; tv_1 far ahead on the other side."""
    opponents = [
        {"init": [30.0, 40.0, 0.0, 0.0], "behavior": "passive"},
        {"init": [90.0, 40.0, 4.0, 0.0], "behavior": "passive"},
    ]
    config = {"ev_init": [0.0, 0.0, 0.0, 60.0], "opponents": opponents, **kwargs}
    return parallel_env(config=config, defender_reward={"collision": 50.0, "hold": 1.0})


def test_a_collision_penalises_the_tv_hit_only():
    env = _crash_env()
    _, rewards, infos = _episode(env, 0, lambda o: np.array([0.0, 0.0]), lambda e, _: _passive(e))
    last = infos[-1]
    assert last["ev"]["collided_with"] == (0,)
    assert last["tv_0"]["collision"] and not last["tv_1"]["collision"]
    assert last["tv_0"]["rewards"] == {"hold": 1.0, "passed": 0.0, "collision": -50.0}
    assert rewards[-1] == {"ev": rewards[-1]["ev"], "tv_0": -49.0, "tv_1": 1.0}
    assert all(inf["tv_0"]["rewards"]["collision"] == 0.0 for inf in infos[:-1])


def test_a_collision_is_penalised_once_when_the_episode_runs_on():
    env = _crash_env(terminate_on_collision=False)
    _, rewards, infos = _episode(env, 0, lambda o: np.zeros(2), lambda e, _: _passive(e))
    hits = [0 in inf["ev"]["collided_with"] for inf in infos[1:]]
    assert sum(hits) >= 1
    penalties = [inf["tv_0"]["rewards"]["collision"] for inf in infos[1:]]
    assert penalties.count(-50.0) == 1 and penalties.index(-50.0) == hits.index(True)


def test_defender_weights_are_documented_and_checked():
    assert set(docs.field_docs(DefenderReward)) == set(DEFENDER_TERMS)
    assert DefenderReward.coerce({"hold": 2}) == DefenderReward(hold=2.0)
    w = DefenderReward()
    assert w.collision > w.passed + w.hold * 150  # a crash never pays better than being passed
    for bad in ({"hold": -1.0}, {"passed": float("nan")}, {"speed": 1.0}, {"collision": "a"}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            DefenderReward.coerce(bad)


# --- episode end, spaces, bad input --------------------------------------------------------------
def test_truncation_ends_every_agent_and_step_then_needs_a_reset():
    env = parallel_env(scenario="train", config=FREE, max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        assert env.agents == ["ev", "tv_0", "tv_1", "tv_2"]
        _, _, term, trunc, _ = env.step({"ev": np.zeros(2), **_passive(env)})
    assert env.agents == []
    assert all(trunc.values()) and not any(term.values()) and set(trunc) == set(env.possible_agents)
    with pytest.raises(ResetNeeded):
        env.step({})
    env.reset()
    assert env.agents == env.possible_agents


def test_termination_ends_every_agent():
    env = _crash_env()
    env.reset(seed=0)
    term = {}
    while env.agents:
        _, _, term, trunc, _ = env.step({"ev": np.zeros(2), **_passive(env)})
    assert all(term.values()) and not any(trunc.values()) and set(term) == {"ev", "tv_0", "tv_1"}


def test_spaces_are_cached_and_follow_each_opponents_bounds():
    opponents = [{"init": [40.0, 50.0, 2.0, 0.0]}, {"init": [80.0, 50.0, -2.0, 0.0], "u_max": [5.0, 0.3]}]
    env = parallel_env(config={"opponents": opponents})
    assert env.possible_agents == ["ev", "tv_0", "tv_1"]
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
    assert env.action_space("ev") is env.core.action_space
    assert env.observation_space("ev") is env.core.observation_space
    np.testing.assert_array_equal(env.action_space("tv_0").high, [10.0, 0.4])
    np.testing.assert_array_equal(env.action_space("tv_1").high, [5.0, 0.3])
    assert env.observation_space("tv_1").shape == (12,) and env.state_space.shape == (12,)
    assert env.metadata["name"] == "overtake_v0" and env.metadata["is_parallelizable"]


@pytest.mark.parametrize("bad", ["missing", "nan", "inf", "shape", "extra"])
@pytest.mark.parametrize("agent", ["ev", "tv_1"])
def test_a_bad_action_raises_naming_the_agent(bad, agent):
    env = parallel_env(scenario="train")
    env.reset(seed=0)
    actions = {"ev": np.zeros(2), **_passive(env)}
    if bad == "missing":
        del actions[agent]
    elif bad == "extra":
        actions = {**actions, f"{agent}_bis": np.zeros(2)}
    else:
        actions[agent] = {"nan": [np.nan, 0.0], "inf": [0.0, np.inf], "shape": [0.0, 0.0, 0.0]}[bad]
    with pytest.raises(ValueError, match=f"'?{agent}"):
        env.step(actions)
    *_, infos = env.step({"ev": np.zeros(2), **_passive(env)})
    assert infos["ev"]["step"] == 1  # the rejected step moved nothing


def test_reset_options_are_ignored_with_a_warning():
    env = parallel_env()
    with pytest.warns(UserWarning, match=OPTIONS_WARNING):
        env.reset(seed=0, options={"speed": 1})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0, options={})
    with pytest.raises(ConfigError, match="options"):
        env.reset(options=3)


@pytest.mark.parametrize("steps", [0, -1, 2.5, True])
def test_max_episode_steps_must_be_a_positive_int(steps):
    with pytest.raises(ValueError, match="max_episode_steps"):
        parallel_env(max_episode_steps=steps)


def test_render_delegates_to_the_core():
    pytest.importorskip("highway_env")
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    env = parallel_env(scenario="train", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3
    assert env.metadata["render_fps"] == 5
    env.close()
    assert env.core._renderer is None
