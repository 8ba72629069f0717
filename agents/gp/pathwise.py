"""Pathwise (decoupled) posterior function draws of the TV dynamics GP (Wilson et al. 2020): the
``"pathwise"`` method of :func:`agents.gp.sampling.sample_tv_trajectories`, an approximation."""

from __future__ import annotations

import numpy as np
import torch

from agents.gp.features import OUTPUT_DIM
from agents.gp.kernels import HALF_SQDIST_MAX
from agents.gp.online_gp import GPCache, OnlineGP, solve_lower


class PathwiseFunctions:
    """M approximate posterior function draws ``f^m(z) = f_prior^m(z) + k(z, X) v^m``, all outputs.

    ``f_prior^m`` is a random-Fourier-feature draw of the SE-ARD prior,
    ``sf sqrt(2/F) cos(Omega z + b) . w^m`` with ``Omega ~ N(0, diag(1/ell^2))``,
    ``b ~ U(0, 2 pi)``, ``w^m ~ N(0, I_F)`` (one basis per output group shared by the samples,
    weights per sample and output), and ``v^m = K^{-1} (y - f_prior^m(X) - e^m)`` with
    ``e^m ~ N(0, noise)``: the exact pathwise (Matheron) update of Wilson et al. 2020.
    Computed in the GP's unit space (targets divided by sf, noise ratio r). Only the prior
    part is approximate (RFF error ~ 1/sqrt(F) in the prior covariance); the mean is exact
    in expectation. Evaluating a draw costs O(F + n) per point with no conditioning.
    """

    def __init__(self, c: GPCache, n_samples: int, rng: np.random.Generator, n_features: int = 512) -> None:
        G, P = c.outputs.shape
        F, M, n = int(n_features), int(n_samples), c.n
        D = c.inv_ell.shape[1]
        self._c, self._M = c, M
        self._omegaT = (rng.standard_normal((G, F, D)) * c.inv_ell[:, None, :]).transpose(0, 2, 1)  # (G,D,F)
        self._b = rng.uniform(0.0, 2.0 * np.pi, (G, 1, F))
        self._scale = np.sqrt(2.0 / F)
        w = rng.standard_normal((G, M, P, F))  # unit-space prior weights
        self._w = w
        self._v = None
        if n:
            phi_x = self._phi(c.X - c.centre)  # (G, n, F)
            wmat = w.reshape(G, M * P, F).transpose(0, 2, 1)  # (G, F, M*P)
            # (G, n, M*P): prior draws at the data
            f_x = (torch.from_numpy(phi_x) @ torch.from_numpy(wmat)).numpy()
            e = rng.standard_normal((G, n, M * P)) * np.sqrt(c.ratio)[:, None, None]
            y = (c.Y / np.sqrt(c.signal_var))[:, c.outputs]  # (n, G, P) unit-space targets
            rhs = np.tile(y.transpose(1, 0, 2), (1, 1, M)) - f_x - e  # columns ordered (m, p)
            v = solve_lower(c.L, solve_lower(c.L, rhs), transpose=True)  # (G, n, M*P)
            self._v = np.ascontiguousarray(v.reshape(G, n, M, P).transpose(0, 2, 3, 1))  # (G, M, P, n)

    def _phi(self, z: np.ndarray) -> np.ndarray:
        """Centred inputs ``(B, D) -> (G, B, F)`` random Fourier features."""
        arg = z @ self._omegaT + self._b
        # torch's vectorised cos is ~15x faster than numpy's for float64 on this machine
        torch.from_numpy(arg).cos_().mul_(self._scale)
        return arg

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Evaluate sample m at its own point ``z[m]``: ``z (M, D) -> f (M, 4)``."""
        c = self._c
        G, P = c.outputs.shape
        zc = np.asarray(z, dtype=np.float64) - c.centre
        f = (self._w @ self._phi(zc)[..., None])[..., 0]  # (G, M, P)
        if self._v is not None:
            zs = zc[None] * c.inv_ell[:, None, :]  # (G, M, D)
            d2 = np.vecdot(zs, zs)[:, :, None] + c.xsq[:, None, :] - 2.0 * zs @ c.Xs.transpose(0, 2, 1)
            R = np.exp(-0.5 * np.clip(d2, 0.0, 2.0 * HALF_SQDIST_MAX))  # (G, M, n)
            f = f + (self._v @ R[..., None])[..., 0]
        f = f * np.sqrt(c.signal_var_gp)[:, None, :]
        return f.transpose(1, 0, 2).reshape(-1, OUTPUT_DIM)


def draw_pathwise_functions(
    gp: OnlineGP, n_samples: int, rng: np.random.Generator, n_features: int = 512
) -> PathwiseFunctions:
    """Draw ``n_samples`` approximate posterior functions of ``gp`` (see :class:`PathwiseFunctions`)."""
    return PathwiseFunctions(gp.cache(), n_samples, rng, n_features)
