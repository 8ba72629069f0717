"""Options of the MPC agents, composed of small frozen option groups.

Users pass them flat (``agents.make("gp_smpc", env, beta=0.9, n_samples=20)``); each name goes to
the group that owns it (:func:`agents.base.build_options`):

=================  ====================================  =======================================
group              class                                 names
=================  ====================================  =======================================
``qp``             :class:`~agents.smpc.qp.QPTuning`      horizon, soft_collision, slack_*, eps_*,
                                                         max_iter, polish
``constraints``    :class:`~agents.smpc.constraints.      beta, tighten, eps_safe, c_a, far_gap,
                   ConstraintTuning`                     front_margin, c_sd, slope_margin, …
``estimator``      :class:`EstimatorOptions`             state_estimator, filter_accel_std
``gp``             :class:`GPOptions` (``gp_smpc``)       n_samples, capacity, prior_mean, sampler,
                                                         fit_every, fit_iters, ev_input,
                                                         hyperparameters
=================  ====================================  =======================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

from agents.gp.kernels import GPHyperparameters
from agents.smpc.constraints import ConstraintTuning
from agents.smpc.qp import QPTuning
from agents.validation import check_int, check_pair

StateEstimator = Literal["auto", "kalman", "none"]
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
    """How the TV state is estimated from the (possibly noisy) measurement."""

    state_estimator: StateEstimator = "auto"
    """``auto``: a Kalman filter when the sensor model is noisy; ``kalman``; ``none``."""
    filter_accel_std: tuple[float, float] = (1.0, 0.4)
    """The filter's white TV acceleration ``(longitudinal, lateral)`` [m/s^2]."""

    def __post_init__(self) -> None:
        check_choice("state_estimator", self.state_estimator, StateEstimator)
        check_pair("filter_accel_std", self.filter_accel_std, low_open=True)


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
    """Kernel hyperparameters; None for the defaults (noise-aware under sensor noise)."""

    def __post_init__(self) -> None:
        check_int("n_samples", self.n_samples, low=2, high=10_000)  # a sample variance needs two
        check_int("capacity", self.capacity, low=1, high=5_000)
        check_int("fit_every", self.fit_every, low=0)
        check_int("fit_iters", self.fit_iters, low=1)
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
