"""An exact second solve for the MPC QP when OSQP stops at its iteration cap: DAQP's dual
active-set method on the same (dense) problem.

Why: ADMM (OSQP) converges linearly, and some circuit QPs converge very slowly — the
time-varying stages at 60 m/s next to a blocker, for several steps in a row. Measured on 15
``circuit`` episodes (seeds 500–514, GP-SMPC, 0.7.0): 26 of 713 solves ran to OSQP's 10 000
iterations (70–80 ms each on the VM of the README's circuit section) and 11 of them still failed, while
DAQP solves the same problems from a cold start in 24–78 active-set iterations (~1 ms) to
within 3e-11 of OSQP run to 1e-9. The problem is small (``6 N`` variables plus ``N`` slacks,
``~16 N`` rows): a dense active-set method is the natural tool; OSQP stays the first solver
(the paper's), so every solve OSQP finishes is unchanged.

DAQP takes ``min ½ zᵀHz + fᵀz  s.t.  l ≤ Az ≤ u`` with a dense ``A``; rows with ``l = u`` are
passed as equalities (the dynamics). Its automatic proximal regularisation handles the
semi-definite ``H`` (the arc length ``s`` has no cost).
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

EXACT_SOLVER = "daqp"
"""Named in the status of a solve it finished (``"solved (daqp, after maximum iterations reached)"``)."""

PROBED_INFEASIBLE = f"primal infeasible ({EXACT_SOLVER} probe)"
"""Status of a solve that DAQP certified infeasible before OSQP ran (``QPTuning.infeasibility_probe``)."""

UNFINISHED = (osqp.SolverStatus.OSQP_MAX_ITER_REACHED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
"""OSQP statuses of a solve stopped at its iteration cap (not a certificate of anything): the
exact solver may take over."""

_EQUALITY = 5
"""DAQP's ``sense`` flag of an equality row."""

_INFINITY = 1e30
"""DAQP reads bounds beyond ±1e30 as absent."""

_SOLVED = (1, 2)
"""DAQP exit flags of an optimal solution (2: optimal, with a soft constraint violated)."""

_INFEASIBLE = -1


@dataclass(frozen=True)
class ExactSolution:
    """What DAQP returned: ``x`` is meaningful only when ``solved``."""

    solved: bool
    status: str
    x: np.ndarray
    iterations: int


def dense_hessian(p_upper: sp.spmatrix) -> np.ndarray:
    """The full symmetric ``H`` of an upper-triangular ``P`` (OSQP's storage)."""
    p = np.asarray(p_upper.toarray(), dtype=float)
    return p + np.triu(p, 1).T


def solve_exactly(
    hessian: np.ndarray,
    q: np.ndarray,
    a_pattern: sp.csc_matrix,
    a_values: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    iteration_limit: int,
) -> ExactSolution:
    """Solve the QP with DAQP; ``status`` is ``"solved"``, ``"primal infeasible"`` or DAQP's flag.

    The constraint matrix as OSQP holds it: its sparsity ``a_pattern`` and the values in the order
    of ``a_pattern.data`` (as for ``OSQP.update(Ax=...)``)."""
    a = sp.csc_matrix((a_values, a_pattern.indices, a_pattern.indptr), shape=a_pattern.shape)
    a_dense = np.ascontiguousarray(a.toarray())
    lower = np.clip(lo, -_INFINITY, _INFINITY)
    upper = np.clip(hi, -_INFINITY, _INFINITY)
    sense = np.where(lo == hi, _EQUALITY, 0).astype(np.int32)
    x, _, flag, info = daqp.solve(
        hessian, np.asarray(q, dtype=float), a_dense, upper, lower, sense, iter_limit=iteration_limit
    )
    iterations = int(info.get("iterations", 0))
    x = np.asarray(x, dtype=float)
    if flag in _SOLVED and np.all(np.isfinite(x)):
        return ExactSolution(True, "solved", x, iterations)
    status = "primal infeasible" if flag == _INFEASIBLE else f"daqp exit flag {flag}"
    return ExactSolution(False, status, x, iterations)
