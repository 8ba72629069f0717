"""The GP hyperparameters the package ships: fitted offline by marginal likelihood.

``agents/models/gp_hyperparameters.json`` is written by ``python -m experiments.gp_fit`` (which
records closed-loop episodes on *training* seeds, fits, and stores what it did: families, seeds,
episode and point counts, the objective, package version and date). :func:`shipped_hyperparameters`
is the default of ``gp_smpc`` (``GPOptions.hyperparameters=None``) and the centre of the online
refit's prior and bounds. The hand-set values of :class:`~agents.gp.kernels.GPHyperparameters`
remain the *offline* fit's prior centre.

The file is plain JSON (no pickles): loading it runs no code.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.gp.kernels import GPHyperparameters

SHIPPED_PATH = Path(__file__).resolve().parent.parent / "models" / "gp_hyperparameters.json"
CIRCUIT_PATH = SHIPPED_PATH.with_name("gp_hyperparameters_circuit.json")
"""The fit on circuit episodes (``gp_fit --families circuit``): ``gp_smpc``'s default on a circuit,
where the TV brakes and accelerates for every corner (the straight-road fit's TVs hold their speed)."""


def hyperparameters_to_dict(h: GPHyperparameters) -> dict[str, list[Any]]:
    return {
        "lengthscales": np.asarray(h.lengthscales).tolist(),
        "signal_var": np.asarray(h.signal_var).tolist(),
        "noise_var": np.asarray(h.noise_var).tolist(),
    }


def hyperparameters_from_dict(data: dict[str, Any]) -> GPHyperparameters:
    return GPHyperparameters(
        lengthscales=np.asarray(data["lengthscales"], dtype=float),
        signal_var=np.asarray(data["signal_var"], dtype=float),
        noise_var=np.asarray(data["noise_var"], dtype=float),
    )


@functools.cache
def shipped_card(path: Path = SHIPPED_PATH) -> dict[str, Any]:
    """The whole shipped file: ``hyperparameters`` plus the fit's metadata."""
    with open(path) as f:
        return dict(json.load(f))


def shipped_hyperparameters(path: Path = SHIPPED_PATH) -> GPHyperparameters:
    """The shipped, offline-fitted hyperparameters (see the module doc)."""
    return hyperparameters_from_dict(shipped_card(path)["hyperparameters"])
