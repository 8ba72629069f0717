"""The MPC's EV prediction model: linearised at the current state, discretised exactly.

The paper (``problem.tex``) linearises the kinematic bicycle at ``xi* = xi_0``, ``u* = 0``
and discretises with period ``T``:

    xi_{k+1} = xi_0 + g_d + A_d (xi_k - xi_0) + B_d u_k

We discretise the affine model ``xi' = f(xi_0, 0) + A_c (xi - xi_0) + B_c u`` *exactly* under a
zero-order hold (one matrix exponential of the augmented matrix), so ``g_d`` is the exact
integral of the drift rather than the paper's Euler ``T f(xi_0, 0)``. At 60 m/s Euler
understates the one-step effect of steering on ``d`` about fourfold (it misses the ``v T^2/2``
term through the heading), which makes the closed loop oscillate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from gp_overtake_env.dynamics import ev_derivative, ev_jacobians
from gp_overtake_env.frenet_batched import ev_linearization_frenet_batched


@dataclass(frozen=True)
class DiscreteModel:
    """``xi_{k+1} = xi_0 + g_d + A_d (xi_k - xi_0) + B_d u_k`` about ``xi_0``."""

    xi0: np.ndarray
    a_d: np.ndarray
    b_d: np.ndarray
    g_d: np.ndarray

    def step(self, xi: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.xi0 + self.g_d + self.a_d @ (xi - self.xi0) + self.b_d @ u

    def rollout(self, inputs: np.ndarray) -> np.ndarray:
        """States ``(N+1, 4)`` from ``xi_0`` under ``inputs (N, 2)``."""
        states = [self.xi0]
        for u in inputs:
            states.append(self.step(states[-1], u))
        return np.array(states)


@dataclass(frozen=True)
class StageModel:
    """A time-varying linear model ``xi_{k+1} = a_d[k] xi_k + b_d[k] u_k + c_d[k]``, ``k = 0..N-1``
    (:func:`linearize_along`'s; a circuit's :class:`~agents.smpc.circuit_stages.CircuitStages` holds
    one too): ``a_d (N, 4, 4)``, ``b_d (N, 4, 2)``, ``c_d (N, 4)``, absolute ``s``."""

    a_d: np.ndarray
    b_d: np.ndarray
    c_d: np.ndarray

    def check(self, n: int) -> None:
        """Raise ``ValueError`` unless the arrays are finite with horizon ``n``'s shapes."""
        for name, shape in (("a_d", (n, 4, 4)), ("b_d", (n, 4, 2)), ("c_d", (n, 4))):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise ValueError(f"StageModel.{name} must be finite with shape {shape}, got {value.shape}")

    def shifted(self, s0: float) -> StageModel:
        """The same model where ``s`` is measured from ``s0``: ``xi = xi_rel + s0 e_s``, so ``c``
        gains ``s0 (A e_s - e_s)``."""
        shift = self.a_d[:, :, 0].copy()
        shift[:, 0] -= 1.0
        return StageModel(a_d=self.a_d, b_d=self.b_d, c_d=self.c_d + s0 * shift)


def linearize_discretize(xi0: np.ndarray, dt: float, l_f: float, l_r: float) -> DiscreteModel:
    """Exact zero-order-hold discretisation of the EV model linearised at ``(xi0, u=0)``."""
    xi0 = np.asarray(xi0, dtype=float)
    u0 = np.zeros(2)
    a_c, b_c = ev_jacobians(xi0, u0, l_f, l_r)
    f0 = ev_derivative(xi0, u0, l_f, l_r)
    f0[3] = 0.0  # v' = a = 0 at u* = 0 (ignore the standstill rule's kink)
    aug = np.zeros((7, 7))
    aug[:4, :4] = a_c
    aug[:4, 4:6] = b_c
    aug[:4, 6] = f0
    phi = expm(aug * dt)
    return DiscreteModel(xi0=xi0, a_d=phi[:4, :4], b_d=phi[:4, 4:6], g_d=phi[:4, 6])


_TAYLOR_ORDER = 12
"""Terms of :func:`expm_batched`'s series after scaling to norm <= 1/2 (error below 1e-15 relative)."""


def expm_batched(matrices: np.ndarray) -> np.ndarray:
    """``exp`` of each of ``(K, n, n)`` matrices: scaling and squaring of a Taylor series.

    One set of batched products for all of a horizon's stages: at ``K = 10`` of 7x7 about ten times
    faster than ten ``scipy.linalg.expm`` calls, and as exact (a test checks it against scipy):
    after scaling by ``2^-j`` to an infinity norm of at most 1/2 the series' remainder is below
    ``0.5^13 / 13!``.
    """
    norm = float(np.abs(matrices).sum(axis=-1).max()) if matrices.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    scaled = matrices / (2.0**squarings)
    out = np.zeros(matrices.shape)
    diagonal = np.arange(matrices.shape[-1])
    out[..., diagonal, diagonal] = 1.0
    term = out.copy()
    for k in range(1, _TAYLOR_ORDER + 1):
        term = term @ scaled
        term /= k
        out += term
    for _ in range(squarings):
        out = out @ out
    return out


def discretize_affine(
    a_c: np.ndarray, b_c: np.ndarray, f0: np.ndarray, xi_bar: np.ndarray, u_bar: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of ``xi' = f0 + A_c (xi - xi_bar) + B_c (u - u_bar)``, batched.

    ``a_c (K, 4, 4)``, ``b_c (K, 4, 2)``, ``f0``/``xi_bar (K, 4)``, ``u_bar (K, 2)``. Returns
    ``(A_d, B_d, c_d)`` with ``xi_{k+1} = A_d xi_k + B_d u_k + c_d`` per stage.
    """
    aug = np.zeros((len(a_c), 7, 7))
    aug[:, :4, :4] = a_c
    aug[:, :4, 4:6] = b_c
    aug[:, :4, 6] = f0
    phi = expm_batched(aug * dt)
    a_d, b_d, g_d = phi[:, :4, :4], phi[:, :4, 4:6], phi[:, :4, 6]
    c_d = xi_bar + g_d - np.einsum("kij,kj->ki", a_d, xi_bar) - np.einsum("kij,kj->ki", b_d, u_bar)
    return a_d, b_d, c_d


def linearize_along(
    states: np.ndarray,
    inputs: np.ndarray,
    dt: float,
    l_f: float,
    l_r: float,
    kappa: np.ndarray,
    dkappa_ds: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Frenet EV model (SPEC §9) linearised at each stage of a plan, discretised exactly.

    ``states (N, 4)``: the linearisation points ``xi_bar_k`` (absolute ``s``), ``inputs (N, 2)``:
    ``u_bar_k``; ``kappa``, ``dkappa_ds (N,)``: the curvature and its derivative at each ``s_k``
    (:meth:`~agents.road.AgentRoad.kappa_along`, :meth:`~agents.road.AgentRoad.dkappa_along`).
    Returns ``a_d (N, 4, 4)``, ``b_d (N, 4, 2)``, ``c_d (N, 4)`` for
    :class:`~agents.smpc.qp.CircuitStages`. On a straight stretch (``κ = 0``) each stage is the
    paper's model linearised at that point. All stages at once
    (:func:`~gp_overtake_env.frenet_batched.ev_linearization_frenet_batched`: per stage the
    numbers of :func:`~gp_overtake_env.frenet.ev_jacobians_frenet` and
    :func:`~gp_overtake_env.frenet.ev_derivative_frenet`).
    """
    states, inputs = np.asarray(states, dtype=float), np.asarray(inputs, dtype=float)
    f0, a_c, b_c = ev_linearization_frenet_batched(states, inputs, kappa, dkappa_ds, l_f, l_r)
    f0[:, 3] = inputs[:, 0]  # the smooth model's v' = a (no standstill kink)
    return discretize_affine(a_c, b_c, f0, states, inputs, dt)
