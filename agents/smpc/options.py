"""Options of the MPC agents, composed of small frozen option groups.

Users pass them flat (``agents.make("gp_smpc", env, beta=0.9, n_samples=20)``); each name goes to
the group that owns it (:func:`agents.base.build_options`):

=================  ====================================  =======================================
group              class                                 names
=================  ====================================  =======================================
``qp``             :class:`~agents.smpc.qp.QPTuning`      horizon, soft_collision, recover,
                                                         drop_back, drop_back_spread,
                                                         tolerated_slack,
                                                         slack_*, eps_*,
                                                         max_iter, several_hard_max_iter,
                                                         retry_max_iter, exact_rescue,
                                                         rescue_after, rescue_max_iter,
                                                         infeasibility_probe, probe_after,
                                                         exact_least_violation, polish,
                                                         relinearize, relinearize_rollout,
                                                         edge_heading,
                                                         road_margin,
                                                         circuit_road_margin
``constraints``    :class:`~agents.smpc.constraints.      beta, tighten, eps_safe, c_a, far_gap,
                   ConstraintTuning`                     front_margin, c_sd, slope_margin, …
``estimator``      :class:`EstimatorOptions`             state_estimator, filter_accel_std,
                                                         sensor_noise, sensor_noise_prior,
                                                         noise_prior_weight, noise_floor
``pressure``       :class:`~agents.smpc.pressure.         follow_pressure, probe_offset,
                   PressureTuning`                       probe_gap, approach_decel
``gp``             :class:`GPOptions` (``gp_smpc``)       n_samples, capacity, prior_mean, sampler,
                                                         fit_every, fit_iters, ev_input,
                                                         hyperparameters, paired_draws,
                                                         warmup_points, warmup_accel_std
=================  ====================================  =======================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

from agents.gp.kernels import GPHyperparameters
from agents.smpc.constraints import ConstraintTuning
from agents.smpc.pressure import PressureTuning
from agents.smpc.qp import QPTuning
from agents.validation import check_bool, check_int, check_pair, check_real

StateEstimator = Literal["auto", "kalman", "none"]
SensorNoise = Literal["estimate", "config"]
PriorMean = Literal["constant_velocity", "zero"]
Sampler = Literal["batched", "naive", "pathwise"]
EVInput = Literal["shifted_plan", "constant"]


def check_choice(name: str, value: object, choices: object) -> None:
    """Raise ``ValueError`` unless ``value`` is one of the ``Literal`` type ``choices``."""
    valid = get_args(choices)
    if value not in valid:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, valid))}; got {value!r}")


@dataclass(frozen=True)
class EstimatorOptions:
    """How the TV state is estimated from the (possibly noisy) measurement.

    The sensor's noise level is estimated online by default
    (:class:`~agents.smpc.estimation.SensorNoiseEstimator`): the env's configured
    ``sensor_noise_std`` is privileged information a real car does not have exactly, so it is
    only the estimate's prior (``sensor_noise="config"`` reads it as the truth, the old behaviour).
    """

    state_estimator: StateEstimator = "auto"
    """``auto``: a Kalman filter while the sensor noise (estimate) is above 0; ``kalman``; ``none``."""
    filter_accel_std: tuple[float, float] = (1.0, 0.4)
    """The filter's white TV acceleration ``(longitudinal, lateral)`` [m/s^2]."""
    sensor_noise: SensorNoise = "estimate"
    """``estimate``: the noise std from the measurements, the prior below; ``config``: the
    controller spec's ``sensor_noise_std`` as the truth."""
    sensor_noise_prior: float | tuple[float, float, float, float] | None = None
    """Prior of the estimate: a std for all of ``[x, vx, y, vy]`` or one each; None: the spec's
    ``sensor_noise_std``. 0 means "noise-free", which the first noisy residual refutes."""
    noise_prior_weight: float = 10.0
    """Weight of a non-zero prior, in pseudo-steps (measurements' worth)."""
    noise_floor: float = 1e-3
    """[m] An axis whose exact double-integrator residuals have an RMS at or below this is noise-free."""

    def __post_init__(self) -> None:
        check_choice("state_estimator", self.state_estimator, StateEstimator)
        check_choice("sensor_noise", self.sensor_noise, SensorNoise)
        check_pair("filter_accel_std", self.filter_accel_std, low_open=True)
        prior = self.sensor_noise_prior
        if prior is not None:
            if isinstance(prior, (tuple, list)):
                if len(prior) != 4:
                    raise ValueError(f"sensor_noise_prior must be a number or 4 numbers, got {prior!r}")
                for i, value in enumerate(prior):
                    check_real(f"sensor_noise_prior[{i}]", value, low=0.0)
            else:
                check_real("sensor_noise_prior", prior, low=0.0)
        check_real("noise_prior_weight", self.noise_prior_weight, low=0.0)
        check_real("noise_floor", self.noise_floor, low=0.0, low_open=True)


@dataclass(frozen=True)
class GPOptions:
    """The learned TV predictor of ``gp_smpc``."""

    n_samples: int = 50
    """``M`` sampled TV trajectories."""
    capacity: int = 200
    """Bound on the GP data set (oldest points evicted)."""
    prior_mean: PriorMean = "constant_velocity"
    """GP prior mean: ``constant_velocity`` (learn the residual) or ``zero`` (the paper)."""
    sampler: Sampler = "batched"
    """``batched`` (exact, incremental), ``naive`` (exact, re-factorising) or ``pathwise``."""
    fit_every: int = 0
    """Refit the hyperparameters by marginal likelihood every this many steps (0: never)."""
    fit_iters: int = 30
    """Optimiser iterations per refit."""
    ev_input: EVInput = "shifted_plan"
    """EV part of the GP input along the horizon: the previous plan shifted, or ``constant``
    (the current EV state held over the horizon, an ablation)."""
    hyperparameters: GPHyperparameters | None = None
    """Kernel hyperparameters; None for the shipped offline fit (:mod:`agents.gp.shipped`)."""
    paired_draws: bool = True
    """Draw ``(dx, dvx)`` and ``(dy, dvy)`` with one normal each (consistent double-integrator
    samples, see :class:`~agents.smpc.predictors.GPPredictor`); False: four independent draws."""
    warmup_points: int = 10
    """Below this many GP points the prediction is the fixed Gaussian model (safe while learning)."""
    warmup_accel_std: tuple[float, float] = (1.0, 0.4)
    """The warm-up model's white TV acceleration ``(longitudinal, lateral)`` [m/s^2]."""

    def __post_init__(self) -> None:
        check_int("n_samples", self.n_samples, low=2, high=10_000)  # a sample variance needs two
        check_int("capacity", self.capacity, low=1, high=5_000)
        check_int("fit_every", self.fit_every, low=0)
        check_int("fit_iters", self.fit_iters, low=1)
        check_int("warmup_points", self.warmup_points, low=0)
        check_bool("paired_draws", self.paired_draws)
        check_pair("warmup_accel_std", self.warmup_accel_std)
        check_choice("prior_mean", self.prior_mean, PriorMean)
        check_choice("sampler", self.sampler, Sampler)
        check_choice("ev_input", self.ev_input, EVInput)
        if self.hyperparameters is not None and not isinstance(self.hyperparameters, GPHyperparameters):
            raise ValueError(
                f"hyperparameters must be an agents.gp.GPHyperparameters, got {type(self.hyperparameters).__name__}"
            )


@dataclass(frozen=True)
class SMPCOptions:
    """Options shared by all MPC agents."""

    qp: QPTuning = field(default_factory=QPTuning)
    constraints: ConstraintTuning = field(default_factory=ConstraintTuning)
    estimator: EstimatorOptions = field(default_factory=EstimatorOptions)
    pressure: PressureTuning = field(default_factory=PressureTuning)
    threads: int | None = 1
    """BLAS/OpenMP and torch threads *during each control step* (restored after it; None: leave
    them alone). At these sizes threads only cost."""

    def __post_init__(self) -> None:
        if self.threads is not None:
            check_int("threads", self.threads, low=1)


def _untightened() -> ConstraintTuning:
    return ConstraintTuning(tighten=False)


@dataclass(frozen=True)
class MPCOptions(SMPCOptions):
    """``mpc``: the same, without tightening by default."""

    constraints: ConstraintTuning = field(default_factory=_untightened)


@dataclass(frozen=True)
class FixedSMPCOptions(SMPCOptions):
    """``smpc_fixed``: plus the fixed Gaussian TV model."""

    accel_std: tuple[float, float] = (1.0, 0.4)
    """Std of the TV's white acceleration ``(longitudinal, lateral)`` in the fixed model [m/s^2]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_pair("accel_std", self.accel_std)


@dataclass(frozen=True)
class GPSMPCOptions(SMPCOptions):
    """``gp_smpc``: plus the GP predictor."""

    gp: GPOptions = field(default_factory=GPOptions)
