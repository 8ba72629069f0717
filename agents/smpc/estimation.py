"""A Kalman filter on the measured TV state (for sensor noise).

The TV is modelled as the paper's double integrator with its unknown input as white
acceleration noise (std ``accel_std = (longitudinal, lateral)``); the measurement is the
full state ``[x, vx, y, vy]`` with noise std ``meas_std``. The filtered covariance is what
the SMPC adds to the prediction variance before tightening, so a noisy measurement widens
the safety rectangle instead of jittering it.
"""

from __future__ import annotations

import numpy as np

from gp_overtake_env.dynamics import tv_matrices


class TVKalmanFilter:
    """Linear Kalman filter for ``[x, vx, y, vy]`` with full-state measurements."""

    def __init__(self, dt: float, accel_std: tuple[float, float], meas_std: np.ndarray) -> None:
        self.a, b = tv_matrices(dt)
        self.q = b @ np.diag(np.square(accel_std)) @ b.T
        meas_std = np.broadcast_to(np.asarray(meas_std, dtype=float), (4,))
        # A zero-noise channel would make the innovation covariance singular.
        self.r = np.diag(np.maximum(meas_std, 1e-6) ** 2)
        self.mean = np.zeros(4)
        self.cov = np.eye(4)
        self.initialized = False

    def reset(self) -> None:
        self.initialized = False

    def update(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predict one period, correct with measurement ``z``; returns ``(mean, cov)``."""
        z = np.asarray(z, dtype=float)
        if not self.initialized:
            self.mean, self.cov = z.copy(), self.r.copy()
            self.initialized = True
            return self.mean.copy(), self.cov.copy()
        mean = self.a @ self.mean
        cov = self.a @ self.cov @ self.a.T + self.q
        gain = np.linalg.solve(cov + self.r, cov).T  # cov (cov + r)^-1, both symmetric
        self.mean = mean + gain @ (z - mean)
        self.cov = (np.eye(4) - gain) @ cov
        self.cov = 0.5 * (self.cov + self.cov.T)
        return self.mean.copy(), self.cov.copy()

    def steady_state_covariance(self, iterations: int = 500) -> np.ndarray:
        """The filtered covariance the filter converges to (Riccati recursion from ``r``)."""
        cov = self.r.copy()
        for _ in range(iterations):
            pred = self.a @ cov @ self.a.T + self.q
            gain = np.linalg.solve(pred + self.r, pred).T
            cov = (np.eye(4) - gain) @ pred
        return 0.5 * (cov + cov.T)

    def propagate_variance(self, horizon: int) -> np.ndarray:
        """Diagonal of ``A^k P A^k'`` for ``k = 0..horizon``: the estimate's own error carried forward."""
        out = np.empty((horizon + 1, 4))
        cov = self.cov
        for k in range(horizon + 1):
            out[k] = np.diag(cov)
            cov = self.a @ cov @ self.a.T
        return out
