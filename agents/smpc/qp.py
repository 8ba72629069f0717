"""The paper's optimal control problem as a sparse QP, solved with OSQP.

Decision vector ``z = [xi_1 .. xi_N, u_0 .. u_{N-1}, eps_1 .. eps_N]`` (states ``[s, d, phi, v]``,
inputs ``[a, delta]``, one collision slack per step). Cost (``results.tex``)::

    sum_{k=1}^{N} ||xi_k - xi_ref||_Q^2 + ||u_{k-1}||_R^2 + ||u_{k-1} - u_{k-2}||_S^2
                  + rho_1 eps_k + rho_2 eps_k^2            (u_{-1}: the input applied last step)

subject to the linearised, exactly discretised EV model (:mod:`agents.smpc.prediction_model`), input
bounds, input-rate bounds, the road ``|d_k| <= d_max``, ``v_k >= 0`` and one collision half-plane per
step ``q_y d_k + q_x s_k + q_t <= eps_k`` (a block per opponent). With hard rows (the default,
``soft_collision`` False or None) the slack is fixed at 0 (the paper's hard constraint); with soft
rows it is an exact penalty (``rho_1`` larger than any multiplier the hard problem needs, so the
soft QP returns the hard solution whenever that is feasible). ``first_accel_cap`` bounds ``a_0``;
``lateral_reference`` (``(N,)``, or None) replaces the reference offset ``d_ref`` of ``xi_1..xi_N``;
``heading_bounds`` (``(phi_lo, phi_hi)``, each ``(N,)``, or None) bounds the straight road's headings.

OSQP is set up once (:meth:`OvertakeQP.reset`) and then only updated: the sparsity pattern
is fixed, with every entry that can ever be non-zero stored explicitly (an entry that is 0
at one linearisation, e.g. ``-v sin(phi)`` at ``phi = 0``, must not vanish from the pattern,
or ``update(Ax=...)`` would write into the wrong slots). Every solve is warm-started and its
status checked: only ``solved`` returns an input; anything else is reported as a failure and
the caller decides the fallback. On circuits, and with hard rows against one opponent, a solve OSQP
leaves unfinished is solved again exactly by DAQP (``QPTuning.exact_rescue``,
:mod:`agents.smpc.exact_qp`; OSQP keeps its own warm start); against several opponents on the
straight road DAQP certifies infeasibility early (``QPTuning.infeasibility_probe``) and solves the
recovery's plans of least violation (``QPTuning.exact_least_violation``; :mod:`agents.smpc.qp_solvers`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import osqp
import scipy.sparse as sp

from agents.smpc.circuit_stages import CircuitStages
from agents.smpc.exact_qp import dense_hessian
from agents.smpc.prediction_model import DiscreteModel, StageModel, linearize_discretize
from agents.smpc.qp_settings import MAX_HORIZON, NU, NX, CostWeights, QPResult, QPTuning, VehicleLimits
from agents.smpc.qp_solvers import SolverSteps
from agents.smpc.sparsity import SparsityPattern

MIN_VIOLATION_PENALTY = 1e4
"""Linear slack cost [per m and step] of a ``min_violation`` solve: far above any multiplier the
cost can produce, so the plan gives up everything else before a centimetre of clearance."""

Dynamics = StageModel | CircuitStages | None
"""A time-varying model of the solve (``None``: the model linearised at the current state)."""

__all__ = ["MAX_HORIZON", "NU", "NX", "CostWeights", "OvertakeQP", "QPResult", "QPTuning", "VehicleLimits"]


class OvertakeQP(SolverSteps):
    """The MPC QP of one episode: :meth:`reset` sets OSQP up, :meth:`solve` updates and solves."""

    def __init__(
        self,
        tuning: QPTuning | None = None,
        limits: VehicleLimits | None = None,
        weights: CostWeights | None = None,
        opponents: int = 1,
    ) -> None:
        if opponents < 1:
            raise ValueError(f"opponents must be >= 1, got {opponents}")
        self.opponents = opponents
        """Collision rows per step: one per opponent, all sharing that step's slack."""
        self.tuning = tuning or QPTuning()
        self.soft_collision = bool(self.tuning.soft_collision)
        """The collision rows' mode as resolved (``soft_collision`` None, the default, is hard)."""
        self.limits = limits or VehicleLimits()
        self.weights = weights or CostWeights()
        n = self.tuning.horizon
        self.n_x, self.n_u, self.n_e = NX * n, NU * n, n
        self.n_var = self.n_x + self.n_u + self.n_e
        self._build_cost()
        self._build_constraint_pattern()
        self._build_fixed_bounds()
        self._solver: osqp.OSQP | None = None
        self._setup_point: tuple[np.ndarray, np.ndarray] | None = None
        self.solve_count = 0
        self.rescue_count = 0
        self.probe_count = 0
        self.exact_count = 0
        self.first_accel_cap = np.inf  # on a_0 in every solve (agents.smpc.escape)
        #: ``(N,)`` lateral reference of ``xi_1..xi_N`` in place of ``ev_d_ref`` (agents.smpc.pressure)
        self.lateral_reference: np.ndarray | None = None
        self.heading_bounds: tuple[np.ndarray, np.ndarray] | None = None  # (agents.smpc.edge_heading)

    # --- indices ---------------------------------------------------------------------------
    def ix(self, k: int) -> int:
        """Column of ``xi_k`` (``k = 1..N``)."""
        return NX * (k - 1)

    def iu(self, k: int) -> int:
        """Column of ``u_k`` (``k = 0..N-1``)."""
        return self.n_x + NU * k

    def ie(self, k: int) -> int:
        """Column of ``eps_k`` (``k = 1..N``)."""
        return self.n_x + self.n_u + (k - 1)

    # --- cost ------------------------------------------------------------------------------
    def _build_cost(self) -> None:
        n = self.tuning.horizon
        q, r, s = np.diag(self.weights.q), np.diag(self.weights.r), np.diag(self.weights.s)
        p = np.zeros((self.n_var, self.n_var))
        for k in range(1, n + 1):
            i = self.ix(k)
            p[i : i + NX, i : i + NX] += 2.0 * q
        for k in range(n):
            i = self.iu(k)
            p[i : i + NU, i : i + NU] += 2.0 * (r + s)
            if k > 0:  # rate term (u_k - u_{k-1})' S (u_k - u_{k-1})
                j = self.iu(k - 1)
                p[j : j + NU, j : j + NU] += 2.0 * s
                p[i : i + NU, j : j + NU] -= 2.0 * s
                p[j : j + NU, i : i + NU] -= 2.0 * s
        for k in range(1, n + 1):
            p[self.ie(k), self.ie(k)] = max(self.tuning.slack_quadratic, 1e-6) * 2.0
        self.p_matrix = sp.triu(sp.csc_matrix(p), format="csc")
        self._hessian = dense_hessian(self.p_matrix)  # what OSQP solves, dense, for the exact second solve
        ref = np.array([0.0, *self.limits.reference])
        self._q_state = -2.0 * (q @ ref)
        self._s_matrix = s

    def _linear_cost(
        self,
        u_prev: np.ndarray,
        stages: CircuitStages | None = None,
        min_violation: bool = False,
        speed_cap: np.ndarray | None = None,
        soften: bool = False,
    ) -> np.ndarray:
        n = self.tuning.horizon
        q = np.zeros(self.n_var)
        if stages is None:
            q[: self.n_x] = np.tile(self._q_state, n)
        if speed_cap is not None:  # the speed reference, capped (below the stages' own, if any)
            v_ref = np.full(n, self.limits.reference[2]) if stages is None else stages.v_ref
            if stages is None:
                q[3 : self.n_x : NX] = -2.0 * float(self.weights.q[3]) * np.minimum(v_ref, speed_cap)
            else:
                stages = dataclasses.replace(stages, v_ref=np.minimum(v_ref, speed_cap))
        if stages is not None:  # per-stage references: the speed the corner allows, the steering it needs
            w_q, w_r = np.asarray(self.weights.q), np.asarray(self.weights.r)
            d_ref, phi_ref, _ = self.limits.reference
            ref = np.zeros((n, NX))  # rows [0, d_ref, phi_ref, v_ref_k] (the stage loop's, at once)
            ref[:, 1], ref[:, 2], ref[:, 3] = d_ref, phi_ref, stages.v_ref
            q[: self.n_x] = (-2.0 * w_q * ref).ravel()
            q[self.n_x : self.n_x + self.n_u] = (-2.0 * w_r * stages.u_ref).ravel()
        if self.lateral_reference is not None:  # in place of d_ref (agents.smpc.pressure)
            q[self.ix(1) + 1 : self.ix(n) + 2 : NX] = -2.0 * float(self.weights.q[1]) * self.lateral_reference
        q[self.iu(0) : self.iu(0) + NU] += -2.0 * (self._s_matrix @ u_prev)
        if min_violation:
            q[self.n_x + self.n_u :] = MIN_VIOLATION_PENALTY
        else:
            q[self.n_x + self.n_u :] = self.tuning.slack_linear if self.soft_collision or soften else 0.0
        return q

    # --- constraints -----------------------------------------------------------------------
    def _build_constraint_pattern(self) -> None:
        n = self.tuning.horizon
        pat = SparsityPattern()
        row = 0
        self._dyn_rows = row
        self._slot_dyn_a: list[slice] = []
        self._slot_dyn_b: list[slice] = []
        self._slot_fixed: list[tuple[slice, np.ndarray]] = []
        for k in range(n):
            ident = pat.entries(row + np.arange(NX), self.ix(k + 1) + np.arange(NX))
            self._slot_fixed.append((ident, np.ones(NX)))
            if k > 0:
                self._slot_dyn_a.append(pat.block(row, self.ix(k), NX, NX))
            self._slot_dyn_b.append(pat.block(row, self.iu(k), NX, NU))
            row += NX
        # Box constraints on every state, input and slack (identity rows).
        self._box_rows = row
        box = pat.entries(row + np.arange(self.n_var), np.arange(self.n_var))
        self._slot_fixed.append((box, np.ones(self.n_var)))
        row += self.n_var
        # Input rates: u_0 alone (u_{-1} is data), then u_k - u_{k-1}.
        self._rate_rows = row
        for k in range(n):
            cur = pat.entries(row + np.arange(NU), self.iu(k) + np.arange(NU))
            self._slot_fixed.append((cur, np.ones(NU)))
            if k > 0:
                prev = pat.entries(row + np.arange(NU), self.iu(k - 1) + np.arange(NU))
                self._slot_fixed.append((prev, -np.ones(NU)))
            row += NU
        # Grip rows (circuits): +-delta_k - g'_k v_k <= g_k - g'_k v_bar_k, k = 1..N-1.
        self._grip_rows = row
        self._slot_grip: list[slice] = []
        if self.limits.grip_rows:
            for k in range(1, n):
                for sign in (1.0, -1.0):
                    steer = pat.entries(np.array([row]), np.array([self.iu(k) + 1]))
                    self._slot_fixed.append((steer, np.array([sign])))
                    self._slot_grip.append(pat.entries(np.array([row]), np.array([self.ix(k) + 3])))
                    row += 1
        # Collision rows: q_y d_k + q_x s_k - eps_k <= -q_t, a block of N per opponent (the step's
        # slack shared: it prices the largest violation at that step).
        self._col_rows = row
        self._slot_col: list[slice] = []
        for _ in range(self.opponents):
            for k in range(1, n + 1):
                self._slot_col.append(
                    pat.entries(np.array([row, row]), np.array([self.ix(k) + 1, self.ix(k)]))
                )
                eps = pat.entries(np.array([row]), np.array([self.ie(k)]))
                self._slot_fixed.append((eps, -np.ones(1)))
                row += 1
        self.n_con = row
        self.a_matrix, self._perm = pat.build((self.n_con, self.n_var))
        self._values = np.zeros(pat.count)
        for slot, vals in self._slot_fixed:
            self._values[slot] = vals

        def at(slots: list[slice]) -> np.ndarray:  # the slots' value positions, in slot order
            return np.concatenate([np.arange(s.start, s.stop) for s in slots] or [np.zeros(0, int)])

        self._at_dyn_a, self._at_dyn_b = at(self._slot_dyn_a), at(self._slot_dyn_b)
        self._at_col, self._at_grip = at(self._slot_col), at(self._slot_grip)

    def _constraint_values(
        self, model: DiscreteModel, rows: np.ndarray, stages: CircuitStages | None, dynamics: Dynamics
    ) -> np.ndarray:
        vals = self._values
        if dynamics is None:
            vals[self._at_dyn_a] = np.tile((-model.a_d).ravel(), len(self._slot_dyn_a))
            vals[self._at_dyn_b] = np.tile((-model.b_d).ravel(), len(self._slot_dyn_b))
        else:  # _slot_dyn_a[k - 1] holds A of stage k (xi_0 is data, stage 0 has no A block)
            vals[self._at_dyn_a] = (-dynamics.a_d[1:]).ravel()
            vals[self._at_dyn_b] = (-dynamics.b_d).ravel()
        vals[self._at_col] = rows[:, :2].ravel()  # (q_y, q_x) of every row
        if self._slot_grip:  # rows k = 1..N-1, two each
            vals[self._at_grip] = 0.0 if stages is None else np.repeat(-stages.grip_slope[1:], 2)
        return vals[self._perm]

    def _bounds(
        self,
        model: DiscreteModel,
        u_prev: np.ndarray,
        rows: np.ndarray,
        road: np.ndarray | None = None,
        stages: CircuitStages | None = None,
        min_violation: bool = False,
        soften: bool = False,
        dynamics: Dynamics = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        n = self.tuning.horizon
        lo, hi = self._fixed_lo.copy(), self._fixed_hi.copy()
        dyn = slice(self._dyn_rows, self._dyn_rows + NX * n)
        if dynamics is None:
            c_first = model.xi0 + model.g_d
            c_rest = model.xi0 + model.g_d - model.a_d @ model.xi0
            lo[dyn] = np.tile(c_rest, n)
            lo[self._dyn_rows : self._dyn_rows + NX] = c_first
        else:
            c = dynamics.c_d + 0.0  # (+ 0.0: the stage loop's sum, bit for bit, -0.0 included)
            c[0] = dynamics.c_d[0] + dynamics.a_d[0] @ model.xi0
            lo[dyn] = c.ravel()
        hi[dyn] = lo[dyn]
        b = self._box_rows
        if road is not None:  # per-step road bounds |d_k| <= road[k-1]
            lo[b + 1 : b + self.n_x : NX], hi[b + 1 : b + self.n_x : NX] = -road, road
        hi[b + self.n_x] = min(hi[b + self.n_x], self.first_accel_cap)
        if stages is None and self.heading_bounds is not None:
            lo[b + 2 : b + self.n_x : NX], hi[b + 2 : b + self.n_x : NX] = self.heading_bounds
        if stages is not None:
            d_lo, d_hi = stages.d_lo, stages.d_hi
            if road is not None:  # a tightened re-solve: the road check's bounds as well
                d_lo, d_hi = np.maximum(d_lo, -road), np.minimum(d_hi, road)
            lo[b + 1 : b + self.n_x : NX], hi[b + 1 : b + self.n_x : NX] = d_lo, d_hi
            hi[b + 3 : b + self.n_x : NX] = stages.v_max
            lo[b + 2 : b + self.n_x : NX], hi[b + 2 : b + self.n_x : NX] = stages.phi_lo, stages.phi_hi
            u_lo, u_hi = self.limits.u_min[1], self.limits.u_max[1]
            delta = b + self.n_x + 1
            # The grip: a bound on delta_0 (v_0 is data), rows for the later stages if there are any.
            boxed = stages.delta_max
            if self._slot_grip:
                boxed = np.full(n, np.inf)
                boxed[0] = stages.delta_max[0]
            lo[delta : b + self.n_x + self.n_u : NU] = np.maximum(u_lo, -boxed)
            hi[delta : b + self.n_x + self.n_u : NU] = np.minimum(u_hi, boxed)
        hi[b + self.n_x + self.n_u : b + self.n_var] = (
            np.inf if self.soft_collision or min_violation or soften else 0.0
        )
        du = np.asarray(self.limits.du_max)
        r = self._rate_rows
        lo[r : r + NU], hi[r : r + NU] = u_prev - du, u_prev + du
        c, m = self._col_rows, len(self._slot_col)
        hi[c : c + m] = -rows[:, 2]
        if self._slot_grip and stages is not None:
            g = self._grip_rows
            bound = stages.delta_max[1:] - stages.grip_slope[1:] * stages.v_bar[1:]
            hi[g : g + 2 * (n - 1)] = np.repeat(bound, 2)
        return lo, hi

    def _build_fixed_bounds(self) -> None:
        """The bounds no solve changes (the limits', the rows' open sides), set once: writing them
        out every solve was a third of :meth:`_bounds`, which starts from copies."""
        n, b, inf = self.tuning.horizon, self._box_rows, np.inf
        lo, hi = np.zeros(self.n_con), np.zeros(self.n_con)
        lo[b : b + self.n_x] = np.tile([-inf, -self.limits.d_max, -inf, 0.0], n)
        hi[b : b + self.n_x] = np.tile([inf, self.limits.d_max, inf, inf], n)
        lo[b + self.n_x : b + self.n_x + self.n_u] = np.tile(self.limits.u_min, n)
        hi[b + self.n_x : b + self.n_x + self.n_u] = np.tile(self.limits.u_max, n)
        du, r = np.asarray(self.limits.du_max), self._rate_rows
        lo[r + NU : r + NU * n], hi[r + NU : r + NU * n] = np.tile(-du, n - 1), np.tile(du, n - 1)
        lo[self._grip_rows : self.n_con] = -inf  # grip and collision rows: upper bounds only
        hi[self._grip_rows : self._col_rows] = inf  # the grip rows' bound on the straight road
        self._fixed_lo, self._fixed_hi = lo, hi

    # --- solving -------------------------------------------------------------------------
    def reset(self, xi0: np.ndarray, u_prev: np.ndarray | None = None) -> None:
        """Set OSQP up for a new episode at ``xi0`` (pattern and ``P`` are fixed from here on)."""
        u_prev = np.zeros(NU) if u_prev is None else np.asarray(u_prev, float)
        model = linearize_discretize(xi0, self.limits.dt, self.limits.l_f, self.limits.l_r)
        rows = np.zeros((self.opponents * self.tuning.horizon, 3))
        a = self.a_matrix.copy()
        a.data = self._constraint_values(model, rows, None, None)
        lo, hi = self._bounds(model, u_prev, rows)
        tuning = self.tuning
        self._solver = osqp.OSQP()
        self._solver.setup(
            self.p_matrix, self._linear_cost(u_prev), a, lo, hi,
            eps_abs=tuning.eps_abs, eps_rel=tuning.eps_rel, max_iter=tuning.max_iter,
            polishing=tuning.polish, warm_starting=True, verbose=False,
        )  # fmt: skip
        self._max_iter = tuning.max_iter
        self._setup_point = (np.array(xi0, dtype=float), u_prev.copy())
        self.solve_count = 0

    # OSQP's solver cannot be pickled: unpickled, the QP is set up again at the same point (no warm start).
    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        state["_solver"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        if self._setup_point is not None:
            count = self.solve_count
            self.reset(*self._setup_point)
            self.solve_count = count

    def solve(
        self,
        xi0: np.ndarray,
        u_prev: np.ndarray,
        collision_rows: np.ndarray,
        road_bounds: np.ndarray | None = None,
        stages: CircuitStages | None = None,
        min_violation: bool = False,
        speed_cap: np.ndarray | None = None,
        iteration_cap: int | None = None,
        soften: bool = False,
        probe: bool = False,
        along: StageModel | None = None,
    ) -> QPResult:
        """Solve about the current state ``xi0`` given the last applied input and ``(K N, 3)`` rows.

        ``collision_rows[i N + k - 1] = (q_y, q_x, q_t)`` for opponent ``i`` at step ``k``; an
        all-zero row is inactive.
        ``road_bounds (N,)``: per-step bounds ``|d_k| <= road_bounds[k-1]``, each at most
        ``limits.d_max`` (default: ``limits.d_max`` at every step). ``stages``: a circuit's
        time-varying model, bounds and references (:class:`CircuitStages`); ``None``: the
        paper's model linearised at ``xi0``. ``min_violation``: the rows soft whatever the mode, at
        :data:`MIN_VIOLATION_PENALTY` per metre: the plan that violates them least (a recovery
        when the hard problem has no solution). ``speed_cap (N,)``: the speed reference of
        ``xi_1..xi_N`` capped there (following a car: its speed, so that braking to it costs
        nothing; otherwise only slowing down in other ways would, e.g. swerving).
        ``iteration_cap``: at most this many OSQP iterations (below the mode's own cap), for a solve
        the caller expects to fail (``QPTuning.retry_max_iter``). ``soften``: the rows soft for this
        solve, at the mode's own exact penalty (``QPTuning.tolerated_slack``). ``probe``: the caller
        expects it to fail, so DAQP may certify that before OSQP runs; other solves with hard rows
        against several opponents on the straight road are probed after ``QPTuning.probe_after``
        OSQP iterations (``QPTuning.infeasibility_probe``). ``along``: on the straight road, the model
        linearised along a trajectory (:class:`StageModel`) in place of the one at ``xi0``, all else the
        straight road's (``QPTuning.relinearize_rollout``).
        """
        if self._solver is None:
            self.reset(xi0, u_prev)
        xi0 = np.asarray(xi0, dtype=float)
        u_prev = np.asarray(u_prev, dtype=float)
        rows = np.asarray(collision_rows, dtype=float)
        shape = (self.opponents * self.tuning.horizon, 3)
        if rows.shape != shape or not np.all(np.isfinite(rows)):
            raise ValueError(
                f"collision_rows must be finite with shape {shape} (N per opponent), got {rows.shape}"
            )
        # Solve in coordinates where the EV is at s = 0: absolute s grows by ~12 m per step and
        # would leave the collision rows' intercepts in the hundreds, badly scaled for OSQP.
        s0 = float(xi0[0])
        xi_rel = xi0.copy()
        xi_rel[0] = 0.0
        rows = rows.copy()
        rows[:, 2] += rows[:, 1] * s0
        dynamics: Dynamics = None  # a time-varying model, in s - s0
        if stages is not None and along is not None:
            raise ValueError("along is the straight road's: a circuit's stages hold their own model")
        if stages is not None:
            stages.check(self.tuning.horizon)
            stages = dynamics = stages.shifted(s0)
        elif along is not None:
            along.check(self.tuning.horizon)
            dynamics = along.shifted(s0)
        if dynamics is not None:
            model = DiscreteModel(xi0=xi_rel, a_d=np.eye(NX), b_d=np.zeros((NX, NU)), g_d=np.zeros(NX))
        else:
            model = linearize_discretize(xi_rel, self.limits.dt, self.limits.l_f, self.limits.l_r)
        road = None
        if road_bounds is not None:
            road = np.minimum(np.asarray(road_bounds, dtype=float), self.limits.d_max)
            if road.shape != (self.tuning.horizon,) or not np.all(road >= 0.0):
                raise ValueError(
                    f"road_bounds must be (N,) = ({self.tuning.horizon},) and >= 0, got {road!r}"
                )
        lo, hi = self._bounds(model, u_prev, rows, road, stages, min_violation, soften, dynamics)
        q, a_values = (
            self._linear_cost(u_prev, stages, min_violation, speed_cap, soften),
            self._constraint_values(model, rows, stages, dynamics),
        )
        hard = not (self.soft_collision or min_violation or soften)
        several_hard = self.opponents > 1 and hard and stages is None
        rescue_by_default = stages is not None or (self.opponents == 1 and not self.soft_collision)
        max_iter, rescue = self.tuning.solve_limits(several_hard, rescue_by_default, iteration_cap)
        probing = probe if several_hard and self.tuning.infeasibility_probe else None
        exact_first = (
            min_violation and self.opponents > 1 and stages is None and self.tuning.exact_least_violation
        )
        answer = self._run_solvers((q, a_values, lo, hi), max_iter, rescue, probing, exact_first)
        if not answer.solved or answer.z is None:
            return QPResult(solved=False, status=answer.status, iterations=answer.iterations)
        z, status, iterations, objective = answer.z, answer.status, answer.iterations, answer.objective
        n = self.tuning.horizon
        inputs = z[self.n_x : self.n_x + self.n_u].reshape(n, NU)
        # The box rows hold the inputs only to OSQP's tolerance: clip the tiny violations.
        inputs = np.clip(inputs, self.limits.u_min, self.limits.u_max)
        if stages is not None:
            inputs[0, 1] = min(max(inputs[0, 1], -stages.delta_max[0]), stages.delta_max[0])
        states = np.vstack([xi_rel, z[: self.n_x].reshape(n, NX)])
        states[:, 0] += s0
        slack = np.maximum(z[self.n_x + self.n_u :], 0.0)
        return QPResult(
            solved=True, status=status, inputs=inputs, states=states, slack=slack,
            iterations=iterations, objective=objective,
        )  # fmt: skip
