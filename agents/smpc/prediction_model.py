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

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from gp_overtake_env.dynamics import ev_derivative, ev_jacobians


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
