"""Scenario presets: the weaver's seeded draws stay within what the TV can follow."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.scenarios import SCENARIOS, WEAVE_AMPLITUDE, WEAVE_PERIOD, min_weave_period


def _peak_acceleration(drawn: dict) -> float:
    return drawn["tv_weave_amplitude"] * (2.0 * math.pi / drawn["tv_weave_period"]) ** 2


@pytest.mark.parametrize("lateral_limit", [0.4, 0.25, 0.1, 0.03])
def test_weaver_draws_never_exceed_the_tv_lateral_limit(lateral_limit):
    cfg = OvertakeConfig(
        tv_behavior="weaver", tv_u_min=(-15.0, -lateral_limit), tv_u_max=(10.0, lateral_limit)
    )
    randomizer = SCENARIOS["weaver"].randomizer
    assert randomizer is not None
    rng = np.random.default_rng(12345)
    draws = [randomizer(rng, cfg) for _ in range(5_000)]
    peak = np.array([_peak_acceleration(d) for d in draws])
    amplitude = np.array([d["tv_weave_amplitude"] for d in draws])
    period = np.array([d["tv_weave_period"] for d in draws])
    assert np.all(peak <= lateral_limit), f"max A (2 pi / P)^2 = {peak.max()} > {lateral_limit}"
    # The documented ranges still hold; the amplitude is capped only where 20 s cannot carry 3 m.
    a_cap = min(WEAVE_AMPLITUDE[1], lateral_limit * (WEAVE_PERIOD[1] / (2.0 * math.pi)) ** 2)
    assert amplitude.max() <= a_cap and amplitude.max() > 0.98 * a_cap
    assert np.all(period >= WEAVE_PERIOD[0]) and np.all(period <= WEAVE_PERIOD[1])
    if lateral_limit == 0.4:
        assert amplitude.min() >= WEAVE_AMPLITUDE[0]
        assert period.min() < WEAVE_PERIOD[0] + 0.01  # small weaves still use the short periods
        phase = np.array([d["tv_weave_phase"] for d in draws])
        assert phase.min() >= 0.0 and phase.max() < 2.0 * math.pi


def test_weaver_episodes_respect_the_limit_and_a_user_set_limit():
    for config in (None, {"tv_u_min": (-15.0, -0.2), "tv_u_max": (10.0, 0.2)}):
        env = gym.make("Overtake-v0", scenario="weaver", config=config)
        for seed in range(300):
            env.reset(seed=seed)
            cfg = env.unwrapped.config
            assert _peak_acceleration(cfg.to_dict()) <= cfg.tv_u_max[1], seed


def test_min_weave_period_is_the_followable_bound():
    assert min_weave_period(3.0, 0.4) == pytest.approx(17.2, abs=0.01)
    assert 3.0 * (2.0 * math.pi / min_weave_period(3.0, 0.4)) ** 2 <= 0.4
    assert min_weave_period(0.0, 0.4) == 0.0
    assert min_weave_period(1.0, 0.0) == math.inf


def test_every_scenario_has_a_one_line_description():
    for name, scenario in SCENARIOS.items():
        assert scenario.description and "\n" not in scenario.description, name
        assert scenario.name in SCENARIOS
