import numpy as np
import pytest

from agents.gp import (
    GPHyperparameters,
    OnlineGP,
    draw_pathwise_functions,
    prior_mean,
    sample_tv_trajectories,
    trajectory_statistics,
)
from agents.gp.sampling import sample_many_tv_trajectories

A_CV = np.array([[1.0, 0.2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]])


@pytest.mark.parametrize("prior_name", ["constant_velocity", "zero"])
def test_naive_equals_batched_sample_for_sample(trained_gp, helpers, prior_name):
    gp, ev, tv = trained_gp
    N, M = 6, 7
    eps = np.random.default_rng(3).standard_normal((N, M, 4))
    plan = helpers.ev_plan_from(ev, N)
    prior = prior_mean(prior_name, helpers.DT)
    a = sample_tv_trajectories(gp, tv, plan, eps, prior, method="naive")
    b = sample_tv_trajectories(gp, tv, plan, eps, prior, method="batched")
    assert a.shape == b.shape == (M, N + 1, 4)
    np.testing.assert_array_equal(b[:, 0], np.tile(tv, (M, 1)))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)
    # the samples are spread (a real test), and a deterministic function of eps
    assert np.all(b[:, -1].std(0) > 1e-3)
    np.testing.assert_array_equal(b, sample_tv_trajectories(gp, tv, plan, eps, prior_name, dt=helpers.DT))


def test_naive_equals_batched_on_empty_gp_and_repeated_inputs(helpers):
    h = GPHyperparameters()
    gp = OnlineGP(h)
    tv = np.array([20.0, 58.0, 0.0, 0.0])
    plan = np.tile([0.0, 0.0, 0.0, 60.0], (5, 1))
    eps = np.random.default_rng(0).standard_normal((5, 4, 4))
    a = sample_tv_trajectories(gp, tv, plan, eps, "zero", method="naive")
    b = sample_tv_trajectories(gp, tv, plan, eps, "zero", method="batched")
    np.testing.assert_allclose(a, b, atol=1e-10)
    # constant features (ignoring the state): every step re-uses the first input, so a sample
    # keeps its first draw (one consistent function) up to the noise-level conditioning:
    # the later draws have std sqrt(noise / (1 + noise/sf2)) ~ 1e-3 sf
    const = lambda ev, tv: np.zeros((np.atleast_2d(tv).shape[0], 7))  # noqa: E731
    c = sample_tv_trajectories(gp, tv, plan, eps, "zero", method="batched", features=const)
    d = np.diff(c, axis=1)
    assert np.all(np.abs(d - d[:, :1]) <= 6e-3 * np.sqrt(h.signal_var))
    assert np.all(np.abs(d[:, 0]) > 0)


def _joint_trajectory_posterior(
    gp: OnlineGP, Z: np.ndarray, tv0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact mean (N+1, 4) and covariance (N+1, 4, N+1, 4) of tv_{k+1} = A tv_k + f(Z_k)."""
    h = gp.hyperparameters
    X, Y = np.asarray(gp.X), np.asarray(gp.Y)
    N = Z.shape[0]
    from agents.gp import se_ard

    Kxx, Kxz, Kzz = se_ard(X, X, h), se_ard(X, Z, h), se_ard(Z, Z, h)
    mu, cov = np.empty((N, 4)), np.zeros((N, 4, N, 4))
    for d in range(4):
        K = Kxx[d] + (h.noise_var[d] + gp.jitter * h.signal_var[d]) * np.eye(len(X))
        mu[:, d] = Kxz[d].T @ np.linalg.solve(K, Y[:, d])
        cov[:, d, :, d] = Kzz[d] - Kxz[d].T @ np.linalg.solve(K, Kxz[d])
    # tv_k = A^k tv0 + sum_{j<k} A^{k-1-j} f_j  -> linear map G (N+1, 4, N, 4)
    G = np.zeros((N + 1, 4, N, 4))
    for k in range(1, N + 1):
        for j in range(k):
            G[k, :, j, :] = np.linalg.matrix_power(A_CV, k - 1 - j)
    mean = np.stack([np.linalg.matrix_power(A_CV, k) @ tv0 for k in range(N + 1)]) + np.einsum(
        "kajb,jb->ka", G, mu
    )
    tcov = np.einsum("kajb,jbid,lcid->kalc", G, cov, G)
    return mean, tcov


def test_samples_follow_the_joint_posterior(trained_gp, helpers):
    """Inputs that depend on the EV plan only make the trajectory a linear map of a Gaussian."""
    gp, ev, tv = trained_gp
    N, M = 5, 20000
    X = np.asarray(gp.X)
    Z = X[-N:] + np.array([2.0, 0.3, 0.01, 0.5, 0.5, 0.3, 0.05])  # near, not on, the data
    plan = np.zeros((N, 4))
    plan[:, 0] = np.arange(N)  # the features below look the input up by ev_plan[k, 0]
    feats = lambda e, t: np.tile(Z[int(e[0])], (np.atleast_2d(t).shape[0], 1))  # noqa: E731
    eps = np.random.default_rng(7).standard_normal((N, M, 4))
    s = sample_tv_trajectories(gp, tv, plan, eps, prior_mean("constant_velocity", 0.2), features=feats)
    mean, tcov = _joint_trajectory_posterior(gp, Z, tv)
    m_hat, v_hat, c_hat = trajectory_statistics(s)
    sd = np.sqrt(np.einsum("kaka->ka", tcov))
    assert np.all(sd[1:] > 0)
    assert np.all(np.abs(m_hat[1:] - mean[1:]) <= 5 * sd[1:] / np.sqrt(M))
    np.testing.assert_allclose(v_hat[1:], sd[1:] ** 2, rtol=0.06)
    # per-step 4x4 covariance (as correlations) and a cross-step covariance
    for k in range(1, N + 1):
        corr_true = tcov[k, :, k, :] / np.outer(sd[k], sd[k])
        corr_hat = c_hat[k] / np.sqrt(np.outer(v_hat[k], v_hat[k]))
        np.testing.assert_allclose(corr_hat, corr_true, atol=0.04)
    dev = s - s.mean(0)
    cross = (dev[:, 2, :, None] * dev[:, N, None, :]).sum(0) / (M - 1)
    np.testing.assert_allclose(
        cross / np.outer(sd[2], sd[N]), tcov[2, :, N, :] / np.outer(sd[2], sd[N]), atol=0.04
    )


def test_pathwise_matches_exact_posterior(trained_gp):
    gp, ev, tv = trained_gp
    X = np.asarray(gp.X)
    Zq = np.vstack(
        [X[-3:] + np.array([1.0, 0.2, 0.01, 0.3, 0.3, 0.2, 0.05]), X[-1] + np.array([30.0, 2, 0, 0, 0, 0, 0])]
    )
    m_ex, v_ex = gp.predict(Zq)
    M = 1500  # sample variance: relative sd sqrt(2 / M) ~ 3.7 %; RFF error ~ 1 / sqrt(F) ~ 2 %
    funcs = draw_pathwise_functions(gp, M, np.random.default_rng(11), n_features=2048)
    vals = np.stack([funcs(np.tile(z, (M, 1))) for z in Zq], axis=1)  # (M, B, 4)
    sd = np.sqrt(v_ex)
    assert np.all(
        np.abs(vals.mean(0) - m_ex) <= 5 * sd / np.sqrt(M) + 1e-3 * np.sqrt(gp.hyperparameters.signal_var)
    )
    np.testing.assert_allclose(vals.var(0, ddof=1), v_ex, rtol=0.15)
    # and inside the trajectory sampler (each sample one function along its path)
    eps = np.zeros((4, 50, 4))
    s = sample_tv_trajectories(
        gp, tv, np.tile(ev, (4, 1)), eps, method="pathwise", rng=np.random.default_rng(0)
    )
    assert s.shape == (50, 5, 4) and np.all(np.isfinite(s))


def test_trajectory_statistics_outer_product():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(30, 3, 4))
    mean, var, cov = trajectory_statistics(s)
    assert mean.shape == (3, 4) and var.shape == (3, 4) and cov.shape == (3, 4, 4)
    for k in range(3):
        np.testing.assert_allclose(cov[k], np.cov(s[:, k, :].T, ddof=1))
        np.testing.assert_allclose(var[k], s[:, k, :].var(0, ddof=1))
    with pytest.raises(ValueError):
        trajectory_statistics(s[:1])


def test_argument_validation(trained_gp):
    gp, ev, tv = trained_gp
    plan, eps = np.tile(ev, (3, 1)), np.zeros((3, 2, 4))
    with pytest.raises(ValueError):
        sample_tv_trajectories(gp, tv, plan, eps, method="exact")
    with pytest.raises(ValueError):
        sample_tv_trajectories(gp, tv, plan, eps, method="pathwise")
    with pytest.raises(ValueError):
        sample_tv_trajectories(gp, tv, plan[:2], eps)
    with pytest.raises(ValueError):
        sample_tv_trajectories(gp, tv[:3], plan, eps)


def test_several_opponents_sample_in_one_pass_exactly_as_one_by_one(hyper, helpers):
    # Three GPs on different data (other TV paths, so other centres and factors): the stacked
    # pass must give each opponent's own samples, not a mix of the others' data.
    gps, tvs = [], []
    for seed in range(3):
        X, Y, ev, tv = helpers.make_transitions(50, seed=seed)
        gp = OnlineGP(hyper, capacity=40)
        for x, y in zip(X + 5.0 * seed, Y * (1 + seed), strict=True):
            gp.add(x, y)
        gps.append(gp)
        tvs.append(tv + np.array([10.0 * seed, 0.0, seed - 1.0, 0.0]))
    N, M = 6, 5
    eps = np.random.default_rng(4).standard_normal((3, N, M, 4))
    plan = helpers.ev_plan_from(ev, N)
    prior = prior_mean("constant_velocity", helpers.DT)
    together = sample_many_tv_trajectories(gps, np.array(tvs), plan, eps, prior)
    one_by_one = np.stack(
        [sample_tv_trajectories(g, t, plan, e, prior) for g, t, e in zip(gps, tvs, eps, strict=True)]
    )
    assert together.shape == (3, M, N + 1, 4)
    np.testing.assert_allclose(together, one_by_one, rtol=0, atol=1e-12)
    assert np.abs(together[0] - together[1]).max() > 1.0  # the opponents really differ
    # one opponent: the very same call, bit for bit
    np.testing.assert_array_equal(
        sample_many_tv_trajectories(gps[:1], np.array(tvs[:1]), plan, eps[:1], prior)[0], one_by_one[0]
    )


def test_several_opponents_need_gps_of_one_size(trained_gp, helpers):
    gp, ev, tv = trained_gp
    small = OnlineGP(gp.hyperparameters, capacity=40)
    small.add(gp.X[0], gp.Y[0])
    eps = np.zeros((2, 3, 4, 4))
    plan = helpers.ev_plan_from(ev, 3)
    with pytest.raises(ValueError, match="same number of points"):
        sample_many_tv_trajectories(
            [gp, small], np.stack([tv, tv]), plan, eps, prior_mean("zero", helpers.DT)
        )
    with pytest.raises(ValueError, match=r"tv0 must be \(2, 4\)"):
        sample_many_tv_trajectories([gp, gp], tv, plan, eps, prior_mean("zero", helpers.DT))
