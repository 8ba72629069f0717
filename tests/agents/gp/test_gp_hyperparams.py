import numpy as np
import pytest
from scipy.stats import multivariate_normal

from agents.gp import FitBounds, GPHyperparameters, fit_hyperparameters, log_marginal_likelihood, se_ard

TRUE_ELL = np.array([1.0, 3.0])


def synthetic(n: int = 120, seed: int = 0) -> tuple[np.ndarray, np.ndarray, GPHyperparameters]:
    """Y drawn from the GP prior with known lengthscales (D = 2), 4 independent outputs."""
    rng = np.random.default_rng(seed)
    h = GPHyperparameters.isotropic(TRUE_ELL, np.array([0.02, 0.1, 0.02, 0.08]), noise_ratio=1e-2)
    X = rng.uniform(-6, 6, (n, 2))
    K = se_ard(X, X, h) + h.noise_var[:, None, None] * np.eye(n)
    Y = np.stack([np.linalg.cholesky(K[d]) @ rng.standard_normal(n) for d in range(4)], axis=1)
    return X, Y, h


def test_log_marginal_likelihood_matches_scipy():
    X, Y, h = synthetic(30)
    lml = log_marginal_likelihood(X, Y, h, jitter=0.0)
    K = se_ard(X, X, h) + h.noise_var[:, None, None] * np.eye(30)
    for d in range(4):
        assert lml[d] == pytest.approx(multivariate_normal(np.zeros(30), K[d]).logpdf(Y[:, d]), rel=1e-10)


@pytest.mark.parametrize("tie", [True, False])
@pytest.mark.parametrize("method", ["lbfgs", "adam"])
def test_fit_increases_likelihood_from_bad_init(tie, method):
    X, Y, _ = synthetic()
    bad = GPHyperparameters.isotropic([0.3, 0.3], np.array([0.06, 0.3, 0.06, 0.25]), noise_ratio=0.3)
    fitted = fit_hyperparameters(
        X, Y, bad, iters=40 if method == "lbfgs" else 150, method=method, tie_outputs=tie
    )
    gain = log_marginal_likelihood(X, Y, fitted).sum() - log_marginal_likelihood(X, Y, bad).sum()
    assert gain > 100.0
    if tie:
        assert fitted.lengthscales.shape == (4, 2) and np.all(fitted.lengthscales == fitted.lengthscales[0])
        np.testing.assert_allclose(
            fitted.noise_var / fitted.signal_var, (fitted.noise_var / fitted.signal_var)[0]
        )


def test_fit_recovers_known_lengthscales():
    X, Y, _ = synthetic(150)
    init = GPHyperparameters.isotropic([0.4, 0.4], np.array([0.03, 0.15, 0.03, 0.1]))
    tied = fit_hyperparameters(X, Y, init, iters=50, tie_outputs=True)
    ratio = tied.lengthscales[0] / TRUE_ELL
    assert np.all((ratio > 0.67) & (ratio < 1.5)), tied.lengthscales[0]
    per_output = fit_hyperparameters(X, Y, tied, iters=30)  # warm start, per output
    ratio = np.exp(np.log(per_output.lengthscales / TRUE_ELL).mean(axis=0))
    assert np.all((ratio > 0.5) & (ratio < 2.0)), per_output.lengthscales


def test_tiny_data_stays_in_bounds_and_never_worsens():
    X, Y, _ = synthetic(4, seed=3)
    init = GPHyperparameters.isotropic(TRUE_ELL, np.array([0.02, 0.1, 0.02, 0.08]))
    b = FitBounds()
    h = fit_hyperparameters(X, Y, init, iters=30, bounds=b)
    for got, ref, f in (
        (h.lengthscales, init.lengthscales, b.ell_factor),
        (h.signal_var, init.signal_var, b.signal_factor),
        (h.noise_var, init.noise_var, b.noise_factor),
    ):
        assert np.all(got <= ref * f * (1 + 1e-9)) and np.all(got >= ref / f * (1 - 1e-9))
    assert fit_hyperparameters(X[:1], Y[:1], init) is init
    with pytest.raises(ValueError):
        fit_hyperparameters(X, Y, init, method="sgd")
    with pytest.raises(ValueError):
        fit_hyperparameters(X[:, :1], Y, init)


def test_online_refits_stay_inside_the_bounds_around_the_configured_defaults():
    """Centring prior and bounds on the last fit let them drift 15 000x in 30 steps; now they cannot."""
    import gymnasium as gym

    import agents
    import gp_overtake_env  # noqa: F401
    from agents.gp import FitBounds

    env = gym.make("Overtake-v0", scenario="multi_blocker")
    agent = agents.make("gp_smpc", env, fit_every=5, fit_iters=10)
    default, bounds = agent.predictor.hyperparameters, FitBounds()  # the configured (shipped) values
    fits = []
    for seed in range(3):
        episode = agents.run_episode(
            env, agent, seed=seed, callback=lambda step: fits.append(agent.predictor.gp.hyperparameters)
        )
        assert episode.outcome != "off_road"
    tied_ratio = np.log(default.noise_var / default.signal_var).mean()
    for h in fits:
        ell = np.log(h.lengthscales) - np.log(default.lengthscales)
        assert np.all(np.abs(ell) <= np.log(bounds.ell_factor) + 1e-9)
        assert np.all(
            np.abs(np.log(h.signal_var / default.signal_var)) <= np.log(bounds.signal_factor) + 1e-9
        )
        ratio = np.log(h.noise_var / h.signal_var) - tied_ratio
        assert np.all(np.abs(ratio) <= np.log(bounds.noise_factor) + 1e-9)
