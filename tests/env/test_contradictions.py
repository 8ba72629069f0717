"""Contradictory configs are rejected with a ConfigError naming the problem.

A start with the TV overlapping the EV, behind it, or either car off the road is rejected at
``gym.make`` when the start is fixed, and at ``reset`` when a preset draws it (then a bug in the
preset's randomiser, or a clash with the user's config; the presets never draw one). ``dt`` is
at most 1 s, the swept collision check is bounded whatever the motion, and ``render_fps`` is
``1 / dt`` (so at least 1).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.passive_env_checker import env_render_passive_checker

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env import geometry
from gp_overtake_env.circuit import circuit_road
from gp_overtake_env.config import ConfigError, OvertakeConfig
from gp_overtake_env.env import OvertakeEnv
from gp_overtake_env.geometry import rectangles_overlap, swept_rectangles_overlap
from gp_overtake_env.scenarios import SCENARIOS

BAD_STARTS = [
    ({"tv_init": [3.0, 50.0, 0.5, 0.0]}, "overlap"),
    # Side by side 0.1 m apart is fine at heading 0; turned by 0.2 rad the EV's corner is in the TV.
    ({"ev_init": [0.0, 0.0, 0.2, 60.0], "tv_init": [0.0, 50.0, 2.1, 0.0]}, "overlap"),
    ({"tv_init": [-20.0, 50.0, 3.0, 0.0]}, "behind"),
    ({"ev_init": [30.0, 0.0, 0.0, 60.0], "tv_init": [29.9, 50.0, 3.5, 0.0]}, "behind"),
    ({"ev_init": [0.0, 5.5, 0.0, 60.0]}, "ev_init.*off the road"),
    ({"tv_init": [80.0, 50.0, -5.2, 0.0]}, "tv_init.*off the road"),
    ({"road_width": 6.0}, "tv_init.*off the road"),  # d_max = 2: the paper's TV at y = -2.5 is off it
]


@pytest.mark.parametrize(("config", "match"), BAD_STARTS)
def test_contradictory_fixed_start_is_rejected_at_make(config, match):
    with pytest.raises(ConfigError, match=match):
        gym.make("Overtake-v0", config=config)
    with pytest.raises(ConfigError, match=match):
        OvertakeEnv(config=OvertakeConfig.from_dict(config))
    with pytest.raises(ConfigError, match=match):
        OvertakeConfig.from_dict(config).check_start()


def test_a_fixed_start_under_a_randomised_preset_is_checked_at_make():
    with pytest.raises(ConfigError, match="behind"):
        gym.make(
            "Overtake-v0", scenario="random", config={"ev_init": [0, 0, 0, 60], "tv_init": [-9, 50, 0, 0]}
        )


def test_valid_edge_cases_are_accepted():
    # Side by side (x == s is not behind), touching is not overlapping, on the road's limit.
    for config in (
        {"ev_init": [0.0, 0.0, 0.0, 60.0], "tv_init": [0.0, 50.0, 2.1, 0.0]},
        {"tv_init": [5.0, 50.0, 0.0, 0.0]},
        {"ev_init": [0.0, 5.0, 0.0, 60.0], "tv_init": [80.0, 50.0, -5.0, 0.0]},
    ):
        env = gym.make("Overtake-v0", config=config)
        env.reset(seed=0)
        env.step([0.0, 0.0])


def test_a_drawn_contradiction_is_rejected_at_reset_naming_the_preset():
    # The EV fixed 60 m up the road; the preset draws the TV 40-110 m from 0: sometimes behind it.
    env = gym.make("Overtake-v0", scenario="random", config={"ev_init": [60.0, 0.0, 0.0, 60.0]})
    errors = []
    for seed in range(30):
        try:
            obs, _ = env.reset(seed=seed)
        except ConfigError as exc:
            errors.append(str(exc))
        else:
            assert obs[4] >= 60.0
    assert errors and len(errors) < 30
    assert all("'random'" in msg and ("behind" in msg or "overlap" in msg) for msg in errors), errors


@pytest.mark.parametrize("name", sorted({s.name for s in SCENARIOS.values() if not s.deterministic}))
@pytest.mark.parametrize("config", [{}, {"road_width": 7.0}, {"road_width": 4.5, "veh_width": 1.5}])
def test_presets_never_draw_a_contradictory_start(name, config):
    scenario = SCENARIOS[name]
    assert scenario.randomizer is not None
    base = OvertakeConfig.from_dict({**scenario.overrides, **config})
    rng = np.random.default_rng(2024)
    for _ in range(500 if config else 2000):
        drawn = base.replace(**scenario.randomizer(rng, base))
        road = circuit_road(drawn)  # on a circuit its local widths, not road_width, bound the start
        # On a circuit its local widths, and its curvature for several opponents' spacing.
        drawn.check_start(
            None if road is None else road.ev_limits, None, None if road is None else road.kappa
        )
    env = gym.make("Overtake-v0", scenario=name, config=config)
    for seed in range(50):
        env.reset(seed=seed)


def test_the_default_road_draws_are_unchanged_bit_for_bit():
    """The draws are confined to the road only where it is narrower than the documented ranges."""
    env = gym.make("Overtake-v0", scenario="random")
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        rng, _ = seeding.np_random(seed)
        ev_d, ev_v = rng.uniform(-1.5, 1.5), rng.uniform(55.0, 65.0)
        gap, tv_vx, tv_y = rng.uniform(40.0, 110.0), rng.uniform(40.0, 54.0), rng.uniform(-4.0, 4.0)
        assert obs.tolist() == [0.0, ev_d, 0.0, ev_v, gap, tv_vx, tv_y, 0.0]


def test_a_narrow_road_confines_the_draws():
    env = gym.make("Overtake-v0", scenario="random", config={"road_width": 5.0})  # d_max = 1.5
    ys = [env.reset(seed=seed)[0][6] for seed in range(300)]
    assert max(np.abs(ys)) <= 1.5 and max(np.abs(ys)) > 1.4


# --- dt ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [1.0 + 1e-9, 2.0, 1e9])
def test_absurd_dt_is_rejected(dt):
    with pytest.raises(ConfigError, match="'dt'.*<= 1"):
        OvertakeConfig(dt=dt)
    with pytest.raises(ConfigError, match="'dt'"):
        gym.make("Overtake-v0", config={"dt": dt})


@pytest.mark.filterwarnings("ignore:.*render_mode")
@pytest.mark.parametrize("dt", [0.2, 0.1, 0.3, 0.7, 1.0, 0.02, 0.15, 1e-4])
def test_render_fps_is_one_over_dt_and_at_least_one(dt):
    env = gym.make("Overtake-v0", config={"dt": dt})
    fps = env.metadata["render_fps"]
    assert fps >= 1 and fps == pytest.approx(1.0 / dt, rel=1e-12)
    assert env.unwrapped.metadata["render_fps"] == fps
    env_render_passive_checker(env.unwrapped)  # asserts render_fps > 0, as RecordVideo needs
    if dt in (0.2, 0.1, 1.0):
        assert type(fps) is int  # a whole frame rate stays an int (5 at the paper's 0.2 s)


def test_the_longest_dt_runs():
    env = gym.make("Overtake-v0", config={"dt": 1.0, "ev_init": [0.0, 0.0, 0.0, 90.0]})
    env.reset(seed=0)
    obs, _, terminated, _, info = env.step([0.0, 0.0])  # 40 m/s closing over 1 s, from 80 m
    assert not terminated and np.all(np.isfinite(obs))
    obs, _, terminated, _, info = env.step([0.0, 0.0])
    assert terminated and info["collision"]  # drove into (or through) the blocking TV


# --- the swept collision check is bounded -------------------------------------------------------------
L, W = 5.0, 2.0


def _reference_swept(a0, a1, b0, b1, length, width):
    """The unbounded original: every sample ``i / n``, ``n = ceil((moved + turn) / width)``."""
    p_s, p_d = a0[0] - b0[0], a0[1] - b0[1]
    rel_s, rel_d = (a1[0] - b1[0]) - p_s, (a1[1] - b1[1]) - p_d
    half_diagonal = 0.5 * math.hypot(length, width)
    moved2 = rel_s * rel_s + rel_d * rel_d
    t = min(max(-(p_s * rel_s + p_d * rel_d) / moved2, 0.0), 1.0) if moved2 > 0.0 else 0.0
    if (p_s + t * rel_s) ** 2 + (p_d + t * rel_d) ** 2 >= 4.0 * half_diagonal * half_diagonal:
        return False
    turn = (abs(a1[2] - a0[2]) + abs(b1[2] - b0[2])) * half_diagonal
    n = math.ceil((math.sqrt(moved2) + turn) / width)
    for i in range(1, n):
        f = i / n
        a = (a0[0] + f * (a1[0] - a0[0]), a0[1] + f * (a1[1] - a0[1]), a0[2] + f * (a1[2] - a0[2]))
        b = (b0[0] + f * (b1[0] - b0[0]), b0[1] + f * (b1[1] - b0[1]), b0[2] + f * (b1[2] - b0[2]))
        if rectangles_overlap(a, b, length, width):
            return True
    return False


@pytest.fixture
def counted(monkeypatch):
    """Count the swept check's overlap tests; fail fast instead of hanging."""
    calls = [0]

    def overlap(a, b, length, width):
        calls[0] += 1
        assert calls[0] <= 20_000, "the swept check does not end"
        return rectangles_overlap(a, b, length, width)

    monkeypatch.setattr(geometry, "rectangles_overlap", overlap)
    return calls


@pytest.mark.parametrize("distance", [1e3, 1e6, 1e10, 1e13])
def test_swept_check_of_a_huge_step_is_bounded_and_still_exact(counted, distance):
    ev0, ev1 = (0.0, 0.0, 0.0), (distance, 0.0, 0.0)
    tv_mid = 0.5 * distance + 0.3
    assert swept_rectangles_overlap(ev0, ev1, (tv_mid, 0.5, 0.0), (tv_mid + 1.0, 0.5, 0.0), L, W)
    assert not swept_rectangles_overlap(ev0, ev1, (tv_mid, 2.5, 0.0), (tv_mid + 1.0, 2.5, 0.0), L, W)
    assert counted[0] <= 100


def test_swept_check_with_a_huge_turn_is_bounded(counted):
    # The EV spins 1e9 rad on the spot next to the TV: the sampling no longer grows with the turn.
    assert not swept_rectangles_overlap(
        (0.0, 0.0, 0.0), (0.5, 0.0, 1e9), (0.0, 4.5, 0.0), (0.0, 4.5, 0.0), L, W
    )
    assert counted[0] <= 100


def test_swept_check_of_a_thin_car_is_bounded(counted):
    swept_rectangles_overlap((0.0, 0.0, 0.0), (1e4, 0.0, 0.0), (5e3, 0.5, 0.0), (5e3, 0.5, 0.0), 5.0, 1e-9)
    assert counted[0] <= 20_000


def test_swept_check_equals_the_unbounded_original_on_realistic_steps():
    """Skipping the samples that are out of reach changes no answer (the env's bitwise results)."""
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(6000):
        a0 = (rng.uniform(-3, 3), rng.uniform(-5, 5), rng.uniform(-0.5, 0.5))
        step = rng.uniform(0.0, 40.0)
        a1 = (a0[0] + step, a0[1] + rng.uniform(-2, 2), a0[2] + rng.uniform(-0.7, 0.7))
        b0 = (rng.uniform(-2, 30), rng.uniform(-5, 5), rng.uniform(-0.3, 0.3))
        b1 = (b0[0] + rng.uniform(0.0, 15.0), b0[1] + rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi))
        expected = _reference_swept(a0, a1, b0, b1, L, W)
        assert swept_rectangles_overlap(a0, a1, b0, b1, L, W) == expected, (a0, a1, b0, b1)
        hits += expected
    assert hits > 300
