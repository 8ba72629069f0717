"""Sequential posterior sampling of TV trajectories (Capone & Hirche 2020).

For every sample ``m`` and step ``k = 0..N-1``::

    z_k    = features(ev_plan[k], tv_k)
    f_k    ~ p(f(z_k) | data, (z_0, f_0), ..., (z_{k-1}, f_{k-1}))   # this sample's own draws
    tv_k+1 = tv_k + prior_mean(ev_plan[k], tv_k) + f_k

so each sample follows one consistent draw of the (residual) dynamics function. The draw
uses the given standard normals: ``f_k = mean_k + sqrt(var_k) * eps[k, m, :]``, which makes
the samples a deterministic function of ``eps``.

Conditioning on a sample's own previous points: the drawn values are latent function values,
so they are conditioned on (almost) exactly: with the nugget ``OWN_POINT_NUGGET x sf2``
(1e-6), not with the data's noise. Each sample is thus one consistent function — the same
input twice gives the same value — while the nugget keeps the sample block positive definite
when a slow horizon repeats nearly the same input. ``"naive"`` is literally "a fresh GP on
data plus the sample's points", ``"batched"`` computes the same numbers incrementally.

Methods:
  * ``"naive"``: reference; per sample, step and output a dense Cholesky of the augmented
    ``(n + k)`` covariance from scratch. O(M N^2 n^3) per call. Tests and benchmarks only.
  * ``"batched"`` (default): all M samples at once (float64; numpy, with torch/MKL for the
    triangular solve), no Python loop over samples; the data factor from
    the :class:`~agents.gp.online_gp.OnlineGP` cache is reused, each step only extends every
    sample's <= N block: per step ``W = L^{-1} R(X, Z)`` (one batched ``trsm``,
    O(M n^2)), the cross terms against the sample's earlier points (O(M n N)) and a
    triangular update of the sample block (O(M N^2)). Same numbers as naive (~1e-9 abs.).
  * ``"pathwise"``: Wilson et al. 2020 decoupled sampling, an *approximation*: a random
    Fourier feature draw of the prior plus the exact pathwise data update
    ``k(z, X) K^{-1} (y - f_prior(X) - e)``, ``e ~ N(0, noise)``; each sample is a function
    evaluated along its trajectory (no per-step conditioning). Its error is the RFF error of
    the prior, O(1/sqrt(n_features)) in the covariance. Uses ``rng``, ignores ``eps``.

Why float64: a sample's own drawn points are conditioned with the nugget ``OWN_POINT_NUGGET``
(1e-6), so the extended covariance has condition numbers up to ~(n + N) / 1e-6 ~ 1e8 (the data
part alone, with the default noise/signal variance ratio 0.01, ~n / 0.01); float32 (eps 6e-8)
would lose every digit of the posterior variance.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np
import torch

from agents.gp.features import INPUT_DIM, OUTPUT_DIM, PriorMean, constant_velocity_prior, gp_features
from agents.gp.features import prior_mean as make_prior
from agents.gp.kernels import HALF_SQDIST_MAX, se_ard
from agents.gp.online_gp import GPCache, OnlineGP
from agents.gp.pathwise import draw_pathwise_functions

Features = Callable[[np.ndarray, np.ndarray], np.ndarray]
OWN_POINT_NUGGET = 1e-6
"""Diagonal (relative to sf2) on a sample's own drawn points: conditioning is noise-free up to it."""
METHODS = ("batched", "naive", "pathwise")


def sample_tv_trajectories(
    gp: OnlineGP,
    tv0: np.ndarray,
    ev_plan: np.ndarray,
    eps: np.ndarray,
    prior_mean: PriorMean | str = "constant_velocity",
    dt: float = 0.2,
    method: str = "batched",
    *,
    rng: np.random.Generator | None = None,
    n_features: int = 512,
    features: Features = gp_features,
) -> np.ndarray:
    """Sample M TV trajectories over N steps from the GP posterior.

    Args:
        gp: the online GP (targets = residuals w.r.t. ``prior_mean``).
        tv0: current TV state ``[x, vx, y, vy]``, shape ``(4,)``.
        ev_plan: ``(N, 4)``; ``ev_plan[k]`` is the EV state used in the GP input at step k
            (the caller passes its previous plan shifted by one step).
        eps: ``(N, M, 4)`` standard normals driving the draws (ignored by ``"pathwise"``).
        prior_mean: callable ``(ev, tv) -> deltas (..., 4)`` or a name for
            :func:`agents.gp.features.prior_mean` (then built with ``dt``).
        dt: control period, only used when ``prior_mean`` is a name.
        method: ``"batched"`` (default), ``"naive"`` or ``"pathwise"``.
        rng: randomness of ``"pathwise"`` (required there).
        n_features: number of random Fourier features of ``"pathwise"``.
        features: ``(ev (4,), tv (M, 4)) -> (M, D)`` GP inputs; default :func:`gp_features`.

    Returns:
        ``(M, N + 1, 4)`` trajectories; ``[:, 0]`` is ``tv0``.
    """
    prior = make_prior(prior_mean, dt) if isinstance(prior_mean, str) else prior_mean
    tv0 = np.asarray(tv0, dtype=np.float64)
    ev_plan = np.asarray(ev_plan, dtype=np.float64)
    eps = np.asarray(eps, dtype=np.float64)
    if tv0.shape != (4,):
        raise ValueError(f"tv0 must be (4,), got {tv0.shape}")
    if eps.ndim != 3 or eps.shape[2] != OUTPUT_DIM:
        raise ValueError(f"eps must be (N, M, 4), got {eps.shape}")
    N, M = eps.shape[:2]
    if ev_plan.shape != (N, 4):
        raise ValueError(f"ev_plan must be ({N}, 4) to match eps, got {ev_plan.shape}")
    if method == "batched":
        return _sample_batched([gp.cache()], tv0[None], ev_plan, eps[None], prior, features)[0]
    if method == "naive":
        return _sample_naive(gp, tv0, ev_plan, eps, prior, features)
    if method == "pathwise":
        if rng is None:
            raise ValueError("method='pathwise' needs rng (a numpy Generator)")
        funcs = draw_pathwise_functions(gp, M, rng, n_features)
        return _rollout(tv0, ev_plan, M, prior, features, lambda k, z: funcs(z))
    raise ValueError(f"unknown method {method!r}; choose from {METHODS}")


def _rollout(
    tv0: np.ndarray,
    ev_plan: np.ndarray,
    M: int,
    prior: PriorMean,
    features: Features,
    draw: Callable[[int, np.ndarray], np.ndarray],
) -> np.ndarray:
    """Shared trajectory loop from ``tv0 (..., 4)`` to ``(..., M, N + 1, 4)``: ``draw(k, z (..., M, D))
    -> f (..., M, 4)`` gives the residual at step k (``...``: no axis, or the opponents).

    With the default features and the constant-velocity prior the two are written into buffers
    kept over the horizon (the same operations, so the same numbers: their generic versions'
    argument checks and allocations cost ~30 µs per step, ~1/10 of the step's sampling)."""
    N = ev_plan.shape[0]
    tv = np.repeat(tv0[..., None, :], M, axis=-2)
    out = np.empty((*tv.shape[:-1], N + 1, 4))
    out[..., 0, :] = tv
    dt = _constant_velocity_dt(prior)
    if features is not gp_features or dt is None:
        for k in range(N):
            z = features(ev_plan[k], tv)
            tv = tv + prior(ev_plan[k], tv) + draw(k, z)
            out[..., k + 1, :] = tv
        return out
    z = np.empty((*tv.shape[:-1], INPUT_DIM))
    step = np.zeros(tv.shape)  # the prior's deltas [vx dt, 0, vy dt, 0]
    for k in range(N):
        ev = ev_plan[k]
        np.subtract(tv[..., 0], ev[0], out=z[..., 0])  # gp_features: [x - s, d, phi, v, vx, y, vy]
        z[..., 1:4] = ev[1:4]
        z[..., 4:7] = tv[..., 1:4]
        np.multiply(tv[..., 1], dt, out=step[..., 0])
        np.multiply(tv[..., 3], dt, out=step[..., 2])
        tv = tv + step + draw(k, z)
        out[..., k + 1, :] = tv
    return out


def _constant_velocity_dt(prior: PriorMean) -> float | None:
    """``dt`` if ``prior`` is :func:`~agents.gp.features.prior_mean`'s constant-velocity prior, else None."""
    if isinstance(prior, functools.partial) and prior.func is constant_velocity_prior and not prior.args:
        dt = prior.keywords.get("dt")
        return float(dt) if isinstance(dt, (int, float)) and len(prior.keywords) == 1 else None
    return None


# --------------------------------------------------------------------------- naive reference
def _sample_naive(
    gp: OnlineGP, tv0: np.ndarray, ev_plan: np.ndarray, eps: np.ndarray, prior: PriorMean, features: Features
) -> np.ndarray:
    """Reference: for every sample, step and output, factorise data + own points from scratch."""
    h = gp.hyperparameters
    diag = h.noise_var + gp.effective_jitter * h.signal_var  # (4,) on the data points
    own_diag = (OWN_POINT_NUGGET + gp.effective_jitter) * h.signal_var  # (4,) on the sample's points
    X, Y = np.asarray(gp.X), np.asarray(gp.Y)
    N, M = eps.shape[:2]
    out = np.empty((M, N + 1, 4))
    for m in range(M):
        tv = tv0.copy()
        out[m, 0] = tv
        Xa, Ya = X, Y  # augmented data: the GP's points, then this sample's (z_j, f_j)
        for k in range(N):
            z = np.asarray(features(ev_plan[k], tv[None, :]), dtype=np.float64).reshape(1, -1)
            nugget = np.concatenate(
                [np.broadcast_to(diag[:, None], (4, len(X))), np.broadcast_to(own_diag[:, None], (4, k))],
                axis=1,
            )
            K = se_ard(Xa, Xa, h) + nugget[:, :, None] * np.eye(Xa.shape[0])  # (4, n+k, n+k)
            kz = se_ard(Xa, z, h)[:, :, 0]  # (4, n+k)
            f = np.empty(4)
            for d in range(4):
                mean: float
                var: float
                if Xa.shape[0] == 0:
                    mean, var = 0.0, float(h.signal_var[d])
                else:
                    L = np.linalg.cholesky(K[d])
                    v = np.linalg.solve(L, kz[d])
                    mean = float(v @ np.linalg.solve(L, Ya[:, d]))
                    var = float(h.signal_var[d] - v @ v)
                f[d] = mean + np.sqrt(max(var, 0.0)) * eps[k, m, d]
            Xa = np.vstack([Xa, z])
            Ya = np.vstack([Ya, f[None, :]])
            tv = tv + prior(ev_plan[k], tv) + f
            out[m, k + 1] = tv
    return out


# --------------------------------------------------------------------------- batched, incremental
def sample_many_tv_trajectories(
    gps: Sequence[OnlineGP],
    tv0: np.ndarray,
    ev_plan: np.ndarray,
    eps: np.ndarray,
    prior: PriorMean,
    features: Features = gp_features,
) -> np.ndarray:
    """:func:`sample_tv_trajectories` (``"batched"``) for ``K`` opponents in one pass.

    Each opponent has its own GP and its own draws, so sample ``m`` of opponent ``o`` is exactly
    ``sample_tv_trajectories(gps[o], tv0[o], ev_plan, eps[o], prior)[m]`` up to rounding (about
    1e-12); with one opponent it *is* that call, bit for bit. The opponents' groups are stacked
    along the group axis, so the per-step work is one batched triangular solve and one set of
    small stacked products for all of them: the per-call overhead, about half the cost of one
    opponent's sampling, is paid once (the reason this exists: K opponents per control step).

    Args:
        gps: the opponents' GPs; they must hold the same number of points and share the group
            layout (:attr:`OnlineGP.groups`).
        tv0: ``(K, 4)`` current TV states.
        ev_plan: ``(N, 4)``, the EV states used in every opponent's GP input.
        eps: ``(K, N, M, 4)`` standard normals, one block per opponent.
        prior: the prior mean ``(ev, tv) -> deltas``.
        features: ``(ev (4,), tv (..., 4)) -> (..., D)``.

    Returns:
        ``(K, M, N + 1, 4)`` trajectories.
    """
    caches = [gp.cache() for gp in gps]
    tv0 = np.asarray(tv0, dtype=np.float64)
    eps = np.asarray(eps, dtype=np.float64)
    n_opp = len(caches)
    if tv0.shape != (n_opp, 4) or eps.ndim != 4 or eps.shape[0] != n_opp or eps.shape[3] != OUTPUT_DIM:
        raise ValueError(
            f"tv0 must be ({n_opp}, 4) and eps ({n_opp}, N, M, 4), got {tv0.shape} and {eps.shape}"
        )
    if len({(c.n, c.groups) for c in caches}) != 1:
        raise ValueError("the GPs must hold the same number of points and output groups")
    return _sample_batched(caches, tv0, np.asarray(ev_plan, dtype=np.float64), eps, prior, features)


def _stacked(caches: Sequence[GPCache], name: str) -> np.ndarray:
    """One cache field stacked along the group axis (no copy for one opponent)."""
    if len(caches) == 1:
        return getattr(caches[0], name)
    return np.concatenate([getattr(c, name) for c in caches])


def _sample_batched(
    caches: Sequence[GPCache],
    tv0: np.ndarray,
    ev_plan: np.ndarray,
    eps: np.ndarray,
    prior: PriorMean,
    features: Features,
) -> np.ndarray:
    """All samples of all opponents at once, in the GPs' unit space (see :mod:`agents.gp.online_gp`).

    ``tv0 (K, 4)``, ``eps (K, N, M, 4)`` -> ``(K, M, N + 1, 4)``. Opponent o's groups are rows
    ``o G .. (o + 1) G - 1`` of the stacked group axis ``GO = K G``; every sample's points live
    in its own opponent's groups.

    For group g (outputs sharing a unit kernel R, factor L, ratio r) and the M current
    points Z, with Zp the sample's earlier points:
      * ``W = L^{-1} R(X, Z)``; data-posterior unit covariance ``S(a, b) = R(a, b) - W_a.W_b``;
      * the sample block ``Ls Ls^T = S(Zp, Zp) + r_own I`` is kept as its inverse ``Ls^{-1}``
        (<= N x N per sample), ``c = Ls^{-1} S(Zp, z)``, unit variance ``v = S(z, z) - c.c``;
      * per output d: ``mean = R(z, X) alpha_d + sf_d c.w_d`` with the whitened residuals
        ``w_d = Ls^{-1} (F_d - mu_d(Zp)) / sf_d``; ``var = sf2_d v``.
    Extending by the new point: ``Ls^{-1}`` gets the row ``[-c^T Ls^{-1}, 1] / delta`` with
    ``delta = sqrt(v + r_own)``, and ``w`` the entry ``sqrt(v) eps / delta``.

    Implementation notes (measured, this is the controller's hot path):
      * kernels are one matmul each: with ``a = [x, -|x|^2/2, -1/2]`` (stored points) and
        ``b = [z, 1, |z|^2]`` (current points; inputs centred and scaled by 1/ell),
        ``a.b = -|x - z|^2 / 2``;
      * per-sample quantities are stacked ``(GO, M, ...)`` so that every small product is one
        stacked numpy matmul (measured 2-4x faster than torch.bmm at these sizes: per-op
        overhead dominates); ``Ls^{-1}`` and ``w`` share one buffer so that
        ``c^T [Ls^{-1} | w]`` is a single matmul. Torch (MKL) is used for the kernel matmul
        and the triangular solve, ~3x faster than OpenBLAS' trsm, through zero-copy views;
      * ``R(X, Z)`` is produced as ``(GO, M, n)``, i.e. column-major ``(GO, n, M)``, which is
        the layout MKL's ``trsm`` works in (no copy).
    """
    c0 = caches[0]
    G, P = c0.outputs.shape
    n_opp, n = len(caches), c0.n
    GO = n_opp * G
    N, M = eps.shape[1:3]
    D = c0.inv_ell.shape[1]
    T = torch.from_numpy
    Xs, xsq = _stacked(caches, "Xs"), _stacked(caches, "xsq")
    XaT = T(np.concatenate([Xs, -0.5 * xsq[..., None], np.full((GO, n, 1), -0.5)], axis=2)).mT
    L = T(_stacked(caches, "L"))  # (GO, n, n)
    alphaT = _stacked(caches, "alpha").transpose(0, 2, 1)  # (GO, n, P)
    inv_ell = _stacked(caches, "inv_ell")[:, None, :]  # (GO, 1, D)
    # each group's centre (its opponent's): (D,) for one opponent, (GO, 1, D) for several
    centre = (
        c0.centre if n_opp == 1 else np.repeat(np.stack([c.centre for c in caches]), G, axis=0)[:, None, :]
    )
    own_jitter = np.concatenate([c.ratio - (c.noise_var / c.signal_var)[c.outputs[:, 0]] for c in caches])
    r_own = (OWN_POINT_NUGGET + own_jitter)[:, None]  # (GO, 1); the GPs' own jitter plus the nugget
    sf = np.sqrt(_stacked(caches, "signal_var_gp"))[:, None, :]  # (GO, 1, P)
    # eps[o, k] is (M, 4) and outputs flatten (G, P) -> 0..3: arrange as (N, GO, M, P)
    eps_a = np.ascontiguousarray(eps.reshape(n_opp, N, M, G, P).transpose(1, 0, 3, 2, 4).reshape(N, GO, M, P))
    Ah = np.empty((GO, M, N, D + 2))  # a-vectors of the sample's earlier points
    Ah[..., D + 1] = -0.5
    Wh_np = np.empty((GO, M, N, n))  # W rows: Wh[:, :, j] = (L^{-1} R(X, z_j))^T
    # Cw[..., j, :N] = row j of Ls^{-1}; Cw[..., j, N:] = w_j (whitened residual of draw j)
    Cw = np.zeros((GO, M, N, N + P))
    b = torch.ones(GO, M, D + 2, dtype=torch.float64)  # b-vectors of the current points
    b_np = b.numpy()
    fbuf = np.empty((GO, M, P))

    def draw(k: int, z: np.ndarray) -> np.ndarray:
        # z (K, M, D): opponent o's points serve its G groups
        z = np.asarray(z, dtype=np.float64)
        Zs = b_np[..., :D]  # (GO, M, D), written in place: every numpy call here costs ~1 µs
        np.subtract(z[0] if n_opp == 1 else np.repeat(z, G, axis=0), centre, out=Zs)
        np.multiply(Zs, inv_ell, out=Zs)
        zz = np.vecdot(Zs, Zs, out=b_np[..., D + 1])
        Ah[:, :, k, :D] = Zs
        np.multiply(zz, -0.5, out=Ah[:, :, k, D])
        if n:
            # At k = 0 every sample starts from tv0: one column serves all (saves 1/N of the work)
            bk = b[:, :1] if k == 0 and (z == z[:, :1]).all() else b
            # a.b <= 0 up to rounding; exp(+1e-16) is harmless, so only the lower clamp
            Rt = torch.bmm(bk, XaT).clamp_min_(-HALF_SQDIST_MAX).exp_()  # (GO, M, n) = R(X, Z)^T
            W = torch.linalg.solve_triangular(L, Rt.mT, upper=False)  # the O(M n^2) part
            Wk = Wh_np[:, :, k]  # (GO, M, n)
            Wk[...] = W.mT.numpy()  # broadcasts the single column at k = 0
            mean = Rt.numpy() @ alphaT  # (GO, 1, P) at k = 0: broadcast where it is used
            v = 1.0 - np.vecdot(Wk, Wk)
        else:
            mean = np.zeros((GO, M, P))
            v = np.ones((GO, M))
        if k:
            S = Ah[:, :, :k] @ b_np[..., None]  # (GO, M, k, 1): exp(clip(., -max, 0)) in place
            np.maximum(S, -HALF_SQDIST_MAX, out=S)
            np.minimum(S, 0.0, out=S)
            np.exp(S, out=S)
            if n:
                S -= Wh_np[:, :, :k] @ Wk[..., None]  # S(Zp, z) = R(Zp, z) - W_p . W_z
            Ck = Cw[:, :, :k]  # (GO, M, k, N + P)
            cv = Ck[..., :k] @ S  # (GO, M, k, 1)
            cvT = cv.swapaxes(-1, -2)
            proj = (cvT @ Ck)[:, :, 0]  # (GO, M, N + P): [c^T Ls^{-1} | c^T w]
            v = v - (cvT @ cv)[:, :, 0, 0]
            mean = mean + sf * proj[..., N:]
        v = np.maximum(v, 0.0)
        sv = np.sqrt(v)
        e = eps_a[k]  # (GO, M, P)
        np.multiply(sf * sv[..., None], e, out=fbuf)
        np.add(fbuf, mean, out=fbuf)
        inv_delta = 1.0 / np.sqrt(v + r_own)  # (GO, M)
        Cw[:, :, k, N:] = (sv * inv_delta)[..., None] * e
        if k:
            Cw[:, :, k, :k] = proj[..., :k] * (-inv_delta)[..., None]
        Cw[:, :, k, k] = inv_delta
        # (GO, M, P) -> (K, G, M, P) -> (K, M, G P): each opponent's 4 outputs in order
        return fbuf.reshape(n_opp, G, M, P).transpose(0, 2, 1, 3).reshape(n_opp, M, OUTPUT_DIM)

    return _rollout(tv0, ev_plan, M, prior, features, draw)


# --------------------------------------------------------------------------- statistics
def trajectory_statistics(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step sample mean, variance and covariance of trajectories ``(M, N+1, 4)``.

    Returns ``mean (N+1, 4)``, ``var (N+1, 4)`` and ``cov (N+1, 4, 4)`` with the covariance
    the *outer* product ``sum_m (xi - mean)(xi - mean)^T / (M - 1)`` (the paper's formula
    has the transposes swapped, which would give a scalar). ``var`` is the diagonal of
    ``cov``; both use ddof = 1 (M >= 2 required).
    """
    samples = np.asarray(samples, dtype=np.float64)
    M = samples.shape[0]
    if samples.ndim != 3 or M < 2:
        raise ValueError(f"samples must be (M >= 2, N+1, S), got {samples.shape}")
    mean = samples.mean(axis=0)
    dev = samples - mean
    cov = np.einsum("mki,mkj->kij", dev, dev) / (M - 1)
    var = np.einsum("kii->ki", cov).copy()
    return mean, var, cov
