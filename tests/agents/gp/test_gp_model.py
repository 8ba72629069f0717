"""The GP opponent model as gp_smpc ships it: shipped fit, paired draws, warm-up, estimate error, bounded refits."""

from __future__ import annotations

import numpy as np
import pytest

from agents.gp import FitBounds, GPHyperparameters, log_marginal_likelihood
from agents.gp.hyperparams import fit_shared_hyperparameters, signal_variance_mle
from agents.gp.shipped import shipped_card, shipped_hyperparameters
from agents.smpc.options import GPOptions
from agents.smpc.predictors import FixedGaussianPredictor, GPPredictor, with_estimate_error

DT, N = 0.2, 10


def blocker_stream(steps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A TV that follows a wandering EV laterally (saturated feedback), as ``(ev, tv)`` over ``steps + 1``."""
    rng = np.random.default_rng(seed)
    ev, tv = np.array([0.0, 0.0, 0.0, 60.0]), np.array([40.0, 50.0, 0.0, 0.0])
    evs, tvs = [ev.copy()], [tv.copy()]
    for t in range(steps):
        ev = ev + np.array([ev[3] * DT, 0.0, 0.0, 0.0])
        ev[1] = 3.0 * np.sin(2 * np.pi * t / 37.0) + 0.2 * rng.standard_normal()
        if ev[0] > tv[0] + 30:  # keep the gap bounded over a long run
            ev[0] -= 60.0
        uy = float(np.clip(-0.63 * (tv[2] - ev[1]) - 1.15 * tv[3], -0.4, 0.4))
        tv = np.array([tv[0] + tv[1] * DT, tv[1], tv[2] + tv[3] * DT + 0.5 * DT * DT * uy, tv[3] + DT * uy])
        evs.append(ev.copy())
        tvs.append(tv.copy())
    return np.array(evs), np.array(tvs)


def fed_predictor(
    options: GPOptions, points: int, hyperparameters: GPHyperparameters | None = None
) -> GPPredictor:
    predictor = GPPredictor(DT, N, options, hyperparameters)
    predictor.reset(np.random.default_rng(0))
    ev, tv = blocker_stream(points)
    for t in range(points + 1):
        predictor.observe(ev[t], tv[t])
    return predictor


def test_the_default_is_the_shipped_fit_with_its_training_record():
    card = shipped_card()
    training = card["training"]
    # Fitted on its own seeds: not the benchmark's (0) nor the calibration study's (2026).
    assert training["benchmark_seed"] not in (0, 2026)
    assert training["episodes"] > 0 and training["points"] > 100
    assert set(training["families"]) <= {"blocking", "multi_blocker", "late_blocker", "weaver", "passive"}
    predictor = GPPredictor(DT, N, GPOptions())
    h = shipped_hyperparameters()
    np.testing.assert_array_equal(predictor.gp.hyperparameters.lengthscales, h.lengthscales)
    assert not np.allclose(h.lengthscales, GPHyperparameters().lengthscales)  # really fitted, not hand-set


@pytest.mark.parametrize("paired", [True, False])
def test_paired_draws_keep_every_sample_a_double_integrator_trajectory(paired):
    predictor = fed_predictor(GPOptions(paired_draws=paired, n_samples=30), points=40)
    ev_plan = np.tile([8.0 * 12, 1.0, 0.0, 60.0], (N, 1))
    samples = predictor.predict(np.array([40.0 + 8 * 12, 50.0, 0.5, 0.2]), ev_plan).samples
    assert samples is not None
    # Exact for x' = x + dt v + dt^2/2 u, v' = v + dt u, whatever u: x' - x - dt (v + v')/2 = 0.
    for pos, vel in ((0, 1), (2, 3)):
        gap = (
            samples[:, 1:, pos]
            - samples[:, :-1, pos]
            - DT * 0.5 * (samples[:, 1:, vel] + samples[:, :-1, vel])
        )
        scale = np.std(samples[:, -1, pos]) + 1e-12
        if paired:
            assert np.max(np.abs(gap)) < 1e-6 * max(scale, 1.0)
        else:
            assert np.max(np.abs(gap)) > 1e-4 * scale  # independent draws break it


def test_warm_up_predicts_the_fixed_gaussian_model_until_the_gp_has_data():
    options = GPOptions(warmup_points=10)
    fixed = FixedGaussianPredictor(DT, N, options.warmup_accel_std)
    tv = np.array([40.0, 50.0, 0.0, 0.0])
    plan = np.tile([0.0, 0.0, 0.0, 60.0], (N, 1))
    early = fed_predictor(options, points=5)
    assert early.gp.n == 5
    np.testing.assert_array_equal(early.predict(tv, plan).var, fixed.predict(tv, plan).var)
    assert early.predict(tv, plan).samples is None
    late = fed_predictor(options, points=12)
    assert late.predict(tv, plan).samples is not None


def test_estimate_error_raises_the_noise_and_refactorises():
    predictor = fed_predictor(GPOptions(), points=30)
    base = predictor.gp.hyperparameters
    predictor.set_estimate_error(np.zeros(4))
    assert predictor.gp.hyperparameters is base  # no change, no refactorisation
    var = np.array([0.01, 0.02, 0.01, 0.02])
    predictor.set_estimate_error(var)
    h = predictor.gp.hyperparameters
    expected = with_estimate_error(base, var)
    np.testing.assert_allclose(h.noise_var, expected.noise_var)
    assert np.all(h.noise_var >= base.noise_var + 2 * var - 1e-15)
    ratio = h.noise_var / h.signal_var
    np.testing.assert_allclose(ratio, ratio[0])  # one ratio: the outputs still share one factor
    assert predictor.gp.groups == 1
    with pytest.raises(ValueError, match="estimate-error"):
        predictor.set_estimate_error(np.array([np.nan, 0, 0, 0]))


@pytest.mark.slow
def test_online_refits_stay_inside_fixed_bounds_over_1000_steps():
    """Bounds and prior sit around the configured values at every refit; they used to drift 15 000x in 30 steps."""
    predictor = GPPredictor(DT, N, GPOptions(fit_every=10, fit_iters=10, capacity=200))
    predictor.reset(np.random.default_rng(0))
    centre, bounds = predictor.hyperparameters, FitBounds()
    ev, tv = blocker_stream(1000, seed=3)
    fits = []
    for t in range(1001):
        predictor.observe(ev[t], tv[t])
        if t % 10 == 0:
            fits.append(predictor.gp.hyperparameters)
    assert len({id(h) for h in fits}) > 50  # it really refitted, many times
    tied = np.log(centre.noise_var / centre.signal_var).mean()
    for h in fits:
        assert np.all(
            np.abs(np.log(h.lengthscales / centre.lengthscales)) <= np.log(bounds.ell_factor) + 1e-9
        )
        assert np.all(np.abs(np.log(h.signal_var / centre.signal_var)) <= np.log(bounds.signal_factor) + 1e-9)
        assert np.all(np.abs(np.log(h.noise_var / h.signal_var) - tied) <= np.log(bounds.noise_factor) + 1e-9)


def _episode_draws(
    h: GPHyperparameters, episodes: int, n: int, seed: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    from agents.gp import se_ard

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(episodes):
        X = rng.uniform(-3, 3, size=(n, h.input_dim))
        K = se_ard(X, X, h)[0] + h.noise_var[0] * np.eye(n)
        L = np.linalg.cholesky(K)
        Y = np.column_stack(
            [np.sqrt(h.signal_var[d] / h.signal_var[0]) * L @ rng.standard_normal(n) for d in range(4)]
        )
        out.append((X, Y))
    return out


def test_the_summed_episode_fit_is_exact_over_padding_and_recovers_a_known_kernel():
    true = GPHyperparameters(
        lengthscales=np.tile([0.7, 2.5], (4, 1)), signal_var=np.array([1.0, 4.0, 0.25, 1.0]),
        noise_var=0.01 * np.array([1.0, 4.0, 0.25, 1.0]),
    )  # fmt: skip
    sets = _episode_draws(true, episodes=6, n=25, seed=1) + _episode_draws(true, episodes=3, n=9, seed=2)
    start = GPHyperparameters(lengthscales=np.ones((4, 2)), signal_var=np.ones(4), noise_var=0.1 * np.ones(4))
    fitted, nll = fit_shared_hyperparameters(sets, start, iters=100)
    # The objective (sizes 25 and 9, padded to 25) equals the exact sum over the episodes.
    exact = -sum(log_marginal_likelihood(X, Y, fitted).sum() for X, Y in sets) / sum(len(X) for X, _ in sets)
    assert nll == pytest.approx(exact, rel=1e-6, abs=1e-6)
    ratio = np.log(fitted.lengthscales[0] / true.lengthscales[0])
    assert np.all(np.abs(ratio) < np.log(2.0)), fitted.lengthscales[0]
    # The closed-form signal variances maximise the likelihood given the kernel's shape.
    sf2 = signal_variance_mle(sets, fitted)
    for scale in (0.8, 1.25):
        worse = GPHyperparameters(
            lengthscales=fitted.lengthscales, signal_var=sf2 * scale,
            noise_var=fitted.noise_var / fitted.signal_var * sf2 * scale,
        )  # fmt: skip
        best = GPHyperparameters(
            lengthscales=fitted.lengthscales,
            signal_var=sf2,
            noise_var=fitted.noise_var / fitted.signal_var * sf2,
        )
        total = sum(log_marginal_likelihood(X, Y, best).sum() for X, Y in sets)
        assert total > sum(log_marginal_likelihood(X, Y, worse).sum() for X, Y in sets)


def test_summed_fit_rejects_bad_data():
    h = GPHyperparameters(lengthscales=np.ones((4, 2)), signal_var=np.ones(4), noise_var=np.ones(4))
    with pytest.raises(ValueError, match="at least one"):
        fit_shared_hyperparameters([(np.zeros((1, 2)), np.zeros((1, 4)))], h)
    with pytest.raises(ValueError, match="each X"):
        fit_shared_hyperparameters([(np.zeros((5, 3)), np.zeros((5, 4)))], h)


def test_gp_smpc_uses_the_circuit_fit_on_a_circuit_and_the_straight_fit_elsewhere():
    import gymnasium as gym

    import agents
    import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
    from agents.gp.shipped import CIRCUIT_PATH, shipped_card, shipped_hyperparameters

    assert shipped_card(CIRCUIT_PATH)["training"]["families"] == ["circuit"]
    for config, path in (({"track": "Norisring"}, CIRCUIT_PATH), ({}, None)):
        scenario = "circuit" if config else "blocking"
        agent = agents.make("gp_smpc", gym.make("Overtake-v0", scenario=scenario, config=config))
        expected = shipped_hyperparameters(path) if path else shipped_hyperparameters()
        got = agent.predictor.initial_hyperparameters
        assert np.array_equal(got.signal_var, expected.signal_var), scenario
