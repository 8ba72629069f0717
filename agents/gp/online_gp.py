"""Online GP regression with a bounded FIFO data set and an incrementally updated Cholesky factor.

Four independent GPs (one per TV state delta) share the inputs. Each is stored in *unit
space*: with ``R_d`` the unit-variance SE kernel of output ``d`` and
``r_d = noise_var_d / sf2_d + jitter``, ``K_d + noise_d I ~= sf2_d (R_d + r_d I)``, so the
factor ``L_d L_d^T = R_d + r_d I`` and ``alpha_d = (R_d + r_d I)^{-1} y_d`` give

    mean_d(z) = R_d(z, X) alpha_d,      var_d(z) = sf2_d (1 - |L_d^{-1} R_d(X, z)|^2).

When all outputs have the same lengthscales and the same ``r_d`` (true for the defaults),
the four unit-space factors are identical: the GP keeps a single *group* (``G = 1``) and
every triangular solve is shared by the 4 outputs (4x cheaper prediction and sampling).
Otherwise ``G = 4`` groups of one output each. ``outputs[g]`` lists the outputs of group g.

Updates per :meth:`OnlineGP.add` are O(n^2) (never a refactorisation):
  * append: new Cholesky row ``[c^T, sqrt(1 + r - c.c)]`` with ``c = L^{-1} R(X, x_new)``;
  * FIFO eviction of the oldest point (row/column 0): the trailing block must satisfy
    ``L' L'^T = L22 L22^T + l21 l21^T``, a rank-1 *update* (always well posed), done with
    the closed form ``L' = L22 chol(I + p p^T)``, ``p = L22^{-1} l21`` whose factor is
    ``G_jj = sqrt(t_j / t_{j-1})``, ``G_ij = p_i p_j / sqrt(t_j t_{j-1})`` (i > j),
    ``t_j = 1 + sum_{i<=j} p_i^2`` -- vectorised with a cumulative sum instead of a Python
    loop of Givens rotations;
  * ``alpha`` re-solved with two triangular solves (O(n^2)).
If an update loses positive definiteness (non-finite or non-positive pivot) the GP rebuilds
from scratch with 10x the jitter and counts it in :attr:`OnlineGP.n_fallbacks`. Over 5000
FIFO steps the incremental factor stays within ~1e-10 of a fresh factorisation (no drift).

Cost: O(n^2) per add and per eviction, about 3x more with four output groups than with one
(measured by ``scripts/bench_gp.py``, numbers in the README); the eviction pass is memory-bound
(five passes over the (G, n, n) factor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from agents.gp.features import OUTPUT_DIM
from agents.gp.kernels import HALF_SQDIST_MAX, GPHyperparameters, sq_dist


def solve_lower(L: np.ndarray, B: np.ndarray, transpose: bool = False) -> np.ndarray:
    """Batched triangular solve ``L^{-1} B`` (or ``L^{-T} B``): ``(G, n, n), (G, n, k) -> (G, n, k)``.

    Goes through torch (zero-copy views), whose MKL ``trsm`` is ~3x faster than the
    OpenBLAS one behind scipy on this machine, and does all groups in one call.
    """
    if L.shape[-1] == 0:
        return np.zeros_like(B)
    Lt = torch.from_numpy(np.ascontiguousarray(L))
    Bt = torch.from_numpy(np.ascontiguousarray(B))
    if transpose:
        return torch.linalg.solve_triangular(Lt.mT, Bt, upper=True).numpy()
    return torch.linalg.solve_triangular(Lt, Bt, upper=False).numpy()


def _drop_first_into(L: torch.Tensor, out: torch.Tensor, scratch: np.ndarray) -> bool:
    """Factor of ``K[1:, 1:]`` from the factor ``L (G, n, n)`` of K, written into ``out (G, n-1, n-1)``.

    ``K[1:, 1:] = L22 L22^T + l21 l21^T = L22 (I + p p^T) L22^T`` with ``p = L22^{-1} l21``, so
    the new factor is ``L22 Gm`` with ``Gm = chol(I + p p^T)`` known in closed form (module
    docstring). Column j of ``L22 Gm`` is ``L22[:, j] g_j + beta_j sum_{k > j} L22[:, k] p_k``;
    the sum is ``total_i - cumsum_j`` of ``Q = L22 * p`` along rows, which is *exactly* 0 on
    and above the diagonal (the cumsum adds exact zeros there), so ``out`` stays lower
    triangular. Five elementwise passes over the matrix; O(n^2). ``scratch`` is a ``(G, n-1, n-1)``
    work array. Returns False if a pivot is not positive and finite.

    The elementwise steps run in numpy (each torch call costs several µs more at these sizes); the
    triangular solve, the cumulative sum (about 3x faster in torch), the square roots and the fused
    multiply-add stay in torch, whose rounding of the last two differs from numpy's (the factor
    is bit for bit the one of 0.12.6).
    """
    G, n = L.shape[0], L.shape[1]
    L_np = L.numpy()
    rhs = np.zeros((G, n, 1))
    rhs[:, 0, 0] = L_np[:, 0, 0]
    x = torch.linalg.solve_triangular(L, torch.from_numpy(rhs), upper=False).numpy()  # L x = l11 e_0
    p = -x[:, 1:, 0]  # x = [1, -p]
    t = 1.0 + torch.cumsum(torch.from_numpy(p * p), 1).numpy()
    t_prev = np.empty_like(t)
    t_prev[:, :1] = 1.0  # (a slice: with capacity 1 there is nothing left)
    t_prev[:, 1:] = t[:, :-1]
    sqrt = torch.sqrt  # torch's, not numpy's: the two round ~1 % of square roots differently
    g = sqrt(torch.from_numpy(t / t_prev)).numpy()[:, None, :]
    beta = (p / sqrt(torch.from_numpy(t * t_prev)).numpy())[:, None, :]
    L22 = L_np[:, 1:, 1:]
    np.multiply(L22, p[:, None, :], out=scratch)
    torch.from_numpy(scratch).cumsum_(2)
    total = scratch[:, :, -1:].copy()
    np.subtract(total, scratch, out=scratch)  # C_ij = sum_{k > j} L_ik p_k
    out_np = out.numpy()
    np.multiply(L22, g, out=out_np)
    out.addcmul_(torch.from_numpy(scratch), torch.from_numpy(beta))
    diag = np.diagonal(out_np, axis1=1, axis2=2)
    return bool((diag > 0.0).all()) and bool(np.isfinite(diag).all())


@dataclass(frozen=True)
class GPCache:
    """Snapshot of everything prediction and sampling need (unit space). Treat as read-only:
    the arrays are the GP's own (no copies) and valid until the next :meth:`OnlineGP.add`.

    Shapes (``G`` groups, ``P = 4 / G`` outputs per group, ``n`` points, ``D`` inputs):
    ``X (n, D)``, ``Y (n, 4)``, ``centre (D,)`` (mean of X), ``inv_ell (G, D)``,
    ``Xs (G, n, D)`` = (X - centre) / ell, ``xsq (G, n)`` = |Xs|^2, ``L (G, n, n)`` lower
    triangular, ``alpha (G, P, n)``, ``ratio (G,)`` = r, ``signal_var (4,)``, ``noise_var (4,)``, ``outputs (G, P)`` output indices of each group
    (always ``[[0, 1, 2, 3]]`` or ``[[0], [1], [2], [3]]``, so flattening (G, P) gives 0..3).
    """

    X: np.ndarray
    Y: np.ndarray
    centre: np.ndarray
    inv_ell: np.ndarray
    Xs: np.ndarray
    xsq: np.ndarray
    L: np.ndarray
    alpha: np.ndarray
    ratio: np.ndarray
    signal_var: np.ndarray
    noise_var: np.ndarray
    outputs: np.ndarray

    @property
    def n(self) -> int:
        return int(self.X.shape[0])

    @property
    def groups(self) -> int:
        return int(self.L.shape[0])

    @property
    def signal_var_gp(self) -> np.ndarray:
        """``sf2`` arranged as ``(G, P)``."""
        return self.signal_var[self.outputs]


class OnlineGP:
    """Four independent SE-ARD GPs on a bounded FIFO data set, updated in O(n^2) per point.

    Targets ``y`` are whatever the GP should learn -- in this project the residual
    ``tv_{n+1} - tv_n - prior_mean(ev_n, tv_n)`` (see :func:`agents.gp.features.training_pair`);
    the GP itself has zero prior mean.

    Args:
        hyperparameters: kernel and noise parameters.
        capacity: maximum number of stored points; the oldest is evicted beyond it.
        jitter: added to the diagonal *relative to the signal variance* (``jitter * sf2_d``),
            on top of ``noise_var``, so it is scale-free (the outputs' sf2 are ~1e-4).
        shared: ``"auto"`` shares one factor across outputs when the hyperparameters allow
            it (identical lengthscales and noise/signal ratios); ``False`` never does.
    """

    def __init__(
        self,
        hyperparameters: GPHyperparameters | None = None,
        capacity: int = 200,
        jitter: float = 1e-8,
        shared: str | bool = "auto",
    ) -> None:
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        if not (np.isfinite(jitter) and jitter >= 0):
            raise ValueError("jitter must be finite and >= 0")
        if shared not in ("auto", False):
            raise ValueError("shared must be 'auto' or False")
        self.capacity = int(capacity)
        self.jitter = float(jitter)
        self.shared = shared
        #: number of times an incremental update failed and the GP was rebuilt with more jitter
        self.n_fallbacks = 0
        h = hyperparameters if hyperparameters is not None else GPHyperparameters()
        self._n = 0
        self._buffers: list[torch.Tensor] = []
        self._X = np.empty((self.capacity, h.input_dim))
        self._Y = np.empty((self.capacity, OUTPUT_DIM))
        self._set_h(h)
        self.rebuild()

    # ------------------------------------------------------------------ properties
    @property
    def hyperparameters(self) -> GPHyperparameters:
        return self._h

    @property
    def n(self) -> int:
        """Current number of data points."""
        return self._n

    @property
    def input_dim(self) -> int:
        return self._X.shape[1]

    @property
    def X(self) -> np.ndarray:
        """Read-only view of the inputs, oldest first, ``(n, D)``."""
        v = self._X[: self._n]
        v.flags.writeable = False
        return v

    @property
    def Y(self) -> np.ndarray:
        """Read-only view of the targets, oldest first, ``(n, 4)``."""
        v = self._Y[: self._n]
        v.flags.writeable = False
        return v

    @property
    def groups(self) -> int:
        """1 if the 4 outputs share one factor, else 4."""
        return self._outputs.shape[0]

    @property
    def effective_jitter(self) -> float:
        """The relative jitter in use (grows 10x per fallback; reset by set_hyperparameters)."""
        return self._jitter_eff

    @property
    def L(self) -> np.ndarray:
        """Unit-space Cholesky factors ``(4, n, n)`` per output (``K_d + s2 I = sf2_d L_d L_d^T``)."""
        return self._L[self._group_of]

    # ------------------------------------------------------------------ set-up
    def _set_h(self, h: GPHyperparameters) -> None:
        if h.input_dim != self._X.shape[1]:
            raise ValueError(f"hyperparameters have D={h.input_dim}, data D={self._X.shape[1]}")
        self._h = h
        self._jitter_eff = self.jitter
        ratio = h.noise_var / h.signal_var
        can_share = np.allclose(h.lengthscales, h.lengthscales[0], rtol=1e-12, atol=0) and np.allclose(
            ratio, ratio[0], rtol=1e-12, atol=0
        )
        if self.shared == "auto" and can_share:
            self._outputs = np.arange(OUTPUT_DIM)[None, :]  # (1, 4)
        else:
            self._outputs = np.arange(OUTPUT_DIM)[:, None]  # (4, 1)
        G = self._outputs.shape[0]
        self._group_of = np.repeat(np.arange(G), OUTPUT_DIM // G)
        first = self._outputs[:, 0]
        self._inv_ell = 1.0 / h.lengthscales[first]  # (G, D)
        self._noise_ratio = ratio[first]  # (G,)

    def _ratio(self) -> np.ndarray:
        return self._noise_ratio + self._jitter_eff

    def set_hyperparameters(self, h: GPHyperparameters) -> None:
        """Change the hyperparameters (one full refactorisation of the stored data)."""
        self._set_h(h)
        self.rebuild()

    def rebuild(self) -> None:
        """Full refactorisation from the stored data (O(n^3)); also the fallback path."""
        while True:
            Xs = self._X[: self._n][None, :, :] * self._inv_ell[:, None, :]  # (G, n, D)
            K = np.exp(-0.5 * sq_dist(Xs, Xs))  # sq_dist centres internally
            idx = np.arange(self._n)
            K[:, idx, idx] = 1.0 + self._ratio()[:, None]
            try:
                L = np.linalg.cholesky(K)
            except np.linalg.LinAlgError:
                L = None
            if L is not None and np.all(np.isfinite(L)):
                break
            self._jitter_eff = max(10.0 * self._jitter_eff, 1e-12)
            self.n_fallbacks += 1
        self._L = np.ascontiguousarray(L)  # (G, n, n); only the lower triangle is ever read
        self._refresh()

    def _refresh(self) -> None:
        """Recompute the O(n) / O(n^2) caches from the data and the factor."""
        n = self._n
        # Centred scaled inputs: the SE kernel is translation invariant, and centring keeps
        # the |a|^2 + |b|^2 - 2ab distance formula accurate (see kernels.sq_dist). O(n D).
        self._centre = self._X[:n].mean(axis=0) if n else np.zeros(self.input_dim)
        self._Xs = np.ascontiguousarray((self._X[:n] - self._centre)[None] * self._inv_ell[:, None, :])
        # (G, P, n): the targets of each group's outputs as right-hand sides
        rhs = np.ascontiguousarray(self._Y[:n].T[self._outputs].transpose(0, 2, 1))  # (G, n, P)
        a = solve_lower(self._L, solve_lower(self._L, rhs), transpose=True)
        self._alpha = np.ascontiguousarray(a.transpose(0, 2, 1))
        self._xsq = np.einsum("gnd,gnd->gn", self._Xs, self._Xs)
        self._cache: GPCache | None = None

    # ------------------------------------------------------------------ updates
    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Add one point ``x (D,)``, ``y (4,)``; evicts the oldest point when full. O(n^2).

        At capacity the factor alternates between two preallocated buffers (a fresh 1.3 MB
        array per step pays page faults comparable to the update itself), so a :class:`GPCache`
        is valid until the next call of ``add`` only.
        """
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        y = np.asarray(y, dtype=np.float64).reshape(-1)
        if x.shape != (self.input_dim,) or y.shape != (OUTPUT_DIM,):
            raise ValueError(f"expected x ({self.input_dim},), y ({OUTPUT_DIM},); got {x.shape}, {y.shape}")
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            raise ValueError("x and y must be finite")
        L = torch.from_numpy(self._L)
        G, n = L.shape[0], self._n
        ok = True
        if n == self.capacity:
            m = n - 1
            out, scratch = self._next_buffer(G, n)
            ok = _drop_first_into(L, out[:, :m, :m], scratch)
            self._X[:m] = self._X[1:n].copy()
            self._Y[:m] = self._Y[1:n].copy()
        else:
            m = n
            out = torch.empty(G, n + 1, n + 1, dtype=torch.float64)
            out[:, :n, :n] = L
        # New last row [c^T, sqrt(1 + r - c.c)], c = L'^{-1} k. Solving with the full buffer
        # (last row set to e_m for now) keeps the solve on a contiguous matrix.
        out_np = out.numpy()
        out_np[:, :m, m] = 0.0
        out_np[:, m, :] = 0.0
        out_np[:, m, m] = 1.0
        diff = (self._X[:m] - x)[None] * self._inv_ell[:, None, :]  # (G, m, D), direct: exact
        rhs = np.zeros((G, m + 1, 1))
        half_d2 = np.minimum(0.5 * (diff * diff).sum(-1), HALF_SQDIST_MAX)
        rhs[:, :m, 0] = np.exp(-half_d2)
        c = torch.linalg.solve_triangular(out, torch.from_numpy(rhs), upper=False)[:, :m, 0]
        piv2 = 1.0 + self._ratio() - (c * c).sum(1).numpy()  # torch's sum: its rounding, as always
        c_np = c.numpy()
        out_np[:, m, :m] = c_np
        out_np[:, m, m] = torch.from_numpy(np.maximum(piv2, 0.0)).sqrt().numpy()  # torch's sqrt, as before
        # NaNs anywhere in a row reach its diagonal through the cumulative sums / the solve
        ok = ok and bool((piv2 > 0.0).all()) and bool(np.isfinite(c_np).all())
        self._L = out.numpy()
        self._X[m] = x
        self._Y[m] = y
        self._n = m + 1
        if ok:
            self._refresh()
        else:
            self.n_fallbacks += 1
            self._jitter_eff = max(10.0 * self._jitter_eff, 1e-12)
            self.rebuild()

    def _next_buffer(self, G: int, n: int) -> tuple[torch.Tensor, np.ndarray]:
        """One of two persistent ``(G, n, n)`` buffers, never the one holding the current factor,
        and a persistent ``(G, n - 1, n - 1)`` work array for the eviction."""
        bufs = self._buffers
        if not bufs or bufs[0].shape != (G, n, n):
            bufs[:] = [torch.empty(G, n, n, dtype=torch.float64) for _ in range(2)]
            self._scratch = np.empty((G, n - 1, n - 1))
        cur = self._L.__array_interface__["data"][0]
        out = bufs[0] if bufs[0].data_ptr() != cur else bufs[1]
        return out, self._scratch

    # ------------------------------------------------------------------ queries
    def cache(self) -> GPCache:
        """The current :class:`GPCache` (built once per data/hyperparameter change)."""
        if self._cache is None:
            h = self._h
            arrays = {
                "X": self.X,
                "Y": self.Y,
                "centre": self._centre,
                "inv_ell": self._inv_ell,
                "Xs": self._Xs,
                "xsq": self._xsq,
                "L": self._L,
                "alpha": self._alpha,
                "ratio": self._ratio(),
                "signal_var": h.signal_var,
                "noise_var": h.noise_var,
                "outputs": self._outputs,
            }
            self._cache = GPCache(**arrays)
        return self._cache

    def predict(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of the latent f (no noise) at ``Xq (B, D)``: ``mean (B, 4)``, ``var (B, 4)``.

        Empty GP: mean 0, var sf2 (the prior). Variances are clipped at 0 and tend to sf2
        (finite) far from the data.
        """
        Xq = np.atleast_2d(np.asarray(Xq, dtype=np.float64))
        if Xq.ndim != 2 or Xq.shape[1] != self.input_dim:
            raise ValueError(f"Xq must be (B, {self.input_dim}), got {Xq.shape}")
        B = Xq.shape[0]
        sf2 = self._h.signal_var
        if self._n == 0:
            return np.zeros((B, OUTPUT_DIM)), np.tile(sf2, (B, 1))
        Zs = (Xq - self._centre)[None] * self._inv_ell[:, None, :]  # (G, B, D)
        d2 = self._xsq[:, :, None] + (Zs * Zs).sum(-1)[:, None, :] - 2.0 * self._Xs @ Zs.transpose(0, 2, 1)
        Rq = np.exp(-0.5 * np.clip(d2, 0.0, 2.0 * HALF_SQDIST_MAX))  # (G, n, B)
        mean = (self._alpha @ Rq).reshape(OUTPUT_DIM, B)  # (G, P, B) -> (4, B)
        W = solve_lower(self._L, Rq)
        var_unit = 1.0 - np.einsum("gnb,gnb->gb", W, W)  # (G, B)
        var = sf2[:, None] * var_unit[self._group_of]
        return mean.T.copy(), np.maximum(var, 0.0).T.copy()
