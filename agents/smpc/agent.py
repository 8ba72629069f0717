"""The (stochastic) MPC agents: GP-SMPC of the paper and its MPC baselines, one implementation.

``gp_smpc``    GP-learned TV prediction, chance-constraint tightening (the paper).
``smpc_fixed`` Fixed, non-learned Gaussian TV model (constant velocity + white acceleration).
``mpc``        Deterministic constant-velocity TV prediction, no tightening.

Each control step (:meth:`SMPCAgent.act`):

1. estimate the TV state (Kalman filter when the env has sensor noise, see ``state_estimator``);
2. the predictor observes the step (the GP adds one data point) and predicts the TV over the
   horizon, its EV inputs taken from the previous plan shifted by one step;
3. the constraint generator turns the TV mean and variance into one half-plane per step
   (cases A-E, tightened by ``beta``), :mod:`agents.smpc.constraints`;
4. the QP (:mod:`agents.smpc.qp`) is updated about the current state and solved;
5. solved: apply ``u_0``. Not solved: apply the previous optimal sequence shifted by one step
   (the paper's rule) and, once that is used up, a safe fallback (brake at the rate limit,
   hold the lane). Every fallback is counted in the diagnostics.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from agents.base import Agent, Diagnostics
from agents.gp.kernels import GPHyperparameters
from agents.smpc.constraints import ConstraintGenerator, ConstraintGeometry, SafetyRectangle
from agents.smpc.estimation import TVKalmanFilter
from agents.smpc.options import FixedSMPCOptions, GPSMPCOptions, MPCOptions, SMPCOptions
from agents.smpc.predictors import (
    ConstantVelocityPredictor,
    FixedGaussianPredictor,
    GPPredictor,
    TVPredictor,
)
from agents.smpc.qp import OvertakeQP, VehicleLimits
from agents.spec import ControllerSpec
from agents.threads import ThreadScope
from gp_overtake_env.overlay import Overlay

FALLBACKS = ("none", "shifted_plan", "safe")


@dataclass(kw_only=True)
class SMPCDiagnostics(Diagnostics):
    """What one control step of an MPC agent did (``agent.diagnostics``).

    ``counters`` holds the episode totals ``qp_failures``, ``fallback_shifted``, ``fallback_safe``;
    ``timings_ms`` the phases ``gp_update``, ``sampling``, ``constraints``, ``qp``, ``total``.
    """

    plan_states: np.ndarray
    """``(N+1, 4)`` the EV plan in use (linearised-model prediction)."""
    plan_inputs: np.ndarray
    """``(N, 2)`` its inputs."""
    tv_estimate: np.ndarray
    """The TV state the step used (filtered under sensor noise)."""
    tv_mean: np.ndarray
    """``(N+1, 4)`` predicted TV mean over ``[x, vx, y, vy]`` at steps 0..N."""
    tv_var: np.ndarray
    """``(N+1, 4)`` predicted TV variance used for tightening (incl. the filter's)."""
    tv_samples: np.ndarray | None = None
    """``(M, N+1, 4)`` sampled TV trajectories (GP only)."""
    constraint_rows: np.ndarray
    """``(N, 3)`` collision rows ``(q_y, q_x, q_t)`` for steps 1..N."""
    case: str
    """Constraint case A-E."""
    side: str | None
    """The pass side, ``left``/``right``, or None."""
    rectangles: SafetyRectangle
    levelled: np.ndarray
    beta: float
    eta: float
    """``chi2.ppf(beta, 2)``, the tightening constant."""
    solver_status: str
    solved: bool
    fallback: str
    """``none``, ``shifted_plan`` or ``safe``."""
    slack: np.ndarray
    """``(N,)`` the QP's collision-row slacks [m] (NaN when not solved)."""
    gp_size: int = 0
    """Data points in the GP (0 for predictors without one)."""


class SMPCAgent(Agent):
    """MPC over the paper's QP with a pluggable TV predictor (subclasses pick the predictor)."""

    name: ClassVar[str] = "smpc"
    Options: ClassVar[type] = SMPCOptions
    options: SMPCOptions
    diagnostics: SMPCDiagnostics | None

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        self._rng = np.random.default_rng()
        self._built_for: ControllerSpec | None = None
        self._threads = ThreadScope(self.options.threads)
        self._setup(self.spec)

    # --- construction from the controller spec (re-done only when it changes) ---------------
    def _setup(self, spec: ControllerSpec) -> None:
        opt = self.options
        self._built_for = spec
        self.qp = OvertakeQP(
            opt.qp,
            VehicleLimits(
                dt=spec.dt, u_min=spec.ev_u_min, u_max=spec.ev_u_max, du_max=spec.ev_du_max,
                d_max=spec.d_max - opt.qp.road_margin,
                reference=(spec.ev_d_ref, spec.ev_phi_ref, spec.ev_v_ref),
                l_f=spec.l_f, l_r=spec.l_r,
            ),
        )  # fmt: skip
        self.constraints = ConstraintGenerator(
            opt.constraints,
            ConstraintGeometry(
                veh_length=spec.veh_length, veh_width=spec.veh_width, d_max=spec.d_max,
                brake_decel=-spec.ev_u_min[0],
            ),
        )  # fmt: skip
        estimator = opt.estimator.state_estimator
        use_filter = estimator == "kalman" or (estimator == "auto" and spec.noisy)
        self.tv_filter = (
            TVKalmanFilter(spec.dt, opt.estimator.filter_accel_std, spec.tv_noise_std) if use_filter else None
        )
        self.predictor = self._make_predictor(spec)

    def _make_predictor(self, spec: ControllerSpec) -> TVPredictor:
        return ConstantVelocityPredictor(spec.dt, self.options.qp.horizon)

    @property
    def horizon(self) -> int:
        """The prediction horizon ``N``."""
        return self.options.qp.horizon

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        spec = self.spec
        if spec != self._built_for:  # e.g. another road or sensor model: rebuild
            self._setup(spec)
        self._rng = np.random.default_rng(seed)
        self.predictor.reset(self._rng)
        self.constraints.reset()
        if self.tv_filter is not None:
            self.tv_filter.reset()
        self._u_prev = np.zeros(2)
        self._plan_states: np.ndarray | None = None
        self._plan_inputs: np.ndarray | None = None
        self._plan_age = 0
        self._step = 0
        # OSQP is set up here, once per episode, so that no control step pays for it; the
        # linearisation point is only a nominal one (the first solve updates it to the real state).
        nominal = np.array([0.0, spec.ev_d_ref, spec.ev_phi_ref, spec.ev_v_ref])
        self.qp.reset(nominal, self._u_prev)
        self.counters = {"qp_failures": 0, "fallback_shifted": 0, "fallback_safe": 0}

    # --- the control step ------------------------------------------------------------------
    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        obs = self.checked_observation(obs)
        with self._threads:
            return self._control_step(obs)

    def _control_step(self, obs: np.ndarray) -> np.ndarray:
        t_start = time.perf_counter()
        ev = obs[:4].copy()
        n = self.horizon
        if self.tv_filter is not None:
            tv, _ = self.tv_filter.update(obs[4:])
        else:
            tv = obs[4:].copy()

        self.predictor.observe(ev, tv)
        ev_expected = self._expected_ev_states(ev)
        prediction = self.predictor.predict(tv, self._predictor_ev_plan(ev, ev_expected))
        var = prediction.var
        if self.tv_filter is not None:
            var = var + self.tv_filter.propagate_variance(n)
        t_pred = time.perf_counter()

        cons = self.constraints.generate(ev, ev_expected[1:, 0], prediction.mean, var)
        t_cons = time.perf_counter()

        result = self.qp.solve(ev, self._u_prev, cons.rows)
        t_qp = time.perf_counter()

        if result.solved:
            self._plan_states, self._plan_inputs, self._plan_age = result.states, result.inputs, 0
            action, fallback = result.inputs[0].copy(), "none"
        else:
            self.counters["qp_failures"] += 1
            self._plan_age += 1
            if self._plan_inputs is not None and self._plan_age < n:
                action, fallback = self._plan_inputs[self._plan_age].copy(), "shifted_plan"
                self.counters["fallback_shifted"] += 1
            else:
                action, fallback = self._safe_input(ev), "safe"
                self.counters["fallback_safe"] += 1
        self._u_prev = action
        self._step += 1

        timings = dict(self.predictor.timings)
        timings.update(
            constraints=(t_cons - t_pred) * 1e3,
            qp=(t_qp - t_cons) * 1e3,
            total=(time.perf_counter() - t_start) * 1e3,
        )
        gp = getattr(self.predictor, "gp", None)
        self.diagnostics = SMPCDiagnostics(
            step=self._step, action=action.copy(), counters=dict(self.counters), timings_ms=timings,
            plan_states=self._plan_states if self._plan_states is not None else ev_expected,
            plan_inputs=self._plan_inputs if self._plan_inputs is not None else np.zeros((n, 2)),
            tv_estimate=tv, tv_mean=prediction.mean, tv_var=var, tv_samples=prediction.samples,
            constraint_rows=cons.rows, case=cons.case, side=cons.side, rectangles=cons.rectangles,
            levelled=cons.levelled, beta=self.options.constraints.beta, eta=self.options.constraints.eta,
            solver_status=result.status, solved=result.solved, fallback=fallback,
            slack=result.slack if result.solved else np.full(n, np.nan),
            gp_size=0 if gp is None else int(gp.n),
        )  # fmt: skip
        return action

    def _expected_ev_states(self, ev: np.ndarray) -> np.ndarray:
        """EV states expected at steps 0..N: the previous plan shifted, extended at constant speed."""
        n, dt = self.horizon, self.spec.dt
        if self._plan_states is None:
            states = np.tile(ev, (n + 1, 1))
            states[:, 0] = ev[0] + ev[3] * dt * np.arange(n + 1)
            return states
        shift = self._plan_age + 1
        tail = self._plan_states[min(shift, n) :]
        states = np.empty((n + 1, 4))
        states[: len(tail)] = tail
        for k in range(len(tail), n + 1):
            states[k] = states[k - 1]
            states[k, 0] = states[k - 1, 0] + states[k - 1, 3] * dt
        states[0] = ev
        return states

    def _predictor_ev_plan(self, ev: np.ndarray, expected: np.ndarray) -> np.ndarray:
        """EV states ``(N, 4)`` for the TV predictor's inputs at steps 0..N-1."""
        return expected[: self.horizon]

    def _safe_input(self, ev: np.ndarray) -> np.ndarray:
        """Brake as hard as the rate bound allows and steer the heading back to the road's."""
        spec = self.spec
        du = spec.ev_du_max
        a = max(spec.ev_u_min[0], self._u_prev[0] - du[0])
        delta = float(np.clip(-ev[2], self._u_prev[1] - du[1], self._u_prev[1] + du[1]))
        return np.array([a, float(np.clip(delta, spec.ev_u_min[1], spec.ev_u_max[1]))])

    # --- drawing -----------------------------------------------------------------------------
    def overlay(self) -> Overlay | None:
        diag = self.diagnostics
        if diag is None:
            return None
        rect = diag.rectangles
        rectangles = np.column_stack(
            [
                rect.center_x + 0.5 * (rect.front - rect.rear),
                rect.center_y,
                rect.rear + rect.front,
                2 * rect.half_width,
            ]
        )
        samples = None if diag.tv_samples is None else diag.tv_samples[:, :, [0, 2]]
        return Overlay(
            ev_plan=diag.plan_states[:, :2], tv_samples=samples, tv_mean=diag.tv_mean[:, [0, 2]],
            tv_sigma=np.sqrt(diag.tv_var[:, [0, 2]]), constraints=diag.constraint_rows,
            safety_rectangles=rectangles, label=f"case {diag.case}  {diag.solver_status}",
        )  # fmt: skip


class MPCAgent(SMPCAgent):
    """Deterministic MPC: constant-velocity TV prediction, no tightening."""

    name: ClassVar[str] = "mpc"
    Options: ClassVar[type] = MPCOptions


class FixedSMPCAgent(SMPCAgent):
    """SMPC with a fixed (non-learned) Gaussian TV model."""

    name: ClassVar[str] = "smpc_fixed"
    Options: ClassVar[type] = FixedSMPCOptions
    options: FixedSMPCOptions

    def _make_predictor(self, spec: ControllerSpec) -> TVPredictor:
        return FixedGaussianPredictor(spec.dt, self.horizon, self.options.accel_std)


class GPSMPCAgent(SMPCAgent):
    """The paper's GP-SMPC."""

    name: ClassVar[str] = "gp_smpc"
    Options: ClassVar[type] = GPSMPCOptions
    options: GPSMPCOptions
    predictor: GPPredictor

    def _make_predictor(self, spec: ControllerSpec) -> GPPredictor:
        gp = self.options.gp
        hyperparameters = gp.hyperparameters
        if hyperparameters is None and self.tv_filter is not None:
            hyperparameters = noise_aware_hyperparameters(self.tv_filter)
        return GPPredictor(spec.dt, self.horizon, gp, hyperparameters)

    def _predictor_ev_plan(self, ev: np.ndarray, expected: np.ndarray) -> np.ndarray:
        if self.options.gp.ev_input == "constant":  # the ablation: hold the current EV state
            return np.tile(ev, (self.horizon, 1))
        return super()._predictor_ev_plan(ev, expected)


def noise_aware_hyperparameters(tv_filter: TVKalmanFilter) -> GPHyperparameters:
    """Default GP hyperparameters whose noise covers the filtered estimate's error.

    The GP learns from deltas of consecutive *estimates*; each carries the filter's error, so a
    target's noise variance is about ``2 diag(P)`` (steady state). With the near-noise-free
    default the GP would interpolate that noise and extrapolate wildly along the horizon. One
    noise/signal ratio for all four outputs (the largest) keeps them sharing one Cholesky factor.
    """
    default = GPHyperparameters()
    target_noise = 2.0 * np.diag(tv_filter.steady_state_covariance())
    ratio = max(float(np.max((default.noise_var + target_noise) / default.signal_var)), 1e-12)
    return GPHyperparameters(
        lengthscales=default.lengthscales, signal_var=default.signal_var, noise_var=ratio * default.signal_var
    )
