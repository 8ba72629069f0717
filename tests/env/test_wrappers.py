"""RL views: the relative, normalised observation and ``make_rl_env``."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.wrappers import (
    FEATURE_LIMIT,
    FEATURE_NAMES,
    RelativeObservation,
    make_rl_env,
    observation_size,
    relative_observation,
    traffic_observation,
)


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


# --- the road features of track_preview (circuits) -------------------------------------------------
def test_track_preview_adds_the_road_features_of_the_episodes_own_track():
    from gp_overtake_env import tracks
    from gp_overtake_env.wrappers import KAPPA_SCALE, PREVIEW_SPACING, TRACK_FEATURE_NAMES

    env = make_rl_env("circuit", track_preview=12)
    assert env.observation_space.shape == (len(FEATURE_NAMES) + len(TRACK_FEATURE_NAMES) + 12,)
    seen_tracks, corners = set(), 0
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        cfg = env.unwrapped.config
        road = tracks.load(cfg.track)
        seen_tracks.add(cfg.track)
        for _ in range(30):
            raw = env.unwrapped._observe()  # the physical state the features were made of
            s, d, v = raw[0], raw[1], raw[3]
            wl, wr = road.widths_at(s)
            room_left, room_right, margin = obs[8:11]
            assert room_left == pytest.approx((wl - cfg.veh_width / 2 - d) / cfg.d_max, abs=1e-5)
            assert room_right == pytest.approx((wr - cfg.veh_width / 2 + d) / cfg.d_max, abs=1e-5)
            assert margin * 10 + 60.0 >= v - 1e-3  # the grip speed never exceeds ev_v_ref
            kappa = KAPPA_SCALE * road.curvature(s + PREVIEW_SPACING * np.arange(1, 13))
            np.testing.assert_allclose(obs[11:], kappa, atol=1e-5)
            corners += int(np.abs(obs[11:]).max() > 0.5)
            assert env.observation_space.contains(obs)
            obs, _, term, trunc, _ = env.step(np.array([0.0, 0.0], dtype=np.float32))
            if term or trunc:
                break
    assert len(seen_tracks) > 1 and corners > 0  # drawn circuits, and some corner in sight


def test_grip_speed_margin_is_positive_too_fast_into_a_corner():
    from gp_overtake_env import tracks
    from gp_overtake_env.wrappers import track_features

    cfg = OvertakeConfig.from_dict({"track": "Monza", "ev_a_lat_max": 15.0})
    road = tracks.load("Monza")
    kappa = np.abs(road.curvature(road.s_grid))
    s_corner = float(road.s_grid[int(np.argmax(kappa))])  # the tightest corner: ~sqrt(15 |κ|^-1) m/s
    fast = track_features(np.array([s_corner, 0.0, 0.0, 55.0, 0, 0, 0, 0]), cfg, 3)
    slow = track_features(np.array([s_corner, 0.0, 0.0, 5.0, 0, 0, 0, 0]), cfg, 3)
    assert fast[2] > 1.0 and slow[2] < 0.0
    straight = track_features(np.array([0.0, 1.0, 0.0, 55.0, 0, 0, 0, 0]), OvertakeConfig(), 3)
    np.testing.assert_allclose(straight, [(6 - 1 - 1) / 5, (6 - 1 + 1) / 5, -0.5, 0, 0, 0], atol=1e-6)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3"])
def test_track_preview_rejects_what_is_no_count(bad):
    with pytest.raises(ValueError, match="track_preview"):
        RelativeObservation(gym.make("Overtake-v0"), track_preview=bad)


def test_track_preview_env_passes_the_checkers_and_recreates_from_its_spec():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make_rl_env("circuit", track_preview=4, max_episode_steps=300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)
        sb3_check_env(env)
    again = gym.make(env.spec)
    assert again.observation_space == env.observation_space and again.spec.max_episode_steps == 300


# --- several opponents: the slots ---------------------------------------------------------------
def test_opponent_slots_formula_order_and_empty_slots():
    cfg = OvertakeConfig()
    # EV at s = 100; opponents at x = 160 (ahead), 85 (passed) and 110 (ahead): nearest first would be
    # 110, 85, 160; road order is 85, 110, 160
    obs = np.array(
        [100.0, 1.0, 0.1, 58.0, 160.0, 50.0, -2.5, 0.4, 85.0, 55.0, 2.0, 0.0, 110.0, 52.0, 0.5, -0.2]
    )
    out = traffic_observation(obs, cfg, 3, 4)
    assert out.dtype == np.float32 and out.shape == (3 + 6 * 4,)
    np.testing.assert_allclose(out[:3], [-2.0 / 10, 1.0 / 5, 0.1 / 0.2], rtol=1e-6)
    slots = out[3:].reshape(4, 6)
    np.testing.assert_allclose(slots[0], [-15 / 50, -3 / 10, 2 / 5, 1 / 5, 0.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(slots[1], [10 / 50, -6 / 10, 0.5 / 5, -0.5 / 5, -0.1, 1.0], rtol=1e-6)
    np.testing.assert_allclose(slots[2], [60 / 50, -8 / 10, -2.5 / 5, -3.5 / 5, 0.2, 1.0], rtol=1e-6)
    np.testing.assert_array_equal(slots[3], [FEATURE_LIMIT, 0, 0, 0, 0, 0])  # empty: far ahead, absent
    # fewer slots than opponents: the nearest along the road (|x - s|: 110 and 85), in road order
    two = traffic_observation(obs, cfg, 3, 2)[3:].reshape(2, 6)
    np.testing.assert_array_equal(two, slots[:2])
    np.testing.assert_array_equal(traffic_observation(obs, cfg, 3, 1)[3:], slots[1])  # 110 is the nearest
    # translation along the road changes nothing
    moved = obs.copy()
    moved[[0, 4, 8, 12]] += 1234.5
    np.testing.assert_allclose(traffic_observation(moved, cfg, 3, 4), out, atol=1e-5)


def test_opponent_slots_env_shows_every_car_and_passes_the_checkers():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make_rl_env("train", opponent_slots=4, max_episode_steps=300)
    assert env.observation_space.shape == (27,)
    obs, _ = env.reset(seed=5)
    raw = env.unwrapped._observe()
    np.testing.assert_array_equal(obs, traffic_observation(raw, env.unwrapped.config, 3, 4))
    present = obs[3:].reshape(4, 6)[:, 5]
    np.testing.assert_array_equal(present, [1, 1, 1, 0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)
        sb3_check_env(env)
    again = gym.make(env.spec)
    assert again.observation_space == env.observation_space
    # one opponent in slots, with the road features after them
    circuit = make_rl_env("circuit", track_preview=3, opponent_slots=1)
    assert circuit.observation_space.shape == (3 + 6 + 3 + 3,) == (observation_size(3, 1),)
    assert circuit.reset(seed=0)[0].shape == (15,)


def test_the_one_opponent_view_refuses_several_and_bad_slot_counts_are_rejected():
    with pytest.raises(ValueError, match="3 opponents.*opponent_slots=3"):
        make_rl_env("train")
    for bad in (-1, 5, 1.0, True, "2"):
        with pytest.raises(ValueError, match="opponent_slots"):
            RelativeObservation(gym.make("Overtake-v0"), opponent_slots=bad)
    with pytest.raises(ValueError, match="2 opponent"):
        traffic_observation(np.zeros(8), OvertakeConfig(), 2, 4)


def test_the_envs_own_curvature_preview_is_refused_naming_track_preview():
    # 0.12.6: an 8 + K observation failed deep inside with "too many values to unpack"
    with pytest.raises(ValueError, match="track_preview=3.*obs_curvature_preview=3"):
        make_rl_env("circuit", config={"obs_curvature_preview": 3})
    env = make_rl_env("circuit", track_preview=3)  # the view's own preview
    assert env.reset(seed=0)[0].shape == (observation_size(3),)


def test_numpy_integers_are_counts_and_bad_counts_are_refused_everywhere():
    # 0.12.6: np.int64 (from np.arange) was refused, while observation_size took -1, 2.5 and True
    env = make_rl_env("circuit", track_preview=np.int64(2), opponent_slots=0)
    assert env.reset(seed=0)[0].shape == (observation_size(2),)
    for bad in ((0, -1), (2.5, 0), (True, 0)):
        with pytest.raises(ValueError, match="track_preview|opponent_slots"):
            observation_size(*bad)
    with pytest.raises(ValueError, match="needs the 8-entry one-opponent observation, got 3"):
        relative_observation(np.zeros(3), OvertakeConfig())
