"""Marginal-likelihood fitting of the SE-ARD hyperparameters (torch, float64).

Maximises, per output d, the log marginal likelihood

    log p(y_d | X) = -1/2 y_d^T K_d^{-1} y_d - 1/2 log det K_d - n/2 log(2 pi),
    K_d = sf2_d R_d(X, X) + (noise_d + jitter sf2_d) I           (the OnlineGP's model)

plus a weak log-normal prior centred at ``init``, over log-parameters that are also
box-bounded around ``init`` (smoothly, ``log p = log p0 + h tanh(u)``). The prior and the
bounds keep a tiny or uninformative data set (a few points, or a TV driving straight)
from sending lengthscales to 0 / infinity or the noise to the signal level.

``tie_outputs=True`` fits one set of lengthscales and one noise/signal ratio for all four
outputs (signal variances stay per output). The result keeps the OnlineGP in its shared
mode (one Cholesky factor for all outputs), which makes adding points and sampling several
times cheaper (``scripts/bench_gp.py``). The fit itself is cheaper too (one factorisation per
step).

Cost: each objective evaluation is one batched Cholesky, O(n^3), plus a closed-form gradient
(see :class:`_GaussianNLL`); the first call in a process also pays torch/autograd's start-up.
``max_points`` bounds the cubic cost. Measured times are in the README.

Threads: this module never changes torch's global thread count; the caller pins it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from agents.gp.features import OUTPUT_DIM
from agents.gp.kernels import GPHyperparameters, se_ard, unit_se_ard

_LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class FitBounds:
    """Multiplicative box around the prior centre (``prior``, default ``init``) and prior widths
    (natural-log units).

    Lengthscales lie in ``[ell0 / ell_factor, ell0 * ell_factor]``, signal variances in
    ``[sf2_0 / signal_factor, sf2_0 * signal_factor]``, noise variances in
    ``[noise0 / noise_factor, noise0 * noise_factor]``. The prior is
    ``N(log p0, prior_std^2)`` per log-parameter.
    """

    ell_factor: float = 20.0
    signal_factor: float = 100.0
    noise_factor: float = 1e3
    ell_prior_std: float = 1.0
    signal_prior_std: float = 1.5
    noise_prior_std: float = 2.0


def log_marginal_likelihood(
    X: np.ndarray, Y: np.ndarray, h: GPHyperparameters, jitter: float = 1e-8
) -> np.ndarray:
    """Exact log marginal likelihood per output, ``(4,)``, of ``X (n, D)``, ``Y (n, 4)`` (numpy)."""
    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    n = X.shape[0]
    K = se_ard(X, X, h) + (h.noise_var + jitter * h.signal_var)[:, None, None] * np.eye(n)
    L = np.linalg.cholesky(K)
    out = np.empty(OUTPUT_DIM)
    for d in range(OUTPUT_DIM):
        a = np.linalg.solve(L[d], Y[:, d])
        out[d] = -0.5 * a @ a - np.log(np.diag(L[d])).sum() - 0.5 * n * _LOG_2PI
    return out


class _GaussianNLL(torch.autograd.Function):
    """``-log N(y; 0, K)`` for a batch ``K (B, n, n)``, ``y (B, n, P)`` (summed), with the closed-form
    gradients ``dNLL/dK = (P K^{-1} - alpha alpha^T) / 2`` and ``dNLL/dy = alpha``, ``alpha = K^{-1} y``.

    torch's generic Cholesky backward is ~4x slower here (several full-matrix ``tril`` and
    elementwise passes); this needs one ``cholesky_inverse``.
    """

    @staticmethod
    def forward(ctx, K: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        n = K.shape[-1]
        L, info = torch.linalg.cholesky_ex(K)
        if bool((info > 0).any()):  # numerically indefinite: regularise this evaluation
            scale = torch.diagonal(K, dim1=-2, dim2=-1).mean(-1)
            L = torch.linalg.cholesky(K + (1e-6 * scale)[:, None, None] * torch.eye(n, dtype=K.dtype))
        alpha = torch.cholesky_solve(y, L)
        logdet = torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)  # (B,)
        P = y.shape[-1]
        value = 0.5 * (y * alpha).sum((-1, -2)) + P * logdet + 0.5 * n * P * _LOG_2PI
        ctx.save_for_backward(L, alpha)
        return value.sum()

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        L, alpha = ctx.saved_tensors
        P = alpha.shape[-1]
        dK = 0.5 * (P * torch.cholesky_inverse(L) - alpha @ alpha.mT)
        return g * dK, g * alpha  # d/dy of y^T K^{-1} y / 2 is alpha


def _neg_lml_independent(
    diff2: torch.Tensor,
    Yt: torch.Tensor,
    log_ell: torch.Tensor,
    log_sf2: torch.Tensor,
    log_sn2: torch.Tensor,
    jitter: float,
) -> torch.Tensor:
    """Sum over outputs of -log p(y_d | X).

    ``diff2 (D, n, n)`` holds the squared coordinate differences (fixed during a fit);
    ``log_ell (4, D)``, ``log_sf2, log_sn2 (4,)``, ``Yt (4, n)``.
    """
    n = Yt.shape[1]
    d2 = torch.einsum("di,inm->dnm", torch.exp(-2.0 * log_ell), diff2)  # (4, n, n)
    sf2 = log_sf2.exp()
    diag = log_sn2.exp() + jitter * sf2
    K = sf2[:, None, None] * torch.exp(-0.5 * d2) + diag[:, None, None] * torch.eye(n, dtype=Yt.dtype)
    return _GaussianNLL.apply(K, Yt[:, :, None])


def _neg_lml_tied(
    diff2: torch.Tensor,
    Yt: torch.Tensor,
    log_ell: torch.Tensor,
    log_sf2: torch.Tensor,
    log_ratio: torch.Tensor,
    jitter: float,
) -> torch.Tensor:
    """Tied model ``K_d = sf2_d A``, ``A = R + (ratio + jitter) I``: ``log_ell (D,)``, ``log_sf2 (4,)``.

    ``-log p(y_d) = y_d^T A^{-1} y_d / (2 sf2_d) + (log det A + n log sf2_d) / 2 + n/2 log 2 pi``;
    the per-output scaling is applied to ``y`` (``y_d / sf_d``) so one factorisation of A serves all.
    """
    n = Yt.shape[1]
    d2 = torch.einsum("i,inm->nm", torch.exp(-2.0 * log_ell), diff2)
    A = torch.exp(-0.5 * d2) + (log_ratio.exp() + jitter) * torch.eye(n, dtype=Yt.dtype)
    ys = (Yt * torch.exp(-0.5 * log_sf2)[:, None]).T  # (n, 4)
    return _GaussianNLL.apply(A[None], ys[None]) + 0.5 * n * log_sf2.sum()


def _log_parameters(h: GPHyperparameters, tie_outputs: bool) -> list[np.ndarray]:
    """``[log lengthscales, log signal variances, log noise (variances or tied ratio)]``."""
    if tie_outputs:
        return [
            np.log(h.lengthscales).mean(axis=0),
            np.log(h.signal_var),
            np.array(np.log(h.noise_var / h.signal_var).mean()),
        ]
    return [np.log(h.lengthscales), np.log(h.signal_var), np.log(h.noise_var)]


class _BoxedLogParameters:
    """Log-parameters kept inside the box around the prior centres, with the log-normal prior.

    Unconstrained ``u``; ``log p = centre + width * tanh(u / width)`` (identity near the centre):
    the bounds are hard. The start is pulled just inside the box around the prior centre.
    """

    def __init__(self, centres: list[np.ndarray], starts: list[np.ndarray], b: FitBounds) -> None:
        self.widths = [math.log(b.ell_factor), math.log(b.signal_factor), math.log(b.noise_factor)]
        self.stds = [b.ell_prior_std, b.signal_prior_std, b.noise_prior_std]
        self.centres = [torch.from_numpy(np.asarray(c, dtype=np.float64)) for c in centres]
        self.us = [
            torch.from_numpy(
                np.asarray(w * np.arctanh(np.clip((np.asarray(s, float) - c) / w, -0.999, 0.999)))
            )
            .to(torch.float64)
            .requires_grad_(True)
            for s, c, w in zip(starts, centres, self.widths, strict=True)
        ]

    def logs(self) -> list[torch.Tensor]:
        return [c + w * torch.tanh(u / w) for c, w, u in zip(self.centres, self.widths, self.us, strict=True)]

    def penalty(self, lp: list[torch.Tensor]) -> torch.Tensor:
        """``-log prior`` (up to a constant) of the log-parameters ``lp``."""
        terms = [
            (0.5 * ((p - c) / s) ** 2).sum() for p, c, s in zip(lp, self.centres, self.stds, strict=True)
        ]
        return torch.stack(terms).sum()


def fit_hyperparameters(
    X: np.ndarray,
    Y: np.ndarray,
    init: GPHyperparameters,
    iters: int = 30,
    method: str = "lbfgs",
    *,
    tie_outputs: bool = False,
    jitter: float = 1e-8,
    bounds: FitBounds | None = None,
    lr: float = 0.05,
    max_points: int | None = None,
    prior: GPHyperparameters | None = None,
) -> GPHyperparameters:
    """Fit the hyperparameters to data ``X (n, D)``, ``Y (n, 4)`` by maximising the marginal likelihood.

    Args:
        X, Y: GP inputs and targets (the residuals the GP learns).
        init: the starting point (warm start: pass the current ones).
        iters: L-BFGS iterations (one ``step`` with ``max_iter=iters``) or Adam steps.
        method: ``"lbfgs"`` (default; strong-Wolfe line search) or ``"adam"``.
        tie_outputs: one lengthscale vector and noise ratio for all outputs (see module doc).
            ``init`` then contributes the mean over outputs of its log lengthscales / ratios.
        jitter: relative diagonal jitter, as in :class:`~agents.gp.online_gp.OnlineGP`.
        bounds: boxes and prior widths; default :class:`FitBounds`.
        lr: Adam learning rate (log-parameter units).
        max_points: fit on the newest ``max_points`` rows only (cost is cubic in n).
        prior: centre of the prior and of the bounds (default: ``init``). Repeated refits must
            pass the *configured* defaults here and warm-start from the last fit with ``init``:
            centring on the last fit lets the bounds drift without limit from refit to refit.

    Returns:
        The fitted :class:`GPHyperparameters`; ``init`` itself if the data set has fewer than 2
        points or the optimiser does not improve the objective (it never makes it worse).
    """
    if method not in ("lbfgs", "adam"):
        raise ValueError(f"method must be 'lbfgs' or 'adam', got {method!r}")
    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != init.input_dim or Y.shape != (X.shape[0], OUTPUT_DIM):
        raise ValueError(f"X must be (n, {init.input_dim}) and Y (n, {OUTPUT_DIM}); got {X.shape}, {Y.shape}")
    if max_points is not None:
        X, Y = X[-max_points:], Y[-max_points:]
    if X.shape[0] < 2:
        return init
    b = bounds or FitBounds()
    diff2 = torch.from_numpy(
        np.ascontiguousarray(((X[:, None, :] - X[None, :, :]) ** 2).transpose(2, 0, 1))
    )  # (D,n,n)
    Yt = torch.from_numpy(np.ascontiguousarray(Y.T))

    nll: Callable[..., torch.Tensor] = _neg_lml_tied if tie_outputs else _neg_lml_independent
    params = _BoxedLogParameters(
        _log_parameters(prior or init, tie_outputs), _log_parameters(init, tie_outputs), b
    )
    us, logs = params.us, params.logs
    n = X.shape[0]

    def objective() -> torch.Tensor:
        lp = logs()
        return (
            nll(diff2, Yt, *lp, jitter) + params.penalty(lp)
        ) / n  # per point: O(1) scale for the optimiser

    with torch.no_grad():
        best_val = float(objective())
    best = [u.detach().clone() for u in us]
    start_val = best_val

    def track(val: float) -> None:
        nonlocal best_val, best
        if math.isfinite(val) and val < best_val:
            best_val = val
            best = [u.detach().clone() for u in us]

    if method == "lbfgs":
        lbfgs = torch.optim.LBFGS(us, lr=1.0, max_iter=iters, line_search_fn="strong_wolfe")

        def closure() -> torch.Tensor:
            lbfgs.zero_grad()
            loss = objective()
            loss.backward()
            track(loss.item())
            return loss

        lbfgs.step(closure)
    else:
        adam = torch.optim.Adam(us, lr=lr)
        for _ in range(iters):
            adam.zero_grad()
            loss = objective()
            loss.backward()
            track(loss.item())
            adam.step()
        with torch.no_grad():
            track(float(objective()))
    if not best_val < start_val:
        return init
    with torch.no_grad():
        for u, v in zip(us, best, strict=True):
            u.copy_(v)
        lp = [p.numpy().copy() for p in logs()]
    if tie_outputs:
        sf2 = np.exp(lp[1])
        return GPHyperparameters(
            lengthscales=np.tile(np.exp(lp[0]), (OUTPUT_DIM, 1)),
            signal_var=sf2,
            noise_var=np.exp(lp[2]) * sf2,
        )
    return GPHyperparameters(lengthscales=np.exp(lp[0]), signal_var=np.exp(lp[1]), noise_var=np.exp(lp[2]))


def fit_shared_hyperparameters(
    datasets: Sequence[tuple[np.ndarray, np.ndarray]],
    prior: GPHyperparameters,
    *,
    init: GPHyperparameters | None = None,
    iters: int = 200,
    jitter: float = 1e-8,
    bounds: FitBounds | None = None,
    max_points: int | None = None,
) -> tuple[GPHyperparameters, float]:
    """Tied hyperparameters that maximise the *summed* marginal likelihood of several data sets.

    Each data set ``(X (n_b, D), Y (n_b, 4))`` is one episode: the online GP starts empty in every
    episode, so the episodes are independent draws from one GP prior with shared hyperparameters
    and the objective is ``sum_b log p(Y_b | X_b) + log prior`` (not one GP on the pooled data,
    which would treat two episodes' points at nearby inputs as the same function). The model is
    the tied one of :func:`fit_hyperparameters` (one lengthscale vector and noise ratio, a signal
    variance per output), with the same box and prior around ``prior`` (the configured centre).

    Episodes are padded to a common size with identity rows and zero targets, which adds nothing
    to the objective; ``max_points`` keeps the newest rows of each. Returns the fit and the mean
    negative log marginal likelihood per point (prior excluded) at the fit.
    """
    sets = [(np.asarray(X, float), np.asarray(Y, float)) for X, Y in datasets]
    sets = [(X[-max_points:], Y[-max_points:]) if max_points else (X, Y) for X, Y in sets]
    sets = [(X, Y) for X, Y in sets if len(X) >= 2]
    if not sets:
        raise ValueError("fit_shared_hyperparameters needs at least one data set with 2 or more points")
    dim = prior.input_dim
    for X, Y in sets:
        if X.ndim != 2 or X.shape[1] != dim or Y.shape != (X.shape[0], OUTPUT_DIM):
            raise ValueError(f"each X must be (n, {dim}) and Y (n, {OUTPUT_DIM}); got {X.shape}, {Y.shape}")
    b = bounds or FitBounds()
    n_max = max(len(X) for X, _ in sets)
    B = len(sets)
    Xp = np.zeros((B, n_max, dim))
    Yp = np.zeros((B, n_max, OUTPUT_DIM))
    mask = np.zeros((B, n_max))
    for i, (X, Y) in enumerate(sets):
        Xp[i, : len(X)], Yp[i, : len(X)], mask[i, : len(X)] = X, Y, 1.0
    Xt, Yt, mt = (torch.from_numpy(a) for a in (Xp, Yp, mask))
    pair = mt[:, :, None] * mt[:, None, :]  # 1 where both points are real
    pad_eye = torch.diag_embed(1.0 - mt)  # identity on the padded rows
    eye = torch.eye(n_max, dtype=torch.float64)
    counts = mt.sum(1)  # (B,)
    total = float(counts.sum())

    params = _BoxedLogParameters(_log_parameters(prior, True), _log_parameters(init or prior, True), b)
    us, logs = params.us, params.logs

    def data_nll(lp: list[torch.Tensor]) -> torch.Tensor:
        log_ell, log_sf2, log_ratio = lp
        Xs = Xt * torch.exp(-log_ell)
        sq = (Xs * Xs).sum(-1)
        d2 = (sq[:, :, None] + sq[:, None, :] - 2.0 * Xs @ Xs.mT).clamp_min(0.0)
        A = pair * torch.exp(-0.5 * d2) + (log_ratio.exp() + jitter) * eye * mt[:, None, :] + pad_eye
        ys = Yt * torch.exp(-0.5 * log_sf2)
        return (
            _GaussianNLL.apply(A, ys)
            + 0.5 * total * log_sf2.sum()
            - 0.5 * (n_max - counts).sum() * 4 * _LOG_2PI
        )

    def objective() -> torch.Tensor:
        lp = logs()
        return (data_nll(lp) + params.penalty(lp)) / total

    lbfgs = torch.optim.LBFGS(us, lr=1.0, max_iter=iters, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        lbfgs.zero_grad()
        loss = objective()
        loss.backward()
        return loss

    lbfgs.step(closure)
    with torch.no_grad():
        lp = logs()
        value = float(data_nll(lp)) / total
        lp_np = [p.numpy().copy() for p in lp]
    sf2 = np.exp(lp_np[1])
    fitted = GPHyperparameters(
        lengthscales=np.tile(np.exp(lp_np[0]), (OUTPUT_DIM, 1)),
        signal_var=sf2,
        noise_var=np.exp(lp_np[2]) * sf2,
    )
    return fitted, value


def signal_variance_mle(
    datasets: Sequence[tuple[np.ndarray, np.ndarray]], h: GPHyperparameters, jitter: float = 1e-8
) -> np.ndarray:
    """Per-output signal variances that maximise the summed likelihood given ``h``'s kernel shape.

    For the tied model ``K_d = sf2_d A`` (``A = R + (ratio + jitter) I``, lengthscales and ratio
    taken from output 0 of ``h``) the maximiser is closed-form:
    ``sf2_d = sum_b y_bd^T A_b^{-1} y_bd / sum_b n_b``. Returns ``(4,)`` (possibly 0 for an
    output whose targets are all 0: the caller floors it).
    """
    ell = np.asarray(h.lengthscales)[0]
    ratio = float(h.noise_var[0] / h.signal_var[0])
    num, count = np.zeros(OUTPUT_DIM), 0
    for X, Y in datasets:
        A = unit_se_ard(X, X, ell) + (ratio + jitter) * np.eye(len(X))
        L = np.linalg.cholesky(A)
        w = np.linalg.solve(L, np.asarray(Y, float))
        num += (w * w).sum(0)
        count += len(X)
    return num / max(count, 1)
