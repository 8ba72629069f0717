"""Numerical core of the GP-SMPC target-vehicle model.

* :mod:`~agents.gp.features`: translation-invariant GP inputs and the prior means;
* :mod:`~agents.gp.kernels`: SE-ARD kernel and :class:`GPHyperparameters`;
* :mod:`~agents.gp.online_gp`: :class:`OnlineGP`, bounded FIFO data with O(n^2) updates;
* :mod:`~agents.gp.hyperparams`: marginal-likelihood fitting (torch);
* :mod:`~agents.gp.sampling`: sequential posterior sampling of TV trajectories;
* :mod:`~agents.gp.pathwise`: pathwise (decoupled) posterior function draws, an approximation.
"""

from __future__ import annotations

import importlib
from typing import Any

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
from agents.gp.kernels import GPHyperparameters, se_ard, unit_se_ard

# The torch-backed parts load on first use, so that the kernels and features (and the agents
# that only need them) work without the ``gp`` extra.
_LAZY = {
    "FitBounds": "agents.gp.hyperparams",
    "fit_hyperparameters": "agents.gp.hyperparams",
    "log_marginal_likelihood": "agents.gp.hyperparams",
    "GPCache": "agents.gp.online_gp",
    "OnlineGP": "agents.gp.online_gp",
    "PathwiseFunctions": "agents.gp.pathwise",
    "draw_pathwise_functions": "agents.gp.pathwise",
    "sample_tv_trajectories": "agents.gp.sampling",
    "trajectory_statistics": "agents.gp.sampling",
}
TORCH_HINT = "the GP needs torch (the 'gp' extra): pip install 'gp-overtake[gp]'"


def require_torch() -> None:
    """Raise an ``ImportError`` with the install hint unless torch can be imported."""
    try:
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"{TORCH_HINT}  [{exc}]") from exc


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        require_torch()
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'agents.gp' has no attribute {name!r}")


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
