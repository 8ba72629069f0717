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

import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.smpc.constraints import (
    ConstraintGenerator,
    ConstraintSettings,
    ConstraintTuning,
    SafetyRectangle,
)
from agents.smpc.estimation import TVKalmanFilter
from agents.smpc.predictors import (
    ConstantVelocityPredictor,
    FixedGaussianPredictor,
    GPPredictor,
    TVPredictor,
)
from agents.smpc.qp import OvertakeQP, QPSettings, QPTuning

STATE_ESTIMATORS = ("auto", "kalman", "none")


@dataclass(frozen=True)
class SMPCOptions(ConstraintTuning, QPTuning):
    """Options shared by all MPC agents: the QP's and the constraint generator's tuning, plus these."""

    state_estimator: str = "auto"
    """``auto``: a Kalman filter when the env's ``sensor_noise_std`` > 0; ``kalman``; ``none``."""
    filter_accel_std: tuple[float, float] = (1.0, 0.4)
    """The filter's white TV acceleration ``(longitudinal, lateral)`` [m/s^2]."""
    threads: int | None = 1
    """Pin BLAS (and torch) to this many threads (None: leave them alone)."""

    def __post_init__(self) -> None:
        ConstraintTuning.__post_init__(self)
        QPTuning.__post_init__(self)
        if self.state_estimator not in STATE_ESTIMATORS:
            raise ValueError(
                f"state_estimator must be one of {STATE_ESTIMATORS}, got {self.state_estimator!r}"
            )


def tuning_of(cls: type, options: Any) -> dict[str, Any]:
    """The values of ``cls``'s fields taken from ``options`` (which extends ``cls``)."""
    return {f.name: getattr(options, f.name) for f in fields(cls)}


@dataclass(frozen=True)
class MPCOptions(SMPCOptions):
    tighten: bool = False


@dataclass(frozen=True)
class FixedSMPCOptions(SMPCOptions):
    accel_std: tuple[float, float] = (1.0, 0.4)
    """Std of the TV's white acceleration ``(longitudinal, lateral)`` in the fixed model."""


@dataclass(frozen=True)
class GPSMPCOptions(SMPCOptions):
    n_samples: int = 50
    """``M`` sampled TV trajectories."""
    capacity: int = 200
    """Bound on the GP data set (oldest points evicted)."""
    prior_mean: str = "constant_velocity"
    """GP prior mean: ``constant_velocity`` (learn the residual) or ``zero`` (the paper)."""
    sampler: str = "batched"
    """``batched`` (exact, incremental), ``naive`` (exact, re-factorising) or ``pathwise``."""
    fit_every: int = 0
    """Refit the hyperparameters by marginal likelihood every this many steps (0: never)."""
    fit_iters: int = 30
    ev_input: str = "shifted_plan"
    """EV part of the GP input along the horizon: ``shifted_plan`` or ``constant`` (hold the current state)."""
    hyperparameters: Any = None
    """A ``agents.gp.GPHyperparameters``; None for the defaults."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_samples < 2:
            raise ValueError(f"n_samples must be >= 2 (a sample variance needs two), got {self.n_samples}")
        if self.sampler not in ("batched", "naive", "pathwise"):
            raise ValueError(f"sampler must be 'batched', 'naive' or 'pathwise', got {self.sampler!r}")
        if self.prior_mean not in ("constant_velocity", "zero"):
            raise ValueError(f"prior_mean must be 'constant_velocity' or 'zero', got {self.prior_mean!r}")
        if self.ev_input not in ("shifted_plan", "constant"):
            raise ValueError(f"ev_input must be 'shifted_plan' or 'constant', got {self.ev_input!r}")


@dataclass
class SMPCDiagnostics:
    """What one control step did (``agent.diagnostics``)."""

    step: int
    action: np.ndarray
    plan_states: np.ndarray
    """``(N+1, 4)`` the EV plan in use (linearised-model prediction)."""
    plan_inputs: np.ndarray
    tv_estimate: np.ndarray
    tv_mean: np.ndarray
    """``(N+1, 4)`` predicted TV mean at steps 0..N."""
    tv_var: np.ndarray
    """``(N+1, 4)`` predicted TV variance used for tightening (incl. the filter's)."""
    tv_samples: np.ndarray | None
    constraint_rows: np.ndarray
    case: str
    side: str | None
    rectangles: SafetyRectangle
    levelled: np.ndarray
    beta: float
    eta: float
    solver_status: str
    solved: bool
    fallback: str
    """``none``, ``shifted_plan`` or ``safe``."""
    slack: np.ndarray
    counters: dict[str, int]
    """Episode totals: ``qp_failures``, ``fallback_shifted``, ``fallback_safe``."""
    timings_ms: dict[str, float] = field(default_factory=dict)
    """``gp_update``, ``sampling``, ``constraints``, ``qp``, ``total``."""
    gp_size: int = 0


def pin_threads(n: int | None) -> None:
    """Pin the BLAS libraries (and torch, if loaded) to ``n`` threads: at these sizes threads only cost."""
    if n is None:
        return
    try:
        import threadpoolctl

        threadpoolctl.threadpool_limits(limits=n)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass
    torch = sys.modules.get("torch")  # only if a part of the agent uses it (the GP does)
    if torch is not None and torch.get_num_threads() != n:
        torch.set_num_threads(n)


class SMPCAgent(Agent):
    """MPC over the paper's QP with a pluggable TV predictor (subclasses pick the predictor)."""

    name = "smpc"
    Options = SMPCOptions

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        self._rng = np.random.default_rng()
        self._setup()
        pin_threads(self.options.threads)

    # --- construction from the env's config (re-done when the episode's config changes) ---
    def _setup(self) -> None:
        cfg, opt = self.config, self.options
        self._built_for = cfg
        self.qp = OvertakeQP(
            QPSettings(
                **tuning_of(QPTuning, opt), dt=cfg.dt, u_min=cfg.ev_u_min, u_max=cfg.ev_u_max,
                du_max=cfg.ev_du_max, d_max=cfg.d_max, l_f=cfg.l_f, l_r=cfg.l_r,
                reference=(cfg.ev_d_ref, cfg.ev_phi_ref, cfg.ev_v_ref),
            )
        )  # fmt: skip
        self.constraints = ConstraintGenerator(
            ConstraintSettings(
                **tuning_of(ConstraintTuning, opt), veh_length=cfg.veh_length, veh_width=cfg.veh_width,
                d_max=cfg.d_max, brake_decel=-cfg.ev_u_min[0],
            )
        )  # fmt: skip
        noise = cfg.tv_noise_std
        use_filter = opt.state_estimator == "kalman" or (opt.state_estimator == "auto" and np.any(noise > 0))
        self.tv_filter = TVKalmanFilter(cfg.dt, opt.filter_accel_std, noise) if use_filter else None
        self.predictor = self._make_predictor()

    def _make_predictor(self) -> TVPredictor:
        return ConstantVelocityPredictor(self.config.dt, self.options.horizon)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if self._built_for != self.config:
            self._setup()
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
        # OSQP is set up here, once per episode, so that no control step pays for it.
        self.qp.reset(np.asarray(self.config.ev_init, dtype=float), self._u_prev)
        self.counters = {"qp_failures": 0, "fallback_shifted": 0, "fallback_safe": 0}

    # --- the control step ------------------------------------------------------------------
    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        if not hasattr(self, "counters"):
            raise RuntimeError("call agent.reset() after env.reset() before agent.act()")
        t_start = time.perf_counter()
        obs = np.asarray(obs, dtype=float)
        if obs.shape != (8,) or not np.all(np.isfinite(obs)):
            raise ValueError(f"observation must be a finite (8,) vector, got shape {obs.shape}")
        ev = obs[:4].copy()
        if self.tv_filter is not None:
            tv, tv_cov = self.tv_filter.update(obs[4:])
        else:
            tv, tv_cov = obs[4:].copy(), None
        n = self.options.horizon

        self.predictor.observe(ev, tv)
        ev_expected = self._expected_ev_states(ev)
        prediction = self.predictor.predict(tv, self._predictor_ev_plan(ev, ev_expected))
        var = prediction.var
        if tv_cov is not None:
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
        plan_states = self._plan_states if self._plan_states is not None else ev_expected
        self.diagnostics = SMPCDiagnostics(
            step=self._step, action=action.copy(), plan_states=plan_states,
            plan_inputs=self._plan_inputs if self._plan_inputs is not None else np.zeros((n, 2)),
            tv_estimate=tv, tv_mean=prediction.mean, tv_var=var, tv_samples=prediction.samples,
            constraint_rows=cons.rows, case=cons.case, side=cons.side, rectangles=cons.rectangles,
            levelled=cons.levelled, beta=self.options.beta, eta=self.constraints.settings.eta,
            solver_status=result.status, solved=result.solved, fallback=fallback,
            slack=result.slack if result.solved else np.full(n, np.nan), counters=dict(self.counters),
            timings_ms=timings, gp_size=getattr(getattr(self.predictor, "gp", None), "n", 0),
        )  # fmt: skip
        return action

    def _expected_ev_states(self, ev: np.ndarray) -> np.ndarray:
        """EV states expected at steps 0..N: the previous plan shifted, extended at constant speed."""
        n, dt = self.options.horizon, self.config.dt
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
        return expected[: self.options.horizon]

    def _safe_input(self, ev: np.ndarray) -> np.ndarray:
        """Brake as hard as the rate bound allows and steer the heading back to the road's."""
        cfg = self.config
        du = np.asarray(cfg.ev_du_max)
        a = max(cfg.ev_u_min[0], self._u_prev[0] - du[0])
        delta = float(np.clip(-ev[2], self._u_prev[1] - du[1], self._u_prev[1] + du[1]))
        return np.array([a, float(np.clip(delta, cfg.ev_u_min[1], cfg.ev_u_max[1]))])

    # --- drawing -----------------------------------------------------------------------------
    def overlay(self) -> Any:
        diag = self.diagnostics
        if diag is None:
            return None
        from gp_overtake_env.rendering import Overlay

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

    name = "mpc"
    Options = MPCOptions


class FixedSMPCAgent(SMPCAgent):
    """SMPC with a fixed (non-learned) Gaussian TV model."""

    name = "smpc_fixed"
    Options = FixedSMPCOptions

    def _make_predictor(self) -> TVPredictor:
        return FixedGaussianPredictor(self.config.dt, self.options.horizon, self.options.accel_std)


class GPSMPCAgent(SMPCAgent):
    """The paper's GP-SMPC."""

    name = "gp_smpc"
    Options = GPSMPCOptions

    def _make_predictor(self) -> TVPredictor:
        opt = self.options
        hyperparameters = opt.hyperparameters
        if hyperparameters is None and self.tv_filter is not None:
            hyperparameters = noise_aware_hyperparameters(self.tv_filter)
        return GPPredictor(
            self.config.dt, opt.horizon, opt.n_samples, opt.capacity, opt.prior_mean, opt.sampler,
            opt.fit_every, opt.fit_iters, hyperparameters,
        )  # fmt: skip


def noise_aware_hyperparameters(tv_filter: TVKalmanFilter) -> Any:
    """Default GP hyperparameters whose noise covers the filtered estimate's error.

    The GP learns from deltas of consecutive *estimates*; each carries the filter's error, so a
    target's noise variance is about ``2 diag(P)`` (steady state). With the near-noise-free
    default the GP would interpolate that noise and extrapolate wildly along the horizon. One
    noise/signal ratio for all four outputs (the largest) keeps them sharing one Cholesky factor.
    """
    from agents.gp import GPHyperparameters

    default = GPHyperparameters()
    target_noise = 2.0 * np.diag(tv_filter.steady_state_covariance())
    ratio = max(float(np.max((default.noise_var + target_noise) / default.signal_var)), 1e-12)
    return GPHyperparameters(
        lengthscales=default.lengthscales, signal_var=default.signal_var, noise_var=ratio * default.signal_var
    )

    def _predictor_ev_plan(self, ev: np.ndarray, expected: np.ndarray) -> np.ndarray:
        if self.options.ev_input == "constant":  # the ablation: hold the current EV state
            return np.tile(ev, (self.options.horizon, 1))
        return super()._predictor_ev_plan(ev, expected)
