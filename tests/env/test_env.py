"""``Overtake-v0``: API conformance, determinism, episode ends, rewards and config handling."""

import json
import pickle
import random
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import gp_overtake_env
from gp_overtake_env.env import OBS_NAMES, REWARD_TERMS, OvertakeEnv
from gp_overtake_env.scenarios import SCENARIOS

INFO_KEYS = {
    "ev_state",
    "tv_state",
    "collision",
    "off_road",
    "overtaken",
    "rewards",
    "action_raw",
    "action_applied",
}

# Warnings gymnasium's checker gives for the *physical* spaces the SPEC prescribes: the action
# is [a, delta] in physical units and the positions are unbounded. Nothing else is allowed.
KNOWN_GYM_WARNINGS = (
    "For Box action spaces, we recommend using a symmetric and normalized space",
    "A Box observation space minimum value is -infinity",
    "A Box observation space maximum value is infinity",
)
KNOWN_SB3_WARNINGS = (
    "We recommend you to use a symmetric and normalized Box action space",
    "Your action space has dtype float64",
)


def _unexpected(caught, known):
    return [str(w.message) for w in caught if not any(k in str(w.message) for k in known)]


# --- API conformance ---------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_gymnasium_check_env(scenario):
    env = gym.make("Overtake-v0", scenario=scenario)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)  # rendering: tests/env/test_rendering.py
    assert _unexpected(caught, KNOWN_GYM_WARNINGS) == []


def test_gymnasium_check_env_with_render_modes():
    env = gym.make("Overtake-v0", scenario="paper")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)  # also re-creates the env in every render mode
    assert _unexpected(caught, KNOWN_GYM_WARNINGS) == []


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_sb3_check_env(scenario):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("Overtake-v0", scenario=scenario)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    assert _unexpected(caught, KNOWN_SB3_WARNINGS) == []


def test_make_by_module_path_in_a_fresh_interpreter():
    code = (
        "import sys, json, gymnasium as gym\n"
        "assert 'gp_overtake_env' not in sys.modules\n"
        "env = gym.make('gp_overtake_env:Overtake-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "obs2, *_ = env.step([0.0, 0.0])\n"
        "print(json.dumps([obs.tolist(), env.spec.max_episode_steps, type(env.unwrapped).__name__]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    obs, limit, name = json.loads(out.stdout.strip().splitlines()[-1])
    assert obs == [0.0, 0.0, 0.0, 60.0, 80.0, 50.0, -2.5, 0.0]
    assert limit == 150 and name == "OvertakeEnv"


def test_paper_initial_observation_is_exact():
    env = gym.make("Overtake-v0", scenario="paper")
    obs, info = env.reset(seed=123)
    assert obs.dtype == np.float64 and obs.shape == (8,) and len(OBS_NAMES) == 8
    np.testing.assert_array_equal(obs, [0.0, 0.0, 0.0, 60.0, 80.0, 50.0, -2.5, 0.0])
    assert set(info) >= INFO_KEYS
    np.testing.assert_array_equal(info["ev_state"], [0, 0, 0, 60])
    np.testing.assert_array_equal(info["tv_state"], [80, 50, -2.5, 0])
    assert set(info["rewards"]) == set(REWARD_TERMS)
    assert not (info["collision"] or info["off_road"] or info["overtaken"])


def test_paper_scenario_is_deterministic_across_seeds():
    a, b = gym.make("Overtake-v0"), gym.make("Overtake-v0")
    a.reset(seed=1)
    b.reset(seed=2)
    for _ in range(30):
        oa, ra, *_ = a.step([1.0, 0.02])
        ob, rb, *_ = b.step([1.0, 0.02])
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


def test_step_info_and_reward_terms():
    env = gym.make("Overtake-v0", scenario="random")
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step([2.0, 0.01])
    assert set(info) >= INFO_KEYS
    assert set(info["rewards"]) == set(REWARD_TERMS)
    assert reward == sum(info["rewards"].values())
    assert all(isinstance(v, float) for v in info["rewards"].values())
    for key in ("collision", "off_road", "overtaken"):
        assert type(info[key]) is bool
    assert type(terminated) is bool and type(truncated) is bool
    np.testing.assert_array_equal(obs[:4], info["ev_state"])
    np.testing.assert_array_equal(obs[4:], info["tv_state"])  # no sensor noise in this preset
    assert info["step"] == 1


# --- determinism ---------------------------------------------------------------------------------
def _rollout(env, seed, steps=200, action_seed=99):
    rng = np.random.default_rng(action_seed)
    low, high = env.action_space.low, env.action_space.high
    obs, info = env.reset(seed=seed)
    record = [("reset", obs, info)]
    for _ in range(steps):
        action = rng.uniform(low, high) * [1.0, 0.3]  # gentle steering: longer episodes
        obs, reward, terminated, truncated, info = env.step(action)
        record.append(("step", obs, reward, terminated, truncated, info))
        if terminated or truncated:
            obs, info = env.reset()
            record.append(("reset", obs, info))
    return record


def _same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("scenario", ["random", "noisy", "multi_blocker", "weaver"])
def test_same_seed_same_rollout_bit_for_bit(scenario):
    a = _rollout(gym.make("Overtake-v0", scenario=scenario), seed=7)
    b = _rollout(gym.make("Overtake-v0", scenario=scenario), seed=7)
    assert sum(r[0] == "reset" for r in a) >= 3  # auto-reset happened
    assert _same(a, b)


@pytest.mark.parametrize("scenario", ["random", "noisy"])
def test_different_seeds_differ(scenario):
    a = _rollout(gym.make("Overtake-v0", scenario=scenario), seed=7, steps=5)
    b = _rollout(gym.make("Overtake-v0", scenario=scenario), seed=8, steps=5)
    assert not np.array_equal(a[0][1], b[0][1])
    assert not _same(a, b)


def test_noise_is_seeded_and_only_on_the_tv():
    env = gym.make("Overtake-v0", scenario="paper", config={"sensor_noise_std": [0.0, 0.0, 0.5, 0.0]})
    obs, info = env.reset(seed=3)
    diffs = []
    for _ in range(100):
        obs, _, terminated, _, info = env.step([0.0, 0.0])
        np.testing.assert_array_equal(obs[:4], info["ev_state"])
        diffs.append(obs[4:] - info["tv_state"])
        if terminated:
            break
    diffs = np.array(diffs)
    assert np.all(diffs[:, [0, 1, 3]] == 0.0)
    assert 0.35 < diffs[:, 2].std() < 0.65


def test_noisy_preset_noise_level():
    env = gym.make("Overtake-v0", scenario="noisy")
    env.reset(seed=0)
    diffs = []
    while len(diffs) < 400:
        obs, _, terminated, truncated, info = env.step([0.0, 0.0])
        diffs.append(obs[4:] - info["tv_state"])
        if terminated or truncated:
            env.reset()
    assert np.allclose(np.std(diffs, axis=0), 0.2, atol=0.03)


def test_pickle_mid_episode_reproduces_the_rest():
    env = gym.make("Overtake-v0", scenario="noisy")
    rng = np.random.default_rng(5)
    env.reset(seed=11)
    for _ in range(7):
        env.step(rng.uniform(env.action_space.low, env.action_space.high) * [1.0, 0.2])
    clone = pickle.loads(pickle.dumps(env))
    actions = rng.uniform(env.action_space.low, env.action_space.high, size=(300, 2)) * [1.0, 0.2]
    resets = 0
    for action in actions:
        ra = env.step(action)
        rb = clone.step(action)
        assert _same(ra, rb)
        if ra[2] or ra[3]:
            resets += 1
            assert _same(env.reset(), clone.reset())
    assert resets >= 2


def test_no_global_rng_use():
    def run():
        return _rollout(gym.make("Overtake-v0", scenario="noisy"), seed=4, steps=100)

    np.random.seed(1)
    random.seed(1)
    a = run()
    np.random.seed(2)
    random.seed(2)
    before_np, before_py = np.random.get_state(), random.getstate()
    b = run()
    assert _same(a, b)
    after_np = np.random.get_state()
    assert random.getstate() == before_py
    assert (
        before_np[0] == after_np[0]
        and np.array_equal(before_np[1], after_np[1])
        and before_np[2:] == after_np[2:]
    )


# --- vectorised -----------------------------------------------------------------------------------
def test_make_vec_sync_matches_single_envs():
    vec = gym.make_vec("Overtake-v0", num_envs=2, vectorization_mode="sync", scenario="random")
    singles = [gym.make("Overtake-v0", scenario="random") for _ in range(2)]
    obs, _ = vec.reset(seed=10)
    assert obs.shape == (2, 8)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=10 + i)[0])
    actions = np.array([[1.0, 0.01], [-2.0, -0.01]])
    for _ in range(3):
        obs, rewards, term, trunc, _ = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, *_ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r
    vec.close()


def test_make_vec_async_runs():
    vec = gym.make_vec("Overtake-v0", num_envs=2, vectorization_mode="async", scenario="random")
    try:
        obs, _ = vec.reset(seed=3)
        assert obs.shape == (2, 8) and np.all(np.isfinite(obs))
        for _ in range(3):
            obs, rewards, *_ = vec.step(np.zeros((2, 2)))
        assert obs.shape == (2, 8) and rewards.shape == (2,)
    finally:
        vec.close()


# --- episode ends ---------------------------------------------------------------------------------
def _run_until_done(env, action, limit=300):
    for _ in range(limit):
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return obs, reward, terminated, truncated, info
    raise AssertionError("episode did not end")


def _only_terminal_term(info, term):
    for name in ("collision", "off_road", "overtake"):
        if name != term:
            assert info["rewards"][name] == 0.0


def test_scripted_crash_terminates_with_collision():
    env = gym.make("Overtake-v0", config={"tv_behavior": "passive", "tv_init": [40.0, 40.0, 0.5, 0.0]})
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = _run_until_done(env, [0.0, 0.0])
    assert terminated and not truncated and info["collision"]
    assert not info["off_road"] and not info["overtaken"]
    assert info["rewards"]["collision"] == -100.0
    _only_terminal_term(info, "collision")
    assert reward < -99.0 and reward == sum(info["rewards"].values())


def test_driving_off_the_road_terminates_with_off_road():
    env = gym.make("Overtake-v0", config={"tv_behavior": "passive", "tv_init": [300.0, 60.0, -4.0, 0.0]})
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = _run_until_done(env, [0.0, 0.05])
    assert terminated and info["off_road"] and not info["collision"]
    assert abs(info["ev_state"][1]) > 5.0
    assert info["rewards"]["off_road"] == -100.0
    _only_terminal_term(info, "off_road")


def test_passing_terminates_with_overtaken():
    cfg = {"tv_behavior": "passive", "tv_init": [30.0, 30.0, -3.0, 0.0], "ev_init": [0.0, 1.0, 0.0, 60.0]}
    env = gym.make("Overtake-v0", config=cfg)
    env.reset(seed=0)
    gaps = []
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step([0.0, 0.0])
        gaps.append(info["ev_state"][0] - info["tv_state"][0])
        if terminated:
            break
    assert terminated and info["overtaken"] and not info["collision"] and not info["off_road"]
    assert gaps[-1] >= 5.0 > gaps[-2]
    assert info["rewards"]["overtake"] == 100.0
    _only_terminal_term(info, "overtake")


def test_truncation_at_150_steps():
    cfg = {"tv_behavior": "passive", "tv_init": [20.0, 80.0, 0.0, 0.0], "ev_init": [0.0, 0.0, 0.0, 50.0]}
    env = gym.make("Overtake-v0", config=cfg)
    env.reset(seed=0)
    for k in range(1, 151):
        _, _, terminated, truncated, info = env.step([0.0, 0.0])
        assert not terminated
        assert truncated == (k == 150)
    assert info["step"] == 150 == gp_overtake_env.MAX_EPISODE_STEPS


def test_drive_through_at_high_closing_speed_is_a_collision():
    """At ~70 m/s closing speed the EV jumps 14 m per step: it must not pass *through* the TV."""
    cfg = {"tv_behavior": "passive", "tv_init": [8.0, 40.0, 0.0, 0.0], "ev_init": [0.0, 0.0, 0.0, 110.0]}
    env = gym.make("Overtake-v0", config=cfg)
    env.reset(seed=0)
    obs, reward, terminated, _, info = env.step([0.0, 0.0])
    assert obs[0] - obs[4] > 5.0  # the end poses do not overlap ...
    assert terminated and info["collision"]  # ... but it went through the TV
    assert info["rewards"]["collision"] == -100.0


def test_disabled_termination_keeps_running():
    cfg = {"tv_behavior": "passive", "tv_init": [40.0, 40.0, 0.0, 0.0], "terminate_on_collision": False}
    env = gym.make("Overtake-v0", config=cfg)
    env.reset(seed=0)
    flags = []
    for _ in range(30):
        _, _, terminated, _, info = env.step([0.0, 0.0])
        flags.append(info["collision"])
        assert not terminated or info["overtaken"]
        if terminated:
            break
    assert any(flags)


def test_progress_reward_is_the_gap_closed():
    env = gym.make("Overtake-v0")
    _, info0 = env.reset(seed=0)
    _, _, _, _, info = env.step([0.0, 0.0])
    closed = (info["ev_state"][0] - info["tv_state"][0]) - (info0["ev_state"][0] - info0["tv_state"][0])
    assert closed == pytest.approx(2.0, abs=0.05)  # 60 vs 50 m/s for 0.2 s
    assert info["rewards"]["progress"] == pytest.approx(0.1 * closed, rel=1e-12)
    assert info["rewards"]["effort"] == 0.0


def test_step_before_reset_raises_reset_needed():
    with pytest.raises(ResetNeeded):
        OvertakeEnv().step([0.0, 0.0])
    with pytest.raises(ResetNeeded):
        gym.make("Overtake-v0").step([0.0, 0.0])


# --- scenarios and config ----------------------------------------------------------------------------
def test_randomised_preset_draws_seeded_starts():
    env = gym.make("Overtake-v0", scenario="random")
    starts = {tuple(env.reset(seed=s)[0]) for s in range(20)}
    assert len(starts) == 20
    for start in starts:
        s, d, phi, v, x, vx, y, vy = start
        assert -1.5 <= d <= 1.5 and 55 <= v <= 65 and 40 <= x <= 110 and 40 <= vx <= 54 and -4 <= y <= 4


def test_user_overrides_beat_the_randomised_draws():
    tv = [70.0, 45.0, 2.0, 0.0]
    env = gym.make("Overtake-v0", scenario="multi_blocker", config={"tv_init": tv, "tv_max_switches": 7})
    evs = set()
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[4:], tv)
        assert env.unwrapped.config.tv_max_switches == 7
        evs.add(tuple(obs[:4]))
    assert len(evs) == 10  # the fields the user did not set are still drawn


def test_user_override_of_scenario_behaviour():
    env = gym.make("Overtake-v0", scenario="weaver", config={"tv_behavior": "passive"})
    env.reset(seed=0)
    assert env.unwrapped.config.tv_behavior == "passive"


def test_every_scenario_sets_its_behaviour():
    expected = {
        "paper": "paper_blocker",
        "random": "paper_blocker",
        "blocking": "paper_blocker",
        "noisy": "paper_blocker",
        "circuit": "circuit_blocker",
        "train": "multi_blocker",  # the traffic presets' shared default; mixed_traffic draws each one's
        "mixed_traffic": "multi_blocker",
        "circuit_train": "circuit_blocker",
    }
    for name in SCENARIOS:
        env = gym.make("Overtake-v0", scenario=name)
        env.reset(seed=0)
        assert env.unwrapped.config.tv_behavior == expected.get(name, name)
    assert gym.make("Overtake-v0", scenario="noisy").unwrapped.config.sensor_noise_std == 0.2


def test_unknown_scenario_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown scenario") as exc:
        gym.make("Overtake-v0", scenario="papr")
    for name in SCENARIOS:
        assert name in str(exc.value)


def test_config_errors_at_make():
    with pytest.raises(ValueError, match="ev_inti"):
        gym.make("Overtake-v0", config={"ev_inti": [0, 0, 0, 60]})
    with pytest.raises(ValueError, match="tv_init"):
        gym.make("Overtake-v0", config={"tv_init": [80, 50, -2.5]})
    with pytest.raises(ValueError, match="reward"):
        gym.make("Overtake-v0", config={"reward": {"speeed": 1.0}})
    with pytest.raises(ValueError, match="mapping"):
        gym.make("Overtake-v0", config=[("dt", 0.1)])


@pytest.mark.filterwarnings("ignore:.*render_mode='ascii'")
def test_unknown_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("Overtake-v0", render_mode="ascii")


def test_config_object_is_accepted():
    """Its non-default fields count as the user's: they beat the preset's draws."""
    cfg = gp_overtake_env.OvertakeConfig(tv_init=(60.0, 45.0, 1.0, 0.0))
    env = gym.make("Overtake-v0", scenario="passive", config=cfg)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[4:], [60.0, 45.0, 1.0, 0.0])
    assert env.unwrapped.config.tv_behavior == "passive"


def test_action_space_follows_the_config():
    env = gym.make("Overtake-v0", config={"ev_u_min": [-5.0, -0.1], "ev_u_max": [3.0, 0.1]})
    np.testing.assert_array_equal(env.action_space.low, [-5.0, -0.1])
    np.testing.assert_array_equal(env.action_space.high, [3.0, 0.1])
    assert env.action_space.dtype == np.float64
