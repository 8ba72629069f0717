"""What ``config=`` and ``reset(options=...)`` mean.

A ``config`` mapping overrides exactly the keys it names; the preset draws the rest. An
:class:`OvertakeConfig` object is a whole config: nothing is drawn for it (only the preset's
fixed fields, such as its opponent, apply where the object keeps their default). ``reset``
accepts ``options=None`` or ``{}`` only.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.config import ConfigError, OvertakeConfig
from gp_overtake_env.env import OvertakeEnv
from gp_overtake_env.scenarios import SCENARIOS

PAPER_START = [0.0, 0.0, 0.0, 60.0, 80.0, 50.0, -2.5, 0.0]
RANDOMISED = sorted({s.name for s in SCENARIOS.values() if not s.deterministic})


# --- item: an OvertakeConfig object is taken whole --------------------------------------------------
@pytest.mark.parametrize("scenario", RANDOMISED)
def test_a_config_object_is_not_redrawn(scenario):
    """Its fields at their defaults are the user's too: the preset's randomiser is off for it."""
    cfg = OvertakeConfig()
    env = gym.make("Overtake-v0", scenario=scenario, config=cfg)
    preset = OvertakeConfig.from_dict(SCENARIOS[scenario].overrides)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert obs[:4].tolist() == PAPER_START[:4]
        if preset.sensor_noise_std == 0.0:
            assert obs.tolist() == PAPER_START
        assert env.unwrapped.config == preset  # the object plus the preset's fixed fields, nothing drawn


def test_a_config_object_keeps_every_field_it_holds():
    cfg = OvertakeConfig(tv_behavior="weaver", tv_weave_amplitude=1.0, ev_init=(0.0, 1.0, 0.0, 55.0))
    env = gym.make("Overtake-v0", scenario="weaver", config=cfg)
    for seed in range(5):
        env.reset(seed=seed)
        assert env.unwrapped.config == cfg  # the weave period and phase are not drawn either
    # The preset's fixed fields apply where the object keeps the default (passive's opponent) ...
    env = gym.make("Overtake-v0", scenario="passive", config=OvertakeConfig(tv_init=(60.0, 45.0, 1.0, 0.0)))
    env.reset(seed=0)
    assert env.unwrapped.config == OvertakeConfig(tv_init=(60.0, 45.0, 1.0, 0.0), tv_behavior="passive")
    # ... and the object's own value wins elsewhere, as a mapping's would.
    env = gym.make("Overtake-v0", scenario="passive", config=cfg)
    env.reset(seed=0)
    assert env.unwrapped.config == cfg


def test_a_config_object_runs_as_under_the_paper_preset():
    """With the randomiser off, a preset whose fixed fields the object matches is the object alone,
    bit for bit (the seeded sensor noise included)."""
    cfg = OvertakeConfig(sensor_noise_std=0.1, tv_init=(70.0, 45.0, 1.0, 0.0))
    a = gym.make("Overtake-v0", scenario="random", config=cfg)
    b = gym.make("Overtake-v0", scenario="paper", config=cfg)
    for seed in range(3):
        np.testing.assert_array_equal(a.reset(seed=seed)[0], b.reset(seed=seed)[0])
        for _ in range(5):
            np.testing.assert_array_equal(a.step([1.0, 0.01])[0], b.step([1.0, 0.01])[0])
        assert a.unwrapped.config == b.unwrapped.config == cfg


def test_a_mapping_overrides_only_the_keys_it_names():
    # A key set to its default value counts as named: it is not drawn.
    env = gym.make("Overtake-v0", scenario="random", config={"ev_init": [0.0, 0.0, 0.0, 60.0]})
    tvs = set()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert obs[:4].tolist() == PAPER_START[:4]
        tvs.add(tuple(obs[4:]))
    assert len(tvs) == 5  # tv_init, not named, is drawn


# --- item: reset(options=...) ------------------------------------------------------------------------
@pytest.mark.parametrize("make", [OvertakeEnv, lambda: gym.make("Overtake-v0")])
def test_reset_accepts_none_or_empty_options(make):
    env = make()
    first, _ = env.reset(seed=0)
    for options in (None, {}):
        obs, _ = env.reset(seed=0, options=options)
        np.testing.assert_array_equal(obs, first)


@pytest.mark.parametrize(
    ("options", "named"),
    [({"config": {"dt": 0.1}}, "'config'"), ({"zz": 1, "seed": 0}, "'seed', 'zz'"), ({1: 2}, "1")],
)
def test_reset_rejects_unknown_options_naming_them(options, named):
    env = gym.make("Overtake-v0")
    with pytest.raises(ConfigError, match="reset option") as exc:
        env.reset(seed=0, options=options)
    assert isinstance(exc.value, ValueError)
    assert named in str(exc.value)
    env.reset(seed=0)  # the env is still usable


def test_reset_rejects_non_mapping_options():
    env = gym.make("Overtake-v0")
    with pytest.raises(ConfigError, match="options"):
        env.reset(seed=0, options=["config"])  # type: ignore[arg-type]
