"""Squared-exponential ARD kernel and the GP hyperparameters (one GP per output).

``k_d(x, x') = sf2_d * exp(-0.5 * sum_i ((x_i - x'_i) / ell_{d,i})^2)`` for output ``d``.
All functions are vectorised and batched over the 4 outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.gp.features import OUTPUT_DIM

# --- defaults for the overtaking problem --------------------------------------------------
# Inputs [x - s, d, phi, v, vx, y, vy]. A lengthscale is the input change over which the
# TV's reaction (the residual of the constant-velocity prior) changes noticeably:
#  * gap x - s: tens of metres; the blocker reacts differently far behind vs close -> 20 m;
#  * d, y: within a 12 m road (|d| <= 5) the lateral reaction changes over about half a lane;
#    -> 2 m;
#  * phi: the EV heading stays within ~±0.1-0.2 rad -> 0.2 rad;
#  * v, vx: 40-65 m/s, reactions change on a ~10 m/s scale -> 10 m/s;
#  * vy: ~±1 m/s (the TV's lateral speed under uy in [-0.4, 0.4]) -> 1 m/s.
DEFAULT_LENGTHSCALES = np.array([20.0, 2.0, 0.2, 10.0, 10.0, 2.0, 1.0])
# Residual scales of the CV prior (T = 0.2 s, |ux| <= 15, |uy| <= 0.4 but the blocker's
# feedback keeps |ux| small): dx ~ 0.5 T^2 ux ~ 0.02 m, dvx ~ T ux ~ 0.1 m/s,
# dy ~ 0.5 T^2 uy ~ 0.02 m (conservative; 0.008 at the uy bound), dvy ~ T uy ~ 0.08 m/s.
DEFAULT_SIGNAL_STD = np.array([0.02, 0.1, 0.02, 0.08])
# The simulated transitions are noise-free, but the TV's behaviour is not a function of the 7
# features alone (its side commitment, ratchet and reaction delay depend on its history), so
# the data carry model-mismatch "noise". A noise std of 0.1 x the signal std (1 % in
# variance) stops the GP from extrapolating a trend out of two or three new points (with
# 1e-3 it predicted lateral accelerations far beyond the TV's limit right after a blocker
# started moving) and calibrates it: the true TV stays inside the 95 % prediction ellipse
# 90-98 % of the time on the blocking families, against 68-83 % with 1e-3 (README,
# "calibration"). The same ratio for every output also lets OnlineGP share one Cholesky
# factor across the 4 outputs (with equal lengthscales), which is 4x cheaper to sample from.
DEFAULT_NOISE_RATIO = 0.1


# Kernel values are floored at exp(-HALF_SQDIST_MAX) ~ 5e-131 (distances capped): otherwise
# exp of far points returns subnormal numbers, and x86 arithmetic on subnormals (in exp and
# in the triangular solves that follow) is ~100x slower. The change of any result is far
# below 1e-100 relative; squares and products of two floored values stay normal (~1e-262).
HALF_SQDIST_MAX = 300.0


def _as_positive(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=np.float64)  # a copy: the caller cannot mutate ours
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be positive and finite, got {arr}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GPHyperparameters:
    """SE-ARD hyperparameters for the 4 output GPs.

    Attributes:
        lengthscales: ``(4, D)`` per output and input dimension, > 0.
        signal_var: ``(4,)`` kernel variances ``sf2``, > 0.
        noise_var: ``(4,)`` observation-noise variances, > 0.

    Arrays are copied and made read-only on construction. ``D`` defaults to
    :data:`~agents.gp.features.INPUT_DIM` but any ``D`` is accepted (tests use small ones).
    """

    lengthscales: np.ndarray = field(default_factory=lambda: np.tile(DEFAULT_LENGTHSCALES, (OUTPUT_DIM, 1)))
    signal_var: np.ndarray = field(default_factory=lambda: DEFAULT_SIGNAL_STD**2)
    noise_var: np.ndarray = field(default_factory=lambda: (DEFAULT_NOISE_RATIO * DEFAULT_SIGNAL_STD) ** 2)

    def __post_init__(self) -> None:
        ls = np.asarray(self.lengthscales)
        if ls.ndim != 2 or ls.shape[0] != OUTPUT_DIM:
            raise ValueError(f"lengthscales must have shape ({OUTPUT_DIM}, D), got {ls.shape}")
        object.__setattr__(self, "lengthscales", _as_positive("lengthscales", ls, ls.shape))
        object.__setattr__(self, "signal_var", _as_positive("signal_var", self.signal_var, (OUTPUT_DIM,)))
        object.__setattr__(self, "noise_var", _as_positive("noise_var", self.noise_var, (OUTPUT_DIM,)))

    @property
    def input_dim(self) -> int:
        return int(self.lengthscales.shape[1])

    @classmethod
    def isotropic(
        cls, lengthscales: np.ndarray, signal_std: np.ndarray, noise_ratio: float = DEFAULT_NOISE_RATIO
    ) -> GPHyperparameters:
        """The same lengthscales ``(D,)`` for every output, noise std = ratio x signal std."""
        signal_std = np.asarray(signal_std, dtype=np.float64)
        return cls(
            lengthscales=np.tile(np.asarray(lengthscales, dtype=np.float64), (OUTPUT_DIM, 1)),
            signal_var=signal_std**2,
            noise_var=(noise_ratio * signal_std) ** 2,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GPHyperparameters):
            return NotImplemented
        return (
            np.array_equal(self.lengthscales, other.lengthscales)
            and np.array_equal(self.signal_var, other.signal_var)
            and np.array_equal(self.noise_var, other.noise_var)
        )

    __hash__ = None  # type: ignore[assignment]  # mutable-looking arrays: not hashable

    def __repr__(self) -> str:
        return (
            f"GPHyperparameters(lengthscales={self.lengthscales.tolist()}, "
            f"signal_var={self.signal_var.tolist()}, noise_var={self.noise_var.tolist()})"
        )


def sq_dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances between rows, batched: ``(..., n, D), (..., m, D) -> (..., n, m)``.

    Uses ``|a|^2 + |b|^2 - 2 a.b`` (one matmul, no ``(n, m, D)`` temporary) after
    subtracting the mean row of ``a`` from both (distances are translation invariant), and
    clips to ``[0, 2 * HALF_SQDIST_MAX]`` (see :data:`HALF_SQDIST_MAX`). Centring matters: the cancellation error is ~1e-16 |a|^2, and with raw
    speeds (|v / ell| ~ 6) it reached ~1e-14, which the 1e-6 nugget amplifies to ~1e-8.
    """
    if a.shape[-2] > 0:
        centre = a.mean(axis=-2, keepdims=True)
        a, b = a - centre, b - centre
    a2 = np.einsum("...nd,...nd->...n", a, a)
    b2 = np.einsum("...md,...md->...m", b, b)
    d2 = a2[..., :, None] + b2[..., None, :] - 2.0 * (a @ np.swapaxes(b, -1, -2))
    return np.clip(d2, 0.0, 2.0 * HALF_SQDIST_MAX)


def unit_se_ard(x1: np.ndarray, x2: np.ndarray, lengthscales: np.ndarray) -> np.ndarray:
    """Unit-variance SE-ARD kernel ``exp(-0.5 |(x1 - x2) / ell|^2)``.

    Args:
        x1: ``(n1, D)`` or ``(B, n1, D)``; x2: ``(n2, D)`` or ``(B, n2, D)``.
        lengthscales: ``(B, D)`` (one kernel per batch entry) or ``(D,)``.

    Returns:
        ``(B, n1, n2)`` (or ``(n1, n2)`` for ``(D,)`` lengthscales and 2-D inputs).
    """
    inv = 1.0 / np.asarray(lengthscales, dtype=np.float64)
    a = np.asarray(x1, dtype=np.float64) * inv[..., None, :]
    b = np.asarray(x2, dtype=np.float64) * inv[..., None, :]
    return np.exp(-0.5 * sq_dist(a, b))


def se_ard(x1: np.ndarray, x2: np.ndarray, h: GPHyperparameters) -> np.ndarray:
    """SE-ARD kernel matrices of all outputs: ``(n1, D), (n2, D) -> (4, n1, n2)``."""
    return h.signal_var[:, None, None] * unit_se_ard(x1, x2, h.lengthscales)
