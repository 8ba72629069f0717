"""TV predictors for the MPC: what the EV believes the TV will do over the horizon.

All share one interface so the same SMPC can run with a learned, a fixed or no uncertainty
model (the GP-SMPC and its baselines differ only here):

* :class:`GPPredictor` — the paper: an online GP of the TV's state delta, ``M`` sampled
  trajectories by sequential posterior sampling, their mean and variance.
* :class:`FixedGaussianPredictor` — constant-velocity mean, covariance grown by a fixed
  white-acceleration model (not learned).
* :class:`ConstantVelocityPredictor` — deterministic constant velocity, zero variance.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from agents.gp.kernels import GPHyperparameters
from agents.smpc.options import GPOptions
from gp_overtake_env.dynamics import tv_matrices

if TYPE_CHECKING:
    from agents.gp.online_gp import OnlineGP


@dataclass
class TVPrediction:
    """Predicted TV mean and variance ``(N+1, 4)`` at steps ``0..N`` (and samples if any)."""

    mean: np.ndarray
    var: np.ndarray
    samples: np.ndarray | None = None
    """``(M, N+1, 4)`` sampled trajectories, for predictors that sample."""
    rough: bool = False
    """A stand-in for an opponent that could not constrain the plan (:meth:`TVPredictor.rough_prediction`),
    not the predictor's own model: calibration leaves it out."""


class TVPredictor(ABC):
    """``reset`` per episode, ``observe`` once per step, ``predict`` over the horizon."""

    def __init__(self, dt: float, horizon: int) -> None:
        self.dt = dt
        self.horizon = horizon
        self.timings: dict[str, float] = {}

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def observe(self, ev_state: np.ndarray, tv_state: np.ndarray) -> None:
        """The current EV state and TV estimate (learning predictors add a data point)."""
        return None  # the fixed predictors learn nothing

    def set_estimate_error(self, var: np.ndarray) -> None:
        """The variance ``(4,)`` of the error of the TV estimates passed to :meth:`observe`.

        The agent calls it at reset and whenever its sensor-noise estimate changes; learning
        predictors account for it in their data (the fixed ones ignore it).
        """
        return None

    @abstractmethod
    def predict(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        """Prediction from ``tv_state``; ``ev_plan (N, 4)``: the EV's expected states at steps 0..N-1."""

    def rough_prediction(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        """A cheap prediction for an opponent that cannot constrain this step's plan (far ahead or
        passed); the fixed predictors are cheap already and give their own."""
        return self.predict(tv_state, ev_plan)

    def _cv_mean(self, tv_state: np.ndarray) -> np.ndarray:
        a, _ = tv_matrices(self.dt)
        out = [np.asarray(tv_state, dtype=float)]
        for _ in range(self.horizon):
            out.append(a @ out[-1])
        return np.array(out)


def shift_longitudinally(prediction: TVPrediction, dx: np.ndarray, dvx: np.ndarray) -> TVPrediction:
    """The prediction with ``dx``, ``dvx`` ``(N+1,)`` added to every trajectory's ``x`` and ``vx``
    (a deterministic change of the TV's longitudinal motion: the variance is unchanged)."""
    mean = prediction.mean.copy()
    mean[:, 0] += dx
    mean[:, 1] += dvx
    samples = prediction.samples
    if samples is not None:
        samples = samples.copy()
        samples[:, :, 0] += dx
        samples[:, :, 1] += dvx
    return TVPrediction(mean=mean, var=prediction.var, samples=samples, rough=prediction.rough)


class ConstantVelocityPredictor(TVPredictor):
    """Deterministic constant-velocity TV prediction (variance 0)."""

    def predict(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        mean = self._cv_mean(tv_state)
        self.timings = {"gp_update": 0.0, "sampling": 0.0}
        return TVPrediction(mean=mean, var=np.zeros_like(mean))


class FixedGaussianPredictor(TVPredictor):
    """Constant-velocity mean; covariance ``P_{k+1} = A P_k A' + B W B'`` with fixed ``W``."""

    def __init__(self, dt: float, horizon: int, accel_std: tuple[float, float]) -> None:
        super().__init__(dt, horizon)
        a, b = tv_matrices(dt)
        w = b @ np.diag(np.square(accel_std)) @ b.T
        cov, var = np.zeros((4, 4)), [np.zeros(4)]
        for _ in range(horizon):
            cov = a @ cov @ a.T + w
            var.append(np.diag(cov).copy())
        self._var = np.array(var)

    def predict(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        self.timings = {"gp_update": 0.0, "sampling": 0.0}
        return TVPrediction(mean=self._cv_mean(tv_state), var=self._var.copy())


class GPPredictor(TVPredictor):
    """The paper's learned predictor: online GP + sequential posterior sampling.

    Beyond the paper (each measured in the README's calibration study):

    * **Shipped hyperparameters**: by default the offline marginal-likelihood fit
      (:mod:`agents.gp.shipped`, made by ``python -m experiments.gp_fit`` on training seeds).
    * **Paired draws** (``paired_draws``): the residual of the constant-velocity prior over one
      step is ``B u`` for the TV's (unknown) input ``u``, so ``dx = dt/2 * dvx`` and
      ``dy = dt/2 * dvy`` exactly. With one kernel for all outputs the posteriors of the two are
      scaled copies, and drawing both with *one* standard normal keeps every sampled trajectory
      a trajectory of the double integrator (independent draws give it position jumps that no
      input explains).
    * **Warm-up** (``warmup_points``): until the GP holds that many points its prediction is the
      fixed, conservative constant-velocity-plus-white-acceleration model
      (:class:`FixedGaussianPredictor` with ``warmup_accel_std``), not an almost empty GP.
    * **Estimate error** (:meth:`set_estimate_error`): the GP learns from deltas of *estimated*
      states, so their error (variance ``v`` per state) enters every target with about ``2 v``;
      it is added to the noise (one ratio for all outputs, the largest, so the outputs keep one
      shared Cholesky factor).
    """

    def __init__(
        self, dt: float, horizon: int, options: GPOptions, hyperparameters: GPHyperparameters | None = None
    ) -> None:
        """``hyperparameters`` (default ``options.hyperparameters``, else the shipped fit) start the GP."""
        super().__init__(dt, horizon)
        from agents.gp import gp_features, require_torch
        from agents.gp import prior_mean as make_prior_mean
        from agents.gp.shipped import shipped_hyperparameters

        require_torch()

        self.options = options
        self.features = gp_features
        self.prior = make_prior_mean(options.prior_mean, dt)
        self.initial_hyperparameters = hyperparameters or options.hyperparameters or shipped_hyperparameters()
        self.hyperparameters = self.initial_hyperparameters
        """The hyperparameters in use at the start of an episode (the initial ones plus the estimate error)."""
        self.gp = self._make_gp()
        self.n_samples = options.n_samples
        self.sampler = options.sampler
        self.fit_every = options.fit_every
        self.fit_iters = options.fit_iters
        self.warmup = FixedGaussianPredictor(dt, horizon, options.warmup_accel_std)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._steps = 0

    def _make_gp(self) -> OnlineGP:
        from agents.gp.online_gp import OnlineGP

        return OnlineGP(self.hyperparameters, capacity=self.options.capacity)

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        # Back to the initial hyperparameters: the last episode's noise-adjusted ones made a reused
        # agent differ from a new one (by 1e-8 in its actions on `noisy`; a resumed benchmark differed).
        self.hyperparameters = self.initial_hyperparameters
        self.gp = self._make_gp()
        self._previous = None
        self._steps = 0

    def set_estimate_error(self, var: np.ndarray) -> None:
        var = np.broadcast_to(np.asarray(var, dtype=float), (4,))
        if not np.all(np.isfinite(var)) or np.any(var < 0):
            raise ValueError(f"estimate-error variance must be finite and >= 0, got {var}")
        h = with_estimate_error(self.initial_hyperparameters, var)
        old_ratio = float(self.hyperparameters.noise_var[0] / self.hyperparameters.signal_var[0])
        new_ratio = float(h.noise_var[0] / h.signal_var[0])
        self.hyperparameters = h
        if abs(new_ratio / old_ratio - 1.0) > 0.05:  # refactorise only for a material change
            self.gp.set_hyperparameters(h)

    def observe(self, ev_state: np.ndarray, tv_state: np.ndarray) -> None:
        t0 = time.perf_counter()
        if self._previous is not None:
            ev_prev, tv_prev = self._previous
            residual = tv_state - tv_prev - self.prior(ev_prev, tv_prev)
            self.gp.add(self.features(ev_prev, tv_prev), residual)
        self._previous = (np.array(ev_state, dtype=float), np.array(tv_state, dtype=float))
        self._steps += 1
        if self.fit_every > 0 and self._steps % self.fit_every == 0 and self.gp.n >= 10:
            from agents.gp import fit_hyperparameters

            # Tied outputs keep one shared Cholesky factor for the four GPs (4x cheaper sampling).
            # Warm-started from the last fit; prior and bounds stay around the configured values
            # (never around the last fit: the bounds would drift from refit to refit).
            fitted = fit_hyperparameters(
                self.gp.X, self.gp.Y, self.gp.hyperparameters, iters=self.fit_iters, tie_outputs=True,
                prior=self.hyperparameters,
            )  # fmt: skip
            self.gp.set_hyperparameters(fitted)
        self.timings = {"gp_update": (time.perf_counter() - t0) * 1e3}

    def predict(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        from agents.gp import sample_tv_trajectories

        t0 = time.perf_counter()
        if self.warming_up:
            prediction = self.warmup.predict(tv_state, ev_plan)
            self.timings["sampling"] = (time.perf_counter() - t0) * 1e3
            return prediction
        samples = sample_tv_trajectories(
            self.gp, np.asarray(tv_state, float), ev_plan, self.draws(), self.prior, dt=self.dt,
            method=self.sampler, rng=self.rng, features=self.features,
        )  # fmt: skip
        self.timings["sampling"] = (time.perf_counter() - t0) * 1e3
        return sampled_prediction(samples)

    @property
    def samples_in_batch(self) -> bool:
        """Past its warm-up, sampling with ``"batched"`` and predicting as this class does: its
        sampling can share a pass with other opponents' (:func:`predict_together`)."""
        return type(self).predict is GPPredictor.predict and self.sampler == "batched" and not self.warming_up

    @property
    def warming_up(self) -> bool:
        """Too few points yet: the prediction is the warm-up model's (class doc)."""
        return self.gp.n < self.options.warmup_points

    def draws(self) -> np.ndarray:
        """The standard normals ``(N, M, 4)`` of one prediction, from this predictor's generator."""
        eps = self.rng.standard_normal((self.horizon, self.n_samples, 4))
        if self.options.paired_draws:
            eps[..., 0] = eps[..., 1]  # dx with dvx, dy with dvy: one input u per axis (class doc)
            eps[..., 2] = eps[..., 3]
        return eps

    def rough_prediction(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        # The draws are still taken (about 20 µs): the generator is shared by the opponents, so
        # whether this one is predicted roughly must not change the samples of the others.
        if not self.warming_up:
            self.draws()
        self.timings["sampling"] = 0.0
        return replace(self.warmup.predict(tv_state, ev_plan), rough=True)


def sampled_prediction(samples: np.ndarray) -> TVPrediction:
    """The prediction of sampled trajectories ``(M, N+1, 4)``: their mean and variance."""
    from agents.gp import trajectory_statistics

    mean, var, _ = trajectory_statistics(samples)
    return TVPrediction(mean=mean, var=var, samples=samples)


def predict_together(
    predictors: Sequence[TVPredictor],
    tv_states: Sequence[np.ndarray],
    ev_plan: np.ndarray,
    needed: Sequence[bool],
) -> list[TVPrediction]:
    """Every opponent's prediction; the ``needed`` ones in full, the others rough.

    The GP predictors that sample with ``"batched"`` and hold the same number of points in the same
    output groups share one sampling pass (:func:`~agents.gp.sampling.sample_many_tv_trajectories`: the same numbers as
    one call each, at a fraction of the cost); every opponent takes its draws in opponent order,
    as one call each would (a rough prediction too). Anything else predicts on its own.
    A rough prediction (:meth:`TVPredictor.rough_prediction`) is for an opponent that cannot
    constrain this step's plan (the caller's decision): a GP's warm-up model, no sampling.
    """
    out: list[TVPrediction | None] = [None] * len(predictors)
    # Stacked together: GPs of one size and one output grouping (a fit can split the groups).
    batch: dict[tuple[int, int], list[tuple[int, GPPredictor, np.ndarray]]] = {}
    for i, (predictor, tv) in enumerate(zip(predictors, tv_states, strict=True)):
        if not needed[i]:
            out[i] = predictor.rough_prediction(tv, ev_plan)
        elif isinstance(predictor, GPPredictor) and predictor.samples_in_batch:
            batch.setdefault((predictor.gp.n, predictor.gp.groups), []).append(
                (i, predictor, predictor.draws())
            )
        else:
            out[i] = predictor.predict(tv, ev_plan)
    if batch:  # torch only when some GP samples (mpc and smpc_fixed run without it)
        from agents.gp.sampling import sample_many_tv_trajectories
    for group in batch.values():
        t0 = time.perf_counter()
        first = group[0][1]
        samples = sample_many_tv_trajectories(
            [p.gp for _, p, _ in group], np.array([tv_states[i] for i, _, _ in group], dtype=float), ev_plan,
            np.stack([eps for _, _, eps in group]), first.prior, first.features,
        )  # fmt: skip
        share = (time.perf_counter() - t0) * 1e3 / len(group)
        for (i, p, _), opponent_samples in zip(group, samples, strict=True):
            out[i] = sampled_prediction(opponent_samples)
            p.timings["sampling"] = share
    return [p for p in out if p is not None]


def with_estimate_error(h: GPHyperparameters, var: np.ndarray) -> GPHyperparameters:
    """``h`` with the noise raised by ``2 var`` (the targets' share of the estimate error).

    One noise/signal ratio for all four outputs (the largest), so that they keep sharing one
    Cholesky factor; with ``var = 0`` this returns ``h`` itself.
    """
    var = np.asarray(var, dtype=float)
    if not np.any(var > 0):
        return h
    ratio = float(np.max((h.noise_var + 2.0 * var) / h.signal_var))
    return GPHyperparameters(
        lengthscales=h.lengthscales, signal_var=h.signal_var, noise_var=ratio * h.signal_var
    )
