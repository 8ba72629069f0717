"""The online sensor-noise estimate: recovery on synthetic data, exact zero without noise, the
filter and the GP following it, and the closed loop told the wrong noise level."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.smpc.estimation import SensorNoiseEstimator, TVKalmanFilter, changed_materially
from gp_overtake_env.dynamics import tv_advance

DT = 0.2


def _trajectory(steps: int, rng: np.random.Generator, smooth: bool = True) -> np.ndarray:
    """True TV states ``(steps + 1, 4)`` of the env's double integrator under random inputs.

    ``smooth``: a random walk of the input (like the env's saturated feedback); otherwise a new
    uniform input every step (the worst case for the velocity estimate).
    """
    states = np.empty((steps + 1, 4))
    states[0] = (1.0e4, 50.0, -1.0, 0.0)  # far down the road: rounding must not look like noise
    u = np.zeros(2)
    for t in range(steps):
        u = np.clip(u + rng.normal(0.0, 0.1, 2), -3.0, 3.0) if smooth else rng.uniform(-3.0, 3.0, 2)
        states[t + 1] = tv_advance(*states[t], u[0], u[1], DT)
    return states


def _estimate(measurements: np.ndarray, prior=0.0, weight: float = 0.0) -> SensorNoiseEstimator:
    est = SensorNoiseEstimator(DT, np.broadcast_to(prior, (4,)), prior_weight=weight)
    for z in measurements:
        est.update(z)
    return est


def test_the_residual_is_exactly_zero_for_the_true_states():
    """The premise: r_t = x' - x - dt (vx + vx') / 2 vanishes for the double integrator."""
    s = _trajectory(50, np.random.default_rng(0))
    for p, v in ((0, 1), (2, 3)):
        r = s[1:, p] - s[:-1, p] - 0.5 * DT * (s[1:, v] + s[:-1, v])
        assert np.max(np.abs(r)) < 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_estimator_recovers_a_known_noise_after_a_hundred_steps(seed):
    rng = np.random.default_rng(seed)
    sigma = np.array([0.3, 0.2, 0.1, 0.15])
    z = _trajectory(100, rng) + rng.normal(0.0, 1.0, (101, 4)) * sigma
    est = _estimate(z)
    assert est.noisy and est.residuals == 100
    # About 10 % standard error per channel after 100 steps (see the module docstring).
    np.testing.assert_allclose(est.std, sigma, rtol=0.3)


def test_under_a_jumping_input_the_velocity_noise_errs_on_the_safe_side():
    """A new input every step breaks the smoothness the velocity estimate assumes: its noise comes
    out too large, never too small; the position noise stays exact (no assumption there)."""
    rng = np.random.default_rng(3)
    sigma = np.array([0.2, 0.2, 0.2, 0.2])
    z = _trajectory(300, rng, smooth=False) + rng.normal(0.0, 1.0, (301, 4)) * sigma
    est = _estimate(z)
    np.testing.assert_allclose(est.std[[0, 2]], 0.2, rtol=0.15)
    assert np.all(est.std[[1, 3]] > 0.2)


def test_noise_free_data_give_exactly_zero_even_against_a_noisy_prior():
    z = _trajectory(100, np.random.default_rng(4))
    assert np.array_equal(_estimate(z).std, np.zeros(4))
    est = SensorNoiseEstimator(DT, np.full(4, 0.2), prior_weight=10.0)
    est.update(z[0])
    assert np.array_equal(est.std, np.full(4, 0.2)), "no residual yet: the prior"
    for zz in z[1:3]:
        est.update(zz)
    assert np.array_equal(est.std, np.zeros(4)) and not est.noisy, "two exact residuals: noise-free"


def test_each_axis_is_decided_on_its_own():
    rng = np.random.default_rng(5)
    z = _trajectory(60, rng)
    z[:, 2] += rng.normal(0.0, 0.2, len(z))  # noise on y only
    std = _estimate(z).std
    assert std[0] == 0.0 and std[1] == 0.0, "x is exact"
    assert std[2] > 0.1


def test_a_zero_prior_is_refuted_by_the_first_noisy_residual():
    rng = np.random.default_rng(6)
    z = _trajectory(2, rng) + rng.normal(0.0, 0.2, (3, 4))
    est = SensorNoiseEstimator(DT, np.zeros(4), prior_weight=10.0)
    est.update(z[0])
    assert not est.noisy
    est.update(z[1])
    assert est.noisy and est.std[0] > 0.0, "one residual far above rounding is certain evidence"


def test_a_positive_prior_counts_as_pseudo_steps():
    rng = np.random.default_rng(7)
    z = _trajectory(40, rng) + rng.normal(0.0, 0.2, (41, 4))
    data = _estimate(z).std  # the data alone
    weighted = _estimate(z, prior=0.5, weight=40.0).std
    # Position channels: 40 residuals and 40 pseudo-steps weigh the same.
    np.testing.assert_allclose(weighted[[0, 2]] ** 2, 0.5 * (0.25 + data[[0, 2]] ** 2))


def test_changed_materially():
    assert changed_materially(np.zeros(4), np.array([0.0, 0.0, 1e-3, 0.0]))
    assert not changed_materially(np.full(4, 0.2), np.full(4, 0.21))
    assert changed_materially(np.full(4, 0.2), np.array([0.2, 0.2, 0.3, 0.2]))


def test_the_filter_measurement_covariance_follows_set_measurement_std():
    kf = TVKalmanFilter(DT, (1.0, 0.4), np.zeros(4))
    np.testing.assert_allclose(np.diag(kf.r), 1e-12)  # floored: a zero channel would be singular
    kf.set_measurement_std(np.array([0.2, 0.1, 0.3, 0.0]))
    np.testing.assert_allclose(np.diag(kf.r), [0.04, 0.01, 0.09, 1e-12])
    small, large = TVKalmanFilter(DT, (1.0, 0.4), 0.05), TVKalmanFilter(DT, (1.0, 0.4), 0.3)
    assert np.all(np.diag(small.steady_state_covariance()) < np.diag(large.steady_state_covariance()))


# --- the agent ------------------------------------------------------------------------------
def _spy_estimate_error(agent) -> list[np.ndarray]:
    calls: list[np.ndarray] = []
    told = agent.predictor.set_estimate_error

    def spy(var):
        calls.append(np.array(var))
        return told(var)

    agent.predictor.set_estimate_error = spy
    return calls


def test_on_the_noise_free_paper_scenario_nothing_changes():
    """No filter at any step, the GP told 0 once, and the closed loop identical to the one that
    reads the (zero) noise from the config."""
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env)
    calls = _spy_estimate_error(agent)
    filters: list[object] = []
    estimated = agents.run_episode(
        env, agent, seed=0, keep_diagnostics=True, callback=lambda _: filters.append(agent.tv_filter)
    )
    assert estimated.outcome == "overtaken"
    assert filters and all(f is None for f in filters)
    assert len(calls) == 1 and np.array_equal(calls[0], np.zeros(4)), "told once, at reset"
    assert all(np.array_equal(d.sensor_noise_estimate, np.zeros(4)) for d in estimated.diagnostics)
    configured = agents.run_episode(env, agents.make("gp_smpc", env, sensor_noise="config"), seed=0)
    assert np.array_equal(estimated.ev_states, configured.ev_states)
    assert np.array_equal(estimated.actions, configured.actions)


def test_noise_switches_the_filter_on_and_the_gp_is_told_a_few_times():
    env = gym.make("Overtake-v0", scenario="noisy")
    agent = agents.make("gp_smpc", env, sensor_noise_prior=0.0)
    assert agent.tv_filter is None, "told noise-free: no filter to start with"
    calls = _spy_estimate_error(agent)
    episode = agents.run_episode(env, agent, seed=2, keep_diagnostics=True)
    last = episode.diagnostics[-1]
    assert agent.tv_filter is not None
    np.testing.assert_allclose(np.sqrt(np.diag(agent.tv_filter.r)), last.sensor_noise_estimate)
    np.testing.assert_allclose(last.sensor_noise_estimate, 0.2, rtol=0.35)
    assert np.array_equal(calls[0], np.zeros(4)) and np.all(calls[-1] > 0)
    assert len(calls) <= 12 < episode.steps, "told on material changes only, not every step"


def test_config_mode_reads_the_noise_and_estimate_mode_takes_it_as_the_prior():
    env = gym.make("Overtake-v0", scenario="noisy")
    assert np.array_equal(agents.make("gp_smpc", env, sensor_noise="config").noise_std, np.full(4, 0.2))
    agent = agents.make("mpc", env)
    assert agent.noise_estimator is not None and np.array_equal(agent.noise_std, np.full(4, 0.2))
    assert agents.make("mpc", env, sensor_noise_prior=(0.1, 0.0, 0.1, 0.0)).noise_std[1] == 0.0
    with pytest.raises(agents.AgentOptionError, match="sensor_noise_prior"):
        agents.make("mpc", env, sensor_noise_prior=-0.1)
    with pytest.raises(agents.AgentOptionError, match="sensor_noise"):
        agents.make("mpc", env, sensor_noise="oracle")


@pytest.mark.parametrize("seed", range(6))
def test_told_no_noise_under_real_noise_it_still_overtakes_safely(seed):
    """The prior is wrong (0 under a real 0.2): the estimate finds the noise, the filter follows."""
    env = gym.make("Overtake-v0", scenario="noisy")
    agent = agents.make("gp_smpc", env, sensor_noise_prior=0.0)
    episode = agents.run_episode(env, agent, seed=seed)
    assert episode.outcome not in ("collision", "off_road"), f"seed {seed}: {episode.outcome}"
