"""The typed config: the paper's defaults, validation that names the field, immutability."""

import dataclasses
import math

import numpy as np
import pytest

from gp_overtake_env.config import ConfigError, OvertakeConfig, RewardWeights

REQUIRED_KEYS = (
    "ev_init",
    "tv_init",
    "tv_gain",
    "tv_u_min",
    "tv_u_max",
    "tv_behavior",
    "sensor_noise_std",
    "ev_u_min",
    "ev_u_max",
)


def test_defaults_are_the_papers():
    cfg = OvertakeConfig()
    assert cfg.ev_init == (0.0, 0.0, 0.0, 60.0)
    assert cfg.tv_init == (80.0, 50.0, -2.5, 0.0)
    assert cfg.tv_gain == ((0.0, -0.55, 0.0, 0.0), (0.0, 0.0, -0.63, -1.15))
    assert cfg.tv_u_min == (-15.0, -0.4) and cfg.tv_u_max == (10.0, 0.4)
    assert cfg.ev_u_min == (-15.0, -0.2) and cfg.ev_u_max == (10.0, 0.2)
    assert cfg.road_width == 12.0 and cfg.d_max == 5.0
    assert cfg.l_f == 2.0 and cfg.l_r == 2.0
    assert cfg.veh_length == 5.0 and cfg.veh_width == 2.0
    assert cfg.dt == 0.2
    assert cfg.ev_v_ref == 60.0 and cfg.ev_d_ref == 0.0 and cfg.ev_phi_ref == 0.0
    assert cfg.tv_behavior == "paper_blocker"
    assert cfg.tv_reference_speed == 50.0  # vx_ref = its initial speed
    assert cfg.sensor_noise_std == 0.0
    assert cfg.enforce_input_rate is False


def test_required_keys_exist():
    names = {f.name for f in dataclasses.fields(OvertakeConfig)}
    assert set(REQUIRED_KEYS) <= names


def test_unknown_key_is_named_and_valid_keys_listed():
    with pytest.raises(ValueError, match="tv_gian") as exc:
        OvertakeConfig.from_dict({"tv_gian": [[0] * 4] * 2})
    assert isinstance(exc.value, ConfigError)
    for key in REQUIRED_KEYS:
        assert key in str(exc.value)


def test_unknown_key_in_replace_is_rejected():
    with pytest.raises(ValueError, match="bogus"):
        OvertakeConfig().replace(bogus=1)


BAD_VALUES = [
    ("ev_init", [0.0, 0.0, 60.0], "shape"),
    ("ev_init", [[0.0, 0.0, 0.0, 60.0]], "shape"),
    ("ev_init", "abcd", "numeric"),
    ("ev_init", [0.0, 0.0, 0.0, math.nan], "finite"),
    ("ev_init", [0.0, 0.0, 0.0, -1.0], "speed"),
    ("ev_init", [0.0, 0.0, 4.0, 60.0], "heading"),
    ("tv_init", [80.0, 50.0, -2.5], "shape"),
    ("tv_init", [80.0, math.inf, -2.5, 0.0], "finite"),
    ("tv_gain", np.zeros((4, 2)), "shape"),
    ("tv_gain", [[0, 0, 0, math.nan], [0, 0, 0, 0]], "finite"),
    ("tv_gain", "K", "numeric"),
    ("tv_u_min", [-15.0, 1.0], "tv_u_max"),  # min above max
    ("tv_u_max", [10.0], "shape"),
    ("ev_u_min", [-15.0, -0.2, 0.0], "shape"),
    ("ev_u_max", [-20.0, 0.2], "ev_u_max"),
    ("tv_behavior", "kamikaze", "paper_blocker"),
    ("tv_behavior", 3, "tv_behavior"),
    ("sensor_noise_std", [0.1, 0.2], "shape"),
    ("sensor_noise_std", -0.1, ">= 0"),
    ("sensor_noise_std", [0.1, 0.1, -0.1, 0.1], ">= 0"),
    ("sensor_noise_std", math.nan, "finite"),
    ("sensor_noise_std", "loud", "number"),
    ("dt", 0.0, "> 0"),
    ("dt", -0.2, "> 0"),
    ("dt", "0.2", "number"),
    ("dt", True, "number"),
    ("dt", math.inf, "finite"),
    ("substeps", 0, ">= 1"),
    ("substeps", 4.0, "integer"),
    ("road_width", 1.5, "veh_width"),
    ("l_r", 0.0, "> 0"),
    ("enforce_input_rate", 1, "bool"),
    ("ev_du_max", [5.0, 0.0], "> 0"),
    ("tv_max_switches", -1, ">= 0"),
    ("tv_weave_period", 0.0, "> 0"),
    ("reward", [1, 2], "reward"),
]


@pytest.mark.parametrize(
    ("key", "value", "fragment"), BAD_VALUES, ids=[f"{k}-{v!r}"[:40] for k, v, _ in BAD_VALUES]
)
def test_invalid_value_raises_valueerror_naming_the_field(key, value, fragment):
    with pytest.raises(ValueError) as exc:
        OvertakeConfig.from_dict({key: value})
    message = str(exc.value)
    assert key in message
    assert fragment in message


def test_reward_unknown_key_rejected():
    with pytest.raises(ValueError, match="colision") as exc:
        OvertakeConfig.from_dict({"reward": {"colision": 1.0}})
    assert "reward" in str(exc.value) and "collision" in str(exc.value)  # names the valid ones too
    with pytest.raises(ValueError, match="colision"):
        OvertakeConfig().replace(reward={"colision": 1.0})


def test_reward_invalid_weight_named():
    with pytest.raises(ValueError, match=r"reward\.collision"):
        OvertakeConfig.from_dict({"reward": {"collision": -1.0}})


def test_reward_mapping_and_merge():
    cfg = OvertakeConfig.from_dict({"reward": {"collision": 7.0}})
    assert cfg.reward == RewardWeights(collision=7.0)
    merged = cfg.replace(reward={"overtake": 3.0})
    assert merged.reward.collision == 7.0 and merged.reward.overtake == 3.0


def test_frozen():
    cfg = OvertakeConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.dt = 0.1
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.reward.collision = 0.0
    hash(cfg)  # immutable all the way down, so hashable


def test_sensor_noise_scalar_or_vector():
    assert OvertakeConfig(sensor_noise_std=0.3).sensor_noise_std == 0.3
    np.testing.assert_array_equal(OvertakeConfig(sensor_noise_std=0.3).tv_noise_std, [0.3] * 4)
    vec = OvertakeConfig(sensor_noise_std=np.array([0.1, 0.0, 0.2, 0.0]))
    assert vec.sensor_noise_std == (0.1, 0.0, 0.2, 0.0)
    np.testing.assert_array_equal(vec.tv_noise_std, [0.1, 0.0, 0.2, 0.0])


def test_values_are_normalised_to_float_tuples():
    cfg = OvertakeConfig.from_dict({"ev_init": np.array([0, 1, 0, 50]), "tv_gain": np.zeros((2, 4))})
    assert cfg.ev_init == (0.0, 1.0, 0.0, 50.0)
    assert all(type(v) is float for v in cfg.ev_init)
    assert cfg.tv_gain == ((0.0,) * 4,) * 2
    assert OvertakeConfig.from_dict({"ev_init": [0, 1, 0, 50]}) == cfg.replace(
        tv_gain=OvertakeConfig().tv_gain
    )


def test_round_trip_through_dict():
    cfg = OvertakeConfig.from_dict({"tv_init": [60, 45, 1, 0], "sensor_noise_std": [0.1, 0.2, 0.3, 0.4]})
    assert OvertakeConfig.from_dict(cfg.to_dict()) == cfg


def test_replace_validates():
    with pytest.raises(ValueError, match="dt"):
        OvertakeConfig().replace(dt=-1.0)
    assert OvertakeConfig().replace(dt=0.1).dt == 0.1


def test_tv_vx_ref_default_and_override():
    assert OvertakeConfig(tv_init=(10.0, 33.0, 0.0, 0.0)).tv_reference_speed == 33.0
    assert OvertakeConfig(tv_vx_ref=40).tv_reference_speed == 40.0
    with pytest.raises(ValueError, match="tv_vx_ref"):
        OvertakeConfig(tv_vx_ref=-1.0)
