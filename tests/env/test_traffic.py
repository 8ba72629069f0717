"""Several opponents: one entry is the flat config bit for bit, spaces and info, per-opponent events,
and the traffic rules (order keeping, road keeper, no reversing) that no policy can break."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env import policies
from gp_overtake_env.dynamics import ev_advance, tv_advance
from gp_overtake_env.errors import ConfigError, UnknownScenarioError
from gp_overtake_env.geometry import rectangles_overlap, tv_pose
from gp_overtake_env.traffic import SPACING_MARGIN, keep_on_road, keep_order, spacing_margin

FREE = {"terminate_on_collision": False, "terminate_on_off_road": False, "terminate_on_overtake": False}


def _actions(rng, n):
    return [np.array([rng.uniform(-15, 10), rng.uniform(-0.2, 0.2)]) for _ in range(n)]


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    rows = [np.concatenate([obs, info["tv_state"]])]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        rows.append(np.concatenate([obs, info["tv_state"], [r, term, info["collision"], info["overtaken"]]]))
        if term or trunc:
            break
    return rows


@pytest.mark.parametrize("behavior", ["paper_blocker", "multi_blocker", "weaver"])
def test_one_opponents_entry_is_the_flat_config_bit_for_bit(behavior):
    rng = np.random.default_rng(3)
    actions = _actions(rng, 60)
    tv = {"tv_init": (60.0, 45.0, 1.5, 0.0), "tv_behavior": behavior}
    flat = gym.make("Overtake-v0", scenario="noisy", config={**tv, "ev_init": (0.0, -1.0, 0.0, 58.0)})
    entry = {"init": tv["tv_init"], "behavior": behavior}
    listed = gym.make(
        "Overtake-v0", scenario="noisy", config={"opponents": [entry], "ev_init": (0.0, -1.0, 0.0, 58.0)}
    )
    for seed in (0, 1):
        a, b = _rollout(flat, seed, actions), _rollout(listed, seed, actions)
        assert len(a) == len(b)
        for row_a, row_b in zip(a, b, strict=True):
            assert np.array_equal(row_a, row_b)


def _three_passive(**config):
    opponents = [
        {"init": (20.0, 30.0, 4.0, 0.0)},
        {"init": (45.0, 30.0, 0.0, 0.0)},
        {"init": (70.0, 30.0, -4.0, 0.0)},
    ]
    return gym.make(
        "Overtake-v0",
        config={"opponents": opponents, "tv_behavior": "passive", **config},
        max_episode_steps=60,
    )


def test_three_opponents_spaces_info_and_the_overtake_paid_in_thirds():
    env = _three_passive(ev_init=(0.0, -2.0, 0.0, 60.0))
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == obs.shape == (16,)
    assert info["tv_states"].shape == (3, 4) and info["tv_actions"].shape == (3, 2)
    assert np.array_equal(obs[4:], info["tv_states"].reshape(-1))
    counts, overtake_paid = [], []
    for _ in range(60):
        obs, _, term, trunc, info = env.step(np.array([0.0, 0.0]))
        counts.append(info["overtaken_count"])
        overtake_paid.append(info["rewards"]["overtake"])
        assert info["overtaken"] == (info["overtaken_count"] == 3) == all(info["passed"])
        assert info["overtaken_count"] == sum(info["passed"]) and len(info["passed"]) == 3
        if term or trunc:
            break
    assert info["overtaken"] and term and not info["collision"]
    assert counts == sorted(counts) and set(counts) == {0, 1, 2, 3}
    w = env.unwrapped.config.reward.overtake
    assert sum(overtake_paid) == pytest.approx(w)
    assert sorted(p for p in overtake_paid if p)[0] == pytest.approx(w / 3)


def test_collided_with_names_the_opponent_hit_and_collision_is_any():
    env = _three_passive(ev_init=(0.0, 0.0, 0.0, 60.0))  # in line with opponent 1 only
    env.reset(seed=0)
    for _ in range(60):
        _, _, term, _, info = env.step(np.array([0.0, 0.0]))
        if term:
            break
    assert info["collision"] and info["collided_with"] == (1,)
    assert info["overtaken_count"] == 1  # opponent 0 (on the left) was passed first


def test_start_too_close_raises_naming_the_pair():
    opponents = [{"init": (40.0, 45.0, 0.0, 0.0)}, {"init": (50.0, 45.0, 3.0, 0.0)}]
    with pytest.raises(ConfigError, match="opponents 1 and 0 start too close"):
        gym.make("Overtake-v0", config={"opponents": opponents})


@pytest.mark.parametrize("name", ["train", "mixed_traffic", "circuit_train", "train[opponents=2]"])
def test_traffic_presets_pass_the_env_checker(name):
    env = gym.make("Overtake-v0", scenario=name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=2)
    assert obs.shape == env.observation_space.shape == (4 + 4 * env.unwrapped.config.opponent_count,)


def test_opponent_count_is_a_parameter_of_the_traffic_presets_only():
    assert gym.make("Overtake-v0", scenario="train[opponents=2]").observation_space.shape == (12,)
    with pytest.raises(UnknownScenarioError, match="takes no 'opponents' parameter"):
        gym.make("Overtake-v0", scenario="blocking[opponents=2]")
    with pytest.raises(UnknownScenarioError, match="from 1 to 4"):
        gym.make("Overtake-v0", scenario="train[opponents=5]")


@pytest.mark.parametrize("name", ["train", "train[opponents=2]", "circuit_train"])
def test_a_speed_advantage_keeps_a_traffic_presets_opponents(name):
    # 0.12.6: with_speed_advantage built a one-opponent preset, so reset refused the episode's K cars
    scenario = name[:-1] + ",speed_advantage=5]" if name.endswith("]") else name + "[speed_advantage=5]"
    env = gym.make("Overtake-v0", scenario=scenario)
    obs, info = env.reset(seed=1)
    count = env.unwrapped.config.opponent_count
    assert count == (2 if "opponents=2" in name else 3)
    assert obs.shape == env.observation_space.shape == (4 + 4 * count,)
    assert np.allclose(info["tv_states"][:, 1], env.unwrapped.config.ev_v_ref - 5.0)


def test_vector_env_of_a_train():
    envs = gym.make_vec("Overtake-v0", num_envs=2, vectorization_mode="sync", scenario="train")
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 16)
    obs, *_ = envs.step(np.zeros((2, 2)))
    assert obs.shape == (2, 16)
    envs.close()


# --- the rules -----------------------------------------------------------------------------------
class Rammer:
    """Full throttle, steering at the nearest opponent ahead (the front one cruises): order keeping
    must stop it."""

    def reset(self, seed, config):
        self.u_max = config.tv_u_max

    def act(self, observation):
        own, others = observation[4:8], observation[8:].reshape(-1, 4)
        ahead = [o for o in others if o[0] > own[0]]
        if not ahead:  # the front of the train holds its speed and line, the others ram it
            return [0.0, 0.0]
        target = min(ahead, key=lambda o: o[0])[2]
        return [self.u_max[0], math.copysign(self.u_max[1], target - own[2])]


class EdgeSeeker:
    """Full lateral input to the left and full braking: the road keeper and no-reverse must hold it."""

    def reset(self, seed, config):
        self.u_min, self.u_max = config.tv_u_min, config.tv_u_max

    def act(self, observation):
        return [self.u_min[0], self.u_max[1]]


@pytest.fixture(autouse=True)
def _registered():
    policies.register("test_rammer", Rammer, overwrite=True)
    policies.register("test_edge_seeker", EdgeSeeker, overwrite=True)
    yield
    policies.unregister("test_rammer")
    policies.unregister("test_edge_seeker")


def _overlaps(env, tvs):
    road, cfg = env.unwrapped.road, env.unwrapped.config
    poses = [tv_pose(tv) if road is None else road.tv_pose_world(tuple(tv)) for tv in tvs]
    return [
        (i, j)
        for i in range(len(tvs))
        for j in range(i + 1, len(tvs))
        if rectangles_overlap(poses[i], poses[j], cfg.veh_length, cfg.veh_width)
    ]


def _race(scenario, seeds, steps, config=None):
    """Random EV inputs, episodes run on through every event; yields (env, info) per step."""
    env = gym.make(
        "Overtake-v0", scenario=scenario, config={**FREE, **(config or {})}, max_episode_steps=steps
    )
    for seed in seeds:
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        for a in _actions(rng, steps):
            _, _, _, trunc, info = env.step(a)
            yield env, info
            if trunc:
                break


@pytest.mark.parametrize(
    ("scenario", "config"),
    [
        ("train", None),
        ("mixed_traffic", None),
        ("train", {"tv_behavior": "test_rammer"}),
        ("circuit_train", None),
        ("circuit_train", {"tv_behavior": "test_rammer"}),
    ],
)
def test_opponents_never_touch_each_other(scenario, config):
    steps = 0
    for env, info in _race(scenario, range(6), 150, config):
        assert not _overlaps(env, info["tv_states"]), (scenario, info["step"], info["tv_states"])
        steps += 1
    assert steps > 500


@pytest.mark.soak
@pytest.mark.parametrize("scenario", ["train", "mixed_traffic", "circuit_train"])
def test_opponents_never_touch_each_other_soak(scenario):
    # mixed_traffic draws every opponent's behaviour: a flat rammer is refused there (it was
    # silently drawn over until 0.12.7), so that preset races its own mix only
    rammer = {"tv_behavior": "test_rammer"}
    for config in (None,) if scenario == "mixed_traffic" else (None, rammer):
        for env, info in _race(scenario, range(100, 160), 300, config):
            assert not _overlaps(env, info["tv_states"]), (scenario, config, info["step"], info["tv_states"])


@pytest.mark.parametrize("scenario", ["blocking", "circuit"])
def test_a_policy_cannot_leave_the_road_or_reverse(scenario):
    for env, info in _race(scenario, range(3), 200, {"tv_behavior": "test_edge_seeker"}):
        x, vx, y, _ = info["tv_state"]
        road = env.unwrapped.road
        lo, hi = (
            (-env.unwrapped.config.d_max, env.unwrapped.config.d_max) if road is None else road.ev_limits(x)
        )
        assert lo - 1e-9 <= y <= hi + 1e-9
        assert vx >= -1e-12


class Sprinter:
    """Full throttle: the top speed must hold it."""

    def reset(self, seed, config):
        self.u_max = config.tv_u_max

    def act(self, observation):
        return [self.u_max[0], 0.0]


@pytest.mark.parametrize("scenario", ["blocking", "circuit"])
def test_a_policy_cannot_outrun_its_top_speed(scenario):
    policies.register("test_sprinter", Sprinter, overwrite=True)
    try:
        for env, info in _race(scenario, range(3), 150, {"tv_behavior": "test_sprinter"}):
            top = env.unwrapped.config.tv_reference_speed
            x, vx = info["tv_state"][:2]
            assert vx <= top + 1e-9
            road = env.unwrapped.road
            if road is not None:  # and, after the braking it needs, the grip-limited profile
                assert vx <= max(road.tv_speed(x - vx * 0.2), road.tv_speed(x)) + 15.0 * 0.2 + 1e-6
    finally:
        policies.unregister("test_sprinter")


def test_rammer_is_held_behind_the_car_ahead():
    opponents = [
        {"init": (60.0, 30.0, 0.0, 0.0), "behavior": "passive"},
        {"init": (30.0, 30.0, 0.0, 0.0), "behavior": "test_rammer"},
    ]
    env = gym.make("Overtake-v0", config={"opponents": opponents, **FREE, "ev_init": (0.0, -4.0, 0.0, 20.0)})
    env.reset(seed=0)
    for _ in range(100):
        *_, info = env.step(np.array([-15.0, 0.0]))
        front, back = info["tv_states"]
        assert front[0] - back[0] >= env.unwrapped.config.veh_length + SPACING_MARGIN - 1e-9
    assert back[1] == pytest.approx(front[1], abs=0.5)  # it ends up following at the speed ahead


def test_keep_order_is_exact_and_keep_on_road_stops_in_time():
    # A follower at 50 m/s, 50 m behind a car braking at full: capped so the slack stays >= 0.
    front_next = (120.0 + 0.2 * 40.0 - 0.5 * 0.04 * 15.0, 40.0 - 3.0, 0.0, 0.0)
    ux = keep_order((70.0, 50.0, 0.0, 0.0), 10.0, front_next, 15.0, 15.0, 6.5, -15.0, 0.2)
    nxt = (70.0 + 0.2 * 50.0 + 0.02 * ux, 50.0 + 0.2 * ux, 0.0, 0.0)
    assert -15.0 < ux < 10.0 and spacing_margin(nxt, front_next, 15.0, 15.0, 6.5) >= 0.0
    assert spacing_margin(nxt, front_next, 15.0, 15.0, 6.5) < 1e-6  # the largest safe input
    # At the edge, moving out at 1 m/s: full inwards, and the stop lies inside.
    assert keep_on_road((0.0, 50.0, 4.5, 1.0), 0.4, -0.4, 0.4, 5.0, 0.2) == -0.4
    uy = keep_on_road((0.0, 50.0, 3.0, 1.0), 0.4, -0.4, 0.4, 5.0, 0.2)
    y, vy = 3.0 + 0.2 + 0.02 * uy, 1.0 + 0.2 * uy
    assert y + vy * abs(vy) / 0.8 <= 5.0 + 1e-9
    assert keep_on_road((0.0, 50.0, 0.0, 0.0), 0.4, -0.4, 0.4, 5.0, 0.2) == 0.4  # far from it: untouched


def test_an_opponent_behind_the_ev_in_its_lane_never_runs_into_it():
    # Two passive TVs at 40 m/s (their reference is 30) behind the EV, one in its lane and one
    # beside it; the EV brakes its hardest to a stop. The one in its lane keeps its distance (order
    # keeping counts the EV as the car ahead); the one beside drives on, untouched by the rule.
    env = _three_passive(tv_behavior="passive").unwrapped
    env.reset(seed=0)
    traffic, dt = env.traffic, env.config.dt
    ev = (100.0, 0.0, 0.0, 30.0)
    tvs = [(200.0, 40.0, 4.0, 0.0), (20.0, 40.0, 0.3, 0.0), (60.0, 40.0, -3.5, 0.0)]
    for _ in range(40):
        inputs = traffic.inputs(ev, tvs)
        tvs = [tv_advance(*tv, ux, uy, dt) for tv, (ux, uy) in zip(tvs, inputs, strict=True)]
        ev = ev_advance(*ev, -15.0, 0.0, dt, 4, 2.0, 2.0)
        assert ev[0] - tvs[1][0] > env.config.veh_length, (ev, tvs[1])
    assert ev[3] == 0.0 and tvs[1][1] == pytest.approx(0.0, abs=1e-6)  # stopped behind the EV
    assert tvs[2][0] > ev[0] + 100.0  # the one beside it drove on past the EV


@pytest.mark.parametrize(
    ("scenario", "config", "named"),
    [
        ("mixed_traffic", {"tv_behavior": "passive"}, "tv_behavior"),
        ("train", {"tv_init": (50.0, 45.0, 0.0, 0.0)}, "tv_init"),
        (
            "mixed_traffic[opponents=2]",
            {"tv_init": (50.0, 45.0, 0.0, 0.0), "tv_behavior": "weaver"},
            "tv_behavior, tv_init",
        ),
    ],
)
def test_a_flat_key_that_a_traffic_preset_draws_per_opponent_is_refused(scenario, config, named):
    # 0.12.6 silently drew the opponents' own behaviours and starts over the user's flat ones
    with pytest.raises(ConfigError, match=f"draws every opponent's {named}.*config\\['opponents'\\]"):
        gym.make("Overtake-v0", scenario=scenario, config=config)
    # a flat key the opponents do not draw is every opponent's, as before; and 'opponents' itself wins
    env = gym.make("Overtake-v0", scenario="train", config={"tv_u_max": (5.0, 0.3)})
    env.reset(seed=0)
    assert all(c.tv_u_max == (5.0, 0.3) for c in env.unwrapped.config.opponent_configs)
    opponents = [{"init": (40.0, 45.0, 0.0, 0.0), "behavior": "passive"}]
    assert gym.make("Overtake-v0", scenario="train", config={"opponents": opponents, "tv_behavior": "weaver"})
