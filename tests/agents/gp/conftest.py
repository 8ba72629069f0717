"""Shared data for the GP tests: a blocking-like TV trajectory and distinct hyperparameters."""

from __future__ import annotations

import numpy as np
import pytest

from agents.gp import GPHyperparameters, OnlineGP, gp_features, prior_mean

DT = 0.2


def tv_step(tv: np.ndarray, ev: np.ndarray, i: int) -> np.ndarray:
    """The paper's TV double integrator with a blocking-like lateral reference."""
    ux = np.clip(-0.55 * (tv[1] - 58.0) + 0.5 * np.sin(i / 4), -15, 10)
    uy = np.clip(-0.63 * (tv[2] - 3.0 * np.sin(i / 9)) - 1.15 * tv[3], -0.4, 0.4)
    return np.array(
        [
            tv[0] + DT * tv[1] + 0.5 * DT**2 * ux,
            tv[1] + DT * ux,
            tv[2] + DT * tv[3] + 0.5 * DT**2 * uy,
            tv[3] + DT * uy,
        ]
    )


def make_transitions(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` transitions: GP inputs ``X (n, 7)``, residual targets ``Y (n, 4)`` (CV prior),
    and the final EV/TV states."""
    rng = np.random.default_rng(seed)
    prior = prior_mean("constant_velocity", DT)
    tv = np.array([25.0, 58.0, 0.0, 0.0])
    ev = np.array([0.0, 0.0, 0.0, 60.0])
    X, Y = [], []
    for i in range(n):
        tv_next = tv_step(tv, ev, i)
        X.append(gp_features(ev, tv))
        Y.append(tv_next - tv - prior(ev, tv))
        ev = ev + np.array([DT * ev[3], 0.05 * np.sin(i / 5) + 0.01 * rng.standard_normal(), 0.0, 0.0])
        ev[2] = 0.02 * np.sin(i / 5)
        tv = tv_next
    return np.array(X), np.array(Y), ev, tv


def distinct_hyperparameters() -> GPHyperparameters:
    """Different lengthscales and noise ratios per output: forces the 4-group (unshared) mode."""
    base = np.array([20.0, 2.0, 0.2, 10.0, 10.0, 2.0, 1.0])
    return GPHyperparameters(
        lengthscales=np.stack([base * f for f in (1.0, 0.7, 1.3, 0.9)]),
        signal_var=np.array([0.02, 0.1, 0.02, 0.08]) ** 2,
        noise_var=(np.array([1e-3, 2e-3, 5e-4, 1e-3]) * np.array([0.02, 0.1, 0.02, 0.08])) ** 2,
    )


def ev_plan_from(ev: np.ndarray, N: int) -> np.ndarray:
    return np.array([ev + np.array([DT * ev[3] * (k + 1), 0.1 * (k + 1), 0.01, 0.0]) for k in range(N)])


@pytest.fixture(params=["shared", "distinct"])
def hyper(request) -> GPHyperparameters:
    return GPHyperparameters() if request.param == "shared" else distinct_hyperparameters()


@pytest.fixture
def trained_gp(hyper) -> tuple[OnlineGP, np.ndarray, np.ndarray]:
    """A GP (capacity 40) fed 60 points, so eviction happened; plus the last EV and TV states."""
    X, Y, ev, tv = make_transitions(60)
    gp = OnlineGP(hyper, capacity=40)
    for x, y in zip(X, Y, strict=True):
        gp.add(x, y)
    return gp, ev, tv


@pytest.fixture
def helpers():
    """The helper functions above (test modules cannot import conftest under importlib mode)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        make_transitions=make_transitions,
        distinct_hyperparameters=distinct_hyperparameters,
        ev_plan_from=ev_plan_from,
        DT=DT,
    )
