import numpy as np
import pytest

from agents.gp import GPHyperparameters, OnlineGP, se_ard


def dense_posterior(X, Y, Xq, h, jitter):
    """Textbook GP posterior of the latent f (no noise), one output at a time, via np.linalg.solve."""
    mean, var = np.empty((len(Xq), 4)), np.empty((len(Xq), 4))
    K = se_ard(X, X, h)
    Kq = se_ard(X, Xq, h)
    for d in range(4):
        Kd = K[d] + (h.noise_var[d] + jitter * h.signal_var[d]) * np.eye(len(X))
        mean[:, d] = Kq[d].T @ np.linalg.solve(Kd, Y[:, d])
        var[:, d] = h.signal_var[d] - np.einsum("nb,nb->b", Kq[d], np.linalg.solve(Kd, Kq[d]))
    return mean, var


def test_posterior_matches_dense_computation(hyper, helpers):
    X, Y, _, _ = helpers.make_transitions(50)
    gp = OnlineGP(hyper, capacity=100)
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    assert gp.groups == (1 if hyper == GPHyperparameters() else 4)
    Xq = np.vstack([X[::5] + 0.1, X[-1] + np.array([3.0, 0.5, 0.02, 1.0, -1.0, 0.3, 0.1])])
    m, v = gp.predict(Xq)
    m_ref, v_ref = dense_posterior(X, Y, Xq, hyper, gp.jitter)
    scale = np.sqrt(hyper.signal_var)
    np.testing.assert_allclose(m / scale, m_ref / scale, atol=1e-7)
    np.testing.assert_allclose(v / hyper.signal_var, np.maximum(v_ref, 0) / hyper.signal_var, atol=1e-9)


@pytest.mark.parametrize("capacity", [1, 7, 30])
def test_incremental_equals_rebuild_and_fresh_gp(hyper, capacity, helpers):
    X, Y, _, _ = helpers.make_transitions(70)
    gp = OnlineGP(hyper, capacity=capacity)
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    assert gp.n == capacity and gp.n_fallbacks == 0
    np.testing.assert_array_equal(gp.X, X[-capacity:])
    np.testing.assert_array_equal(gp.Y, Y[-capacity:])
    fresh = OnlineGP(hyper, capacity=capacity)
    for x, y in zip(X[-capacity:], Y[-capacity:], strict=True):
        fresh.add(x, y)
    Xq = X[-12:] + 0.05
    m1, v1 = gp.predict(Xq)
    L1 = np.tril(gp.L)
    gp.rebuild()
    m2, v2 = gp.predict(Xq)
    m3, v3 = fresh.predict(Xq)
    scale = np.sqrt(hyper.signal_var)
    for m, v in ((m2, v2), (m3, v3)):
        np.testing.assert_allclose(m1 / scale, m / scale, atol=1e-8)
        np.testing.assert_allclose(v1 / hyper.signal_var, v / hyper.signal_var, atol=1e-10)
    np.testing.assert_allclose(L1, gp.L, atol=1e-9)
    np.testing.assert_allclose(L1, np.tril(fresh.L), atol=1e-9)
    assert np.all(np.triu(gp.L, 1) == 0)


def test_long_run_does_not_drift(helpers):
    X, Y, _, _ = helpers.make_transitions(1500)
    gp = OnlineGP(capacity=50)
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    L_inc = np.tril(gp.L)
    gp.rebuild()
    assert np.abs(L_inc - gp.L).max() < 1e-8


def test_empty_gp_is_the_prior_and_far_points_revert_to_it(helpers):
    h = helpers.distinct_hyperparameters()
    gp = OnlineGP(h)
    m, v = gp.predict(np.zeros((3, 7)))
    assert np.all(m == 0) and np.allclose(v, h.signal_var)
    X, Y, _, _ = helpers.make_transitions(30)
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    m, v = gp.predict(X + np.array([1e6, 0, 0, 0, 0, 0, 0]))
    assert np.all(np.isfinite(m)) and np.all(np.isfinite(v))
    np.testing.assert_allclose(m, 0, atol=1e-12)
    np.testing.assert_allclose(v, np.tile(h.signal_var, (30, 1)))
    m, v = gp.predict(X)  # at the data: tiny but never negative
    assert np.all(v >= 0) and np.all(v < 1e-3 * h.signal_var)


def test_duplicate_points_stay_positive_definite(helpers):
    gp = OnlineGP(capacity=20)
    x = np.array([20.0, 0, 0, 60, 58, 0, 0])
    for i in range(50):
        gp.add(x, np.full(4, 1e-3 * (i % 3)))
    assert gp.n_fallbacks == 0 and np.all(np.isfinite(gp.L))
    m, v = gp.predict(x[None])
    np.testing.assert_allclose(m[0], 1e-3 * np.mean([i % 3 for i in range(30, 50)]), rtol=1e-3)
    assert np.all(v >= 0)


def test_fallback_rebuilds_with_more_jitter(monkeypatch, helpers):
    import agents.gp.online_gp as og

    X, Y, _, _ = helpers.make_transitions(30)
    gp = OnlineGP(capacity=10)
    for x, y in zip(X[:10], Y[:10], strict=True):
        gp.add(x, y)
    monkeypatch.setattr(og, "_drop_first_into", lambda L, out, scratch: False)
    gp.add(X[10], Y[10])
    assert gp.n_fallbacks == 1 and gp.effective_jitter == pytest.approx(10 * gp.jitter)
    ref = OnlineGP(capacity=10, jitter=10 * gp.jitter)
    for x, y in zip(X[1:11], Y[1:11], strict=True):
        ref.add(x, y)
    np.testing.assert_allclose(gp.predict(X[:5])[0], ref.predict(X[:5])[0], atol=1e-12)


def test_set_hyperparameters_refactorises(helpers):
    X, Y, _, _ = helpers.make_transitions(25)
    gp = OnlineGP(capacity=30)
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    assert gp.groups == 1
    h = helpers.distinct_hyperparameters()
    gp.set_hyperparameters(h)
    assert gp.groups == 4 and gp.hyperparameters is h
    ref = OnlineGP(h, capacity=30)
    for x, y in zip(X, Y, strict=True):
        ref.add(x, y)
    np.testing.assert_allclose(gp.predict(X)[0], ref.predict(X)[0], atol=1e-12)
    np.testing.assert_allclose(gp.predict(X)[1], ref.predict(X)[1], atol=1e-14)
    # equal hyperparameters but shared=False: same numbers through the 4-group path
    g4 = OnlineGP(capacity=30, shared=False)
    for x, y in zip(X, Y, strict=True):
        g4.add(x, y)
    gp.set_hyperparameters(GPHyperparameters())
    assert g4.groups == 4 and gp.groups == 1
    np.testing.assert_allclose(gp.predict(X + 0.1)[0], g4.predict(X + 0.1)[0], atol=1e-12)


def test_input_validation(helpers):
    gp = OnlineGP()
    with pytest.raises(ValueError):
        gp.add(np.zeros(6), np.zeros(4))
    with pytest.raises(ValueError):
        gp.add(np.zeros(7), np.array([0, 0, np.nan, 0]))
    with pytest.raises(ValueError):
        gp.predict(np.zeros((2, 5)))
    with pytest.raises(ValueError):
        OnlineGP(capacity=0)
    assert gp.X.shape == (0, 7) and not gp.X.flags.writeable
