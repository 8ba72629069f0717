"""GP inputs and prior means for learning the target vehicle (TV) dynamics.

Conventions: ego (EV) state ``ev = [s, d, phi, v]``, TV state ``tv = [x, vx, y, vy]``.
The GP models the one-step TV state change ``tv_{n+1} - tv_n`` *minus* a prior mean
(the GP learns the residual), one independent GP per output.

Why translation-invariant inputs: on a straight race track the absolute positions ``s``
and ``x`` grow without bound (60 m/s -> 12 m per step). With an SE kernel on absolute
positions every new point would lie "far" from all stored data along that axis, so the
posterior would fall back to the prior at every step and nothing learned would transfer.
Only the longitudinal gap ``x - s`` matters for the TV's behaviour (blocking depends on
where the EV is relative to it), so we replace ``(s, x)`` by ``x - s`` and keep the other,
bounded, coordinates as they are.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

#: Names of the GP input columns produced by :func:`gp_features`.
FEATURE_NAMES: tuple[str, ...] = ("gap_x_minus_s", "d", "phi", "v", "vx", "y", "vy")
#: Names of the GP outputs (TV state deltas, in TV state order).
OUTPUT_NAMES: tuple[str, ...] = ("dx", "dvx", "dy", "dvy")
INPUT_DIM = len(FEATURE_NAMES)  # 7
OUTPUT_DIM = len(OUTPUT_NAMES)  # 4

#: ``(ev, tv) -> prior deltas``; shapes ``(..., 4), (..., 4) -> (..., 4)`` (broadcasting).
PriorMean = Callable[[np.ndarray, np.ndarray], np.ndarray]


def gp_features(ev: np.ndarray, tv: np.ndarray) -> np.ndarray:
    """Translation-invariant GP input ``[x - s, d, phi, v, vx, y, vy]``.

    Args:
        ev: EV state(s) ``[s, d, phi, v]``, shape ``(..., 4)``.
        tv: TV state(s) ``[x, vx, y, vy]``, shape ``(..., 4)``; broadcast against ``ev``.

    Returns:
        Float64 array of shape ``(..., 7)`` (the broadcast batch shape).
    """
    ev = np.asarray(ev, dtype=np.float64)
    tv = np.asarray(tv, dtype=np.float64)
    if ev.shape[-1] != 4 or tv.shape[-1] != 4:
        raise ValueError(f"ev and tv must end in 4, got {ev.shape} and {tv.shape}")
    shape = np.broadcast_shapes(ev.shape[:-1], tv.shape[:-1])
    out = np.empty((*shape, INPUT_DIM))
    out[..., 0] = tv[..., 0] - ev[..., 0]
    out[..., 1:4] = ev[..., 1:4]
    out[..., 4:7] = tv[..., 1:4]
    return out


def constant_velocity_prior(ev: np.ndarray, tv: np.ndarray, dt: float) -> np.ndarray:
    """Constant-velocity prior delta ``[vx*dt, 0, vy*dt, 0]``, shape ``(..., 4)``.

    With this prior the GP only has to learn the (small) effect of the TV's accelerations,
    which keeps the residual scales tiny and makes the zero-mean GP prior a good guess far
    from the data. ``ev`` only takes part in broadcasting.
    """
    ev = np.asarray(ev, dtype=np.float64)
    tv = np.asarray(tv, dtype=np.float64)
    shape = np.broadcast_shapes(ev.shape[:-1], tv.shape[:-1])
    out = np.zeros((*shape, 4))
    out[..., 0] = tv[..., 1] * dt
    out[..., 2] = tv[..., 3] * dt
    return out


def zero_prior(ev: np.ndarray, tv: np.ndarray, dt: float = 0.0) -> np.ndarray:
    """The paper's zero prior mean: zeros of shape ``(..., 4)`` (broadcast of ev and tv)."""
    shape = np.broadcast_shapes(np.shape(ev)[:-1], np.shape(tv)[:-1])
    return np.zeros((*shape, 4))


_PRIORS = {"constant_velocity": constant_velocity_prior, "zero": zero_prior}


def prior_mean(name: str = "constant_velocity", dt: float = 0.2) -> PriorMean:
    """Return the prior-mean callable ``(ev, tv) -> deltas (..., 4)`` called ``name``.

    Names: ``"constant_velocity"`` (default; see :func:`constant_velocity_prior`) and
    ``"zero"`` (the paper's). Raises ``ValueError`` for any other name.
    """
    if name not in _PRIORS:
        raise ValueError(f"unknown prior mean {name!r}; choose from {sorted(_PRIORS)}")
    return functools.partial(_PRIORS[name], dt=dt)  # a partial, not a closure: it pickles


def training_pair(
    ev: np.ndarray, tv: np.ndarray, tv_next: np.ndarray, prior: PriorMean
) -> tuple[np.ndarray, np.ndarray]:
    """One GP data point from a transition: ``(gp_features(ev, tv), tv_next - tv - prior(ev, tv))``.

    The target is the residual the GP learns, so that sampling reconstructs
    ``tv_next = tv + prior(ev, tv) + f``. Shapes: inputs ``(..., 4)``; returns
    ``(..., 7)`` and ``(..., 4)``.
    """
    tv = np.asarray(tv, dtype=np.float64)
    y = np.asarray(tv_next, dtype=np.float64) - tv - prior(ev, tv)
    return gp_features(ev, tv), y
