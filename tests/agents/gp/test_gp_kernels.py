import numpy as np
import pytest

from agents.gp import GPHyperparameters, se_ard, unit_se_ard
from agents.gp.kernels import DEFAULT_NOISE_RATIO, sq_dist


def test_defaults_shapes_and_validation():
    h = GPHyperparameters()
    assert h.lengthscales.shape == (4, 7) and h.signal_var.shape == (4,) and h.noise_var.shape == (4,)
    np.testing.assert_allclose(np.sqrt(h.noise_var / h.signal_var), DEFAULT_NOISE_RATIO)
    with pytest.raises(ValueError):
        h.lengthscales[0, 0] = 1.0  # read-only
    with pytest.raises(ValueError):
        GPHyperparameters(signal_var=np.array([1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ValueError):
        GPHyperparameters(noise_var=np.array([1.0, np.nan, 1.0, 1.0]))
    with pytest.raises(ValueError):
        GPHyperparameters(lengthscales=np.ones((3, 7)))
    with pytest.raises(ValueError):
        GPHyperparameters(signal_var=np.ones(3))
    assert GPHyperparameters() == GPHyperparameters()
    assert GPHyperparameters.isotropic(np.ones(2), np.ones(4)).input_dim == 2


def test_se_ard_matches_direct_formula():
    rng = np.random.default_rng(0)
    h = GPHyperparameters(
        lengthscales=rng.uniform(0.5, 3.0, (4, 3)),
        signal_var=rng.uniform(0.1, 2, 4),
        noise_var=np.full(4, 1e-3),
    )
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(6, 3))
    K = se_ard(a, b, h)
    for d in range(4):
        diff = (a[:, None, :] - b[None, :, :]) / h.lengthscales[d]
        np.testing.assert_allclose(K[d], h.signal_var[d] * np.exp(-0.5 * (diff**2).sum(-1)), rtol=1e-12)
    assert unit_se_ard(a, b, np.ones(3)).shape == (5, 6)


def test_sq_dist_is_accurate_for_large_offsets():
    # raw speeds around 60 m/s: without centring the |a|^2+|b|^2-2ab formula loses ~1e-13
    rng = np.random.default_rng(1)
    a = 60.0 + rng.normal(size=(20, 3)) * 1e-3
    exact = ((a[:, None] - a[None]) ** 2).sum(-1)
    assert np.abs(sq_dist(a, a) - exact).max() < 1e-17 * 1e4
