import numpy as np
import pytest

from agents.gp import (
    FEATURE_NAMES,
    INPUT_DIM,
    OUTPUT_DIM,
    constant_velocity_prior,
    gp_features,
    prior_mean,
    training_pair,
    zero_prior,
)


def test_features_values_and_translation_invariance():
    ev = np.array([100.0, 1.5, 0.05, 60.0])
    tv = np.array([130.0, 58.0, -2.0, 0.3])
    z = gp_features(ev, tv)
    assert z.shape == (INPUT_DIM,) and len(FEATURE_NAMES) == INPUT_DIM
    np.testing.assert_allclose(z, [30.0, 1.5, 0.05, 60.0, 58.0, -2.0, 0.3])
    shift = np.array([1e4, 0, 0, 0])
    np.testing.assert_allclose(gp_features(ev + shift, tv + shift), z)


def test_features_broadcast():
    ev = np.zeros(4)
    tv = np.arange(20.0).reshape(5, 4)
    assert gp_features(ev, tv).shape == (5, 7)
    assert gp_features(np.zeros((3, 1, 4)), np.zeros((2, 4))).shape == (3, 2, 7)
    with pytest.raises(ValueError):
        gp_features(np.zeros(3), np.zeros(4))


def test_priors():
    ev = np.zeros((3, 4))
    tv = np.array([[0.0, 50.0, 1.0, -0.5]] * 3)
    np.testing.assert_allclose(constant_velocity_prior(ev, tv, 0.2), [[10.0, 0.0, -0.1, 0.0]] * 3)
    assert np.all(zero_prior(ev, tv) == 0) and zero_prior(ev, tv).shape == (3, OUTPUT_DIM)
    np.testing.assert_allclose(prior_mean()(ev, tv), constant_velocity_prior(ev, tv, 0.2))
    np.testing.assert_allclose(prior_mean("constant_velocity", 0.1)(ev, tv)[0], [5.0, 0, -0.05, 0])
    assert np.all(prior_mean("zero", 0.2)(ev, tv) == 0)
    with pytest.raises(ValueError):
        prior_mean("linear")


def test_training_pair_reconstructs_next_state():
    prior = prior_mean()
    ev, tv, tv_next = (
        np.array([0.0, 0, 0, 60]),
        np.array([20.0, 58, 1, 0.2]),
        np.array([31.7, 58.1, 1.05, 0.25]),
    )
    x, y = training_pair(ev, tv, tv_next, prior)
    np.testing.assert_allclose(x, gp_features(ev, tv))
    np.testing.assert_allclose(tv + prior(ev, tv) + y, tv_next)
