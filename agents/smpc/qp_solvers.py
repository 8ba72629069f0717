"""The solvers behind one :meth:`~agents.smpc.qp.OvertakeQP.solve`: :class:`SolverSteps`, a mixin of
:class:`~agents.smpc.qp.OvertakeQP`.

OSQP (the paper's solver) answers every QP. DAQP's exact active-set method
(:mod:`agents.smpc.exact_qp`, ~0.5 ms on these problems) steps in where OSQP is slow to answer:

* **the exact rescue** (``QPTuning.exact_rescue``; on circuits, and with hard rows against one
  opponent): OSQP stops unfinished at its cap, DAQP solves the same problem and its answer is used;
* **the infeasibility probe** (``QPTuning.infeasibility_probe``; hard rows against several opponents on
  the straight road, where the rescue is off): DAQP only *decides* whether the problem has a solution.

  - the first solve after a step that recovered (``probe``: it fails more often than not) asks DAQP
    first;
  - any other runs OSQP for ``QPTuning.probe_after`` iterations and asks DAQP if OSQP has not finished.

  DAQP's certificate of infeasibility ends the solve (OSQP's warm start then stays where it was). A problem
  DAQP solves is OSQP's to answer, from where it stopped, for at most ``probe_after`` more iterations —
  DAQP's solution is not used: with several opponents on the straight road it solves hard problems OSQP
  gives up on, whose tight plans the recovery would have replaced (``QPTuning.exact_rescue``).

* **the exact plan of least violation** (``QPTuning.exact_least_violation``; several opponents on the
  straight road): the recovery's soft problem (rows at ``MIN_VIOLATION_PENALTY`` per metre) is DAQP's to
  solve, OSQP's only if DAQP finds no solution. Its penalty dwarfs the cost, so OSQP's tolerance left a
  wide set of plans "optimal": it took 600 iterations at the median and up to its 10 000 cap, and which
  plan it returned depended on its warm start — so on every solve before it. The exact optimum is unique
  (the cost is strictly convex in the inputs and the slacks) and depends on the problem alone.

Measured on 0.21.0 (every hard solve of 40 ``mixed_traffic`` and 40 ``train`` episodes of ``mpc`` with three
opponents, 5 577 solves, and 12 ``train`` episodes of GP-SMPC, 1 109): DAQP solved every problem OSQP
solved and certified infeasible every one OSQP certified, so the probe changes no verdict OSQP reaches; of
the problems OSQP left unfinished at its cap, DAQP certified most infeasible (120 of 129 for GP-SMPC).
OSQP needs 600–2500 iterations (2–9 ms) to certify or give up on those, DAQP ~0.5 ms. With the probe, of
84 solves OSQP went on with after DAQP found a solution, 75 ran to the old cap of 2500 iterations
unsolved and 6 solved within 675–950 iterations (3 more in 1500–2475 with ``mpc``): hence the bound on
going on. The episodes still differ from 0.21.0's after the first probed solve: OSQP's warm start for
the next solve is another iterate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from agents.smpc.exact_qp import EXACT_SOLVER, PROBED_INFEASIBLE, UNFINISHED, ExactSolution, solve_exactly
from agents.smpc.qp_settings import QPTuning

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""One QP's data as OSQP is updated with it: ``(q, A values, l, u)``."""


@dataclass(frozen=True)
class SolverAnswer:
    """What the solvers returned for one QP: ``z`` and ``objective`` only when ``solved``."""

    solved: bool
    status: str
    iterations: int
    z: np.ndarray | None = None
    objective: float = np.nan


class SolverSteps:
    """OSQP, then DAQP where it applies (module docstring); counts every solve, rescue and probe."""

    tuning: QPTuning
    a_matrix: sp.csc_matrix
    _hessian: np.ndarray
    _solver: osqp.OSQP | None
    _max_iter: int
    solve_count: int
    rescue_count: int
    probe_count: int
    exact_count: int

    def _set_max_iter(self, solver: osqp.OSQP, max_iter: int) -> None:
        if max_iter != self._max_iter:  # update_settings costs ~50 µs: only when it changes
            solver.update_settings(max_iter=max_iter)
            self._max_iter = max_iter

    def _exactly(self, problem: Problem) -> ExactSolution:
        q, a_values, lo, hi = problem
        return solve_exactly(self._hessian, q, self.a_matrix, a_values, lo, hi, self.tuning.rescue_max_iter)

    def _certified_infeasible(self, problem: Problem) -> int | None:
        """DAQP's iterations if it certifies ``problem`` infeasible, else None."""
        self.probe_count += 1
        exact = self._exactly(problem)
        return exact.iterations if exact.status == "primal infeasible" else None

    def _run_solvers(
        self, problem: Problem, max_iter: int, rescue: bool, probe: bool | None, exact_first: bool = False
    ) -> SolverAnswer:
        """Solve ``problem = (q, A values, l, u)``: OSQP for at most ``max_iter`` iterations, the exact
        rescue if ``rescue``; ``probe``: None (no probe), True (DAQP first), False (DAQP after
        ``QPTuning.probe_after`` OSQP iterations); ``exact_first``: DAQP's solution if it finds one,
        OSQP only if not (``QPTuning.exact_least_violation``)."""
        if self._solver is None:
            raise RuntimeError("OvertakeQP.solve before reset(): OSQP is set up in reset")
        solver, tuning = self._solver, self.tuning
        if exact_first:
            self.exact_count += 1
            exact = self._exactly(problem)
            if exact.solved:
                return self._exact_answer(problem, exact, f"solved ({EXACT_SOLVER})", exact.iterations)
        if probe:
            certified = self._certified_infeasible(problem)
            if certified is not None:
                return SolverAnswer(False, PROBED_INFEASIBLE, certified)
        q, a_values, lo, hi = problem
        solver.update(q=q, Ax=a_values, l=lo, u=hi)
        first = tuning.probe_after if probe is False and max_iter > tuning.probe_after else max_iter
        self._set_max_iter(solver, first)
        res = solver.solve(raise_error=False)
        self.solve_count += 1
        iterations = int(res.info.iter)
        if first < max_iter and res.info.status_val in UNFINISHED:
            certified = self._certified_infeasible(problem)
            if certified is not None:
                return SolverAnswer(False, PROBED_INFEASIBLE, iterations + certified)
            # on from OSQP's own iterate (its warm start), for at most as many iterations again
            self._set_max_iter(solver, min(max_iter - first, first))
            res = solver.solve(raise_error=False)
            iterations += int(res.info.iter)
        status, z = str(res.info.status), res.x
        solved = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED and z is not None
        if solved and not np.all(np.isfinite(z)):
            solved, status = False, "non-finite solution"
        if solved:
            return SolverAnswer(True, status, iterations, z, float(res.info.obj_val))
        if not (rescue and res.info.status_val in UNFINISHED):
            return SolverAnswer(False, status, iterations)
        self.rescue_count += 1
        exact = self._exactly(problem)
        status = f"{exact.status} ({EXACT_SOLVER}, after {status})"
        if not exact.solved:
            return SolverAnswer(False, status, iterations + exact.iterations)
        return self._exact_answer(problem, exact, status, iterations + exact.iterations)

    def _exact_answer(
        self, problem: Problem, exact: ExactSolution, status: str, iterations: int
    ) -> SolverAnswer:
        x, q = exact.x, problem[0]
        return SolverAnswer(True, status, iterations, x, float(0.5 * x @ self._hessian @ x + q @ x))
