"""Numerical core of the GP-SMPC target-vehicle model.

* :mod:`~agents.gp.features`: translation-invariant GP inputs and the prior means;
* :mod:`~agents.gp.kernels`: SE-ARD kernel and :class:`GPHyperparameters`;
* :mod:`~agents.gp.online_gp`: :class:`OnlineGP`, bounded FIFO data with O(n^2) updates;
* :mod:`~agents.gp.hyperparams`: marginal-likelihood fitting (torch);
* :mod:`~agents.gp.sampling`: sequential posterior sampling of TV trajectories.
"""

from agents.gp.features import (
    FEATURE_NAMES,
    INPUT_DIM,
    OUTPUT_DIM,
    OUTPUT_NAMES,
    PriorMean,
    constant_velocity_prior,
    gp_features,
    prior_mean,
    training_pair,
    zero_prior,
)
from agents.gp.hyperparams import FitBounds, fit_hyperparameters, log_marginal_likelihood
from agents.gp.kernels import GPHyperparameters, se_ard, unit_se_ard
from agents.gp.online_gp import GPCache, OnlineGP
from agents.gp.sampling import (
    PathwiseFunctions,
    draw_pathwise_functions,
    sample_tv_trajectories,
    trajectory_statistics,
)

__all__ = [
    "FEATURE_NAMES",
    "INPUT_DIM",
    "OUTPUT_DIM",
    "OUTPUT_NAMES",
    "FitBounds",
    "GPCache",
    "GPHyperparameters",
    "OnlineGP",
    "PathwiseFunctions",
    "PriorMean",
    "constant_velocity_prior",
    "draw_pathwise_functions",
    "fit_hyperparameters",
    "gp_features",
    "log_marginal_likelihood",
    "prior_mean",
    "sample_tv_trajectories",
    "se_ard",
    "trajectory_statistics",
    "training_pair",
    "unit_se_ard",
    "zero_prior",
]
