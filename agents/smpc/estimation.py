"""TV state estimation under sensor noise: the noise level, estimated online, and a Kalman filter.

:class:`SensorNoiseEstimator` estimates the std of the noise on the measured TV state
``[x, vx, y, vy]`` from the measurements alone (the env's configured value is at most a prior);
:class:`TVKalmanFilter` filters the measurement with that noise level.

Why the noise is identifiable: the TV is an exact double integrator with a piecewise-constant
input (:func:`gp_overtake_env.dynamics.tv_advance`: ``x' = x + dt vx + dt^2/2 u``,
``vx' = vx + dt u``), so for the *true* states the residual

    r_t = x_{t+1} - x_t - dt (vx_t + vx_{t+1}) / 2

is exactly 0, whatever the TV does (per axis: ``x, vx`` and ``y, vy``). On measurements ``z = true
+ white noise`` (std ``sp`` on the position, ``sv`` on the velocity) it is the pure noise
``a_{t+1} - a_t - dt (b_t + b_{t+1}) / 2``, an MA(1) process with

    Var(r_t)           = 2 sp^2 + dt^2 sv^2 / 2
    Cov(r_t, r_{t+1})  = -sp^2 + dt^2 sv^2 / 4          (0 at lags >= 2)

Both moments together identify ``sp^2 = (g0 - 2 g1) / 4`` and ``sv^2 = (g0 + 2 g1) / dt^2`` — but
only ``sp`` in practice: ``sv`` enters ``r`` only through its low-frequency content
(``g0 + 2 g1 = dt^2 sv^2``, 2 % of ``g0`` at ``dt = 0.2`` and equal stds), so after 100 steps that
moment estimate of ``sv^2 = 0.04`` has a standard deviation of about 0.28 and is negative in 44 %
of the runs. The velocity noise is therefore estimated from the second difference of the
measured velocity, ``w_{t+1} - 2 w_t + w_{t-1} = dt (u_t - u_{t-1}) + (b_{t+1} - 2 b_t + b_{t-1})``,
whose noise part has variance ``6 sv^2``. This one assumes a smooth TV input: a change of input
biases ``sv^2`` *upwards* (the conservative way) by ``dt^2 E[(du)^2] / 6``; on the env's
families (saturated linear feedback) that is below ``1e-4`` m^2/s^2, i.e. at most 0.01 m/s on
``sv``. With ``sv`` known the position noise follows from the variance alone,
``sp^2 = (g0 - dt^2 sv^2 / 2) / 2`` — exact for any TV input, never negative, with about
two thirds of the variance of the lag-1 estimate, and ``sv`` enters with weight ``dt^2 / 4``
(1 %), so the smoothness assumption hardly touches it.

Noise-free data give ``r = 0`` up to floating point rounding (about ``1e-12`` m at 10 km in
float64): an axis whose residuals have an RMS at or below ``noise_floor`` (1 mm by default,
irrelevant next to the constraints' 0.5 m margins) is *known* to be noise-free, and its
estimate is exactly 0 — so on noise-free data nothing downstream (filter, GP) changes. One
residual above the floor is equally decisive the other way.

The prior (the configured sensor model, or one given explicitly) enters as ``prior_weight``
pseudo-observations: ``s^2 = (w s0^2 + n s_data^2) / (w + n)``, the posterior-mean form of a
conjugate (scaled inverse-chi^2) prior; before any data the prior alone is the estimate. A prior
of 0 is the point hypothesis "noise-free", which a single residual above the floor refutes;
it says nothing about *how much* noise there is, so once refuted it carries no weight.

The estimate is per episode (:meth:`SensorNoiseEstimator.reset`): carrying it across episodes
would make an episode's result depend on the ones run before it.
"""

from __future__ import annotations

import math

import numpy as np

from gp_overtake_env.dynamics import tv_matrices

AXES = ((0, 1), (2, 3))
"""Indices ``(position, velocity)`` of the two axes in ``[x, vx, y, vy]``."""
SECOND_DIFFERENCE_VARIANCE = 6.0
"""``Var(b_{t+1} - 2 b_t + b_{t-1}) / sv^2`` for white velocity noise ``b``."""
MIN_FILTER_STD = 1e-6
"""A channel's measurement std in the filter is at least this: a zero-noise channel would make
the innovation covariance singular."""


class SensorNoiseEstimator:
    """Online estimate of the TV sensor's noise std ``[x, vx, y, vy]`` (see the module docstring).

    ``update(z)`` once per control step with the raw measurement; ``std`` is the current
    estimate, ``noisy`` whether any channel's estimate is above 0. All running sums: O(1) per step.
    """

    def __init__(
        self,
        dt: float,
        prior_std: np.ndarray,
        prior_weight: float = 10.0,
        noise_floor: float = 1e-3,
        min_residuals: int = 2,
    ) -> None:
        """``prior_std (4,)`` with weight ``prior_weight`` [pseudo-steps]; an axis is declared
        noise-free after ``min_residuals`` residuals whose RMS is at most ``noise_floor`` [m]."""
        self.dt = float(dt)
        self.prior_std = np.broadcast_to(np.asarray(prior_std, dtype=float), (4,)).copy()
        if np.any(self.prior_std < 0) or not np.all(np.isfinite(self.prior_std)):
            raise ValueError(f"prior_std must be finite and >= 0, got {self.prior_std.tolist()}")
        self.prior_weight = float(prior_weight)
        self.noise_floor = float(noise_floor)
        self.min_residuals = int(min_residuals)
        self.reset()

    def reset(self) -> None:
        """Forget all measurements (a new episode): the estimate is the prior again."""
        # Python floats throughout: this runs every control step, and for four numbers numpy's
        # per-call overhead would cost more than the arithmetic.
        self._last: list[list[float]] = []  # the last (up to) two measurements
        self._sum_r2 = [0.0, 0.0]  # per axis: sum of r_t^2
        self._n_r = 0
        self._sum_d2 = [0.0, 0.0]  # per axis: sum of (w_{t+1} - 2 w_t + w_{t-1})^2
        self._n_d = 0
        self._prior = [float(v) for v in self.prior_std]
        self.std = self.prior_std.copy()

    @property
    def noisy(self) -> bool:
        """Is any channel's estimate above 0?"""
        return bool(np.any(self.std > 0.0))

    @property
    def residuals(self) -> int:
        """How many residuals ``r_t`` (per axis) the estimate has seen."""
        return self._n_r

    def update(self, z: np.ndarray) -> np.ndarray:
        """Add the measurement ``z`` (4,) of this step; returns the new estimate ``std`` (4,)."""
        now = [float(z[0]), float(z[1]), float(z[2]), float(z[3])]
        last = self._last
        if last:
            prev = last[-1]
            for axis, (p, v) in enumerate(AXES):
                r = now[p] - prev[p] - 0.5 * self.dt * (prev[v] + now[v])
                self._sum_r2[axis] += r * r
            self._n_r += 1
            if len(last) == 2:
                for axis, (_, v) in enumerate(AXES):
                    d = now[v] - 2.0 * prev[v] + last[0][v]
                    self._sum_d2[axis] += d * d
                self._n_d += 1
        self._last = [last[-1], now] if last else [now]
        std = self._prior.copy()
        for axis, (p, v) in enumerate(AXES):
            std[p], std[v] = self._axis_estimate(axis, p, v)
        self.std = np.array(std)
        return self.std.copy()

    # --- the estimate ----------------------------------------------------------------------
    def _axis_estimate(self, axis: int, p: int, v: int) -> tuple[float, float]:
        """``(sp, sv)`` of one axis: 0 when its data are noise-free, else data and prior combined."""
        n_r = self._n_r
        rms = math.sqrt(self._sum_r2[axis] / n_r) if n_r else 0.0
        if rms <= self.noise_floor:
            if n_r >= self.min_residuals:
                return 0.0, 0.0  # exact residuals: this axis is measured without noise
            return self._prior[p], self._prior[v]  # too few data: the prior
        # The axis is noisy (a residual above the rounding floor is certain evidence).
        var_v = self._sum_d2[axis] / (SECOND_DIFFERENCE_VARIANCE * self._n_d) if self._n_d else 0.0
        g0 = self._sum_r2[axis] / n_r
        var_p = max(g0 - 0.5 * self.dt**2 * var_v, 0.0) / 2.0
        return (
            self._combine(self._prior[p], var_p, n_r),
            self._combine(self._prior[v], var_v, self._n_d),
        )

    def _combine(self, prior_std: float, data_var: float, count: int) -> float:
        """Std from the prior (``prior_weight`` pseudo-steps, none if it is 0) and ``count`` data."""
        weight = self.prior_weight if prior_std > 0.0 else 0.0
        if weight + count == 0.0:
            return 0.0  # a refuted zero prior and no data on this channel yet
        var = (weight * prior_std**2 + count * data_var) / (weight + count)
        return math.sqrt(max(var, 0.0))


def changed_materially(old_std: np.ndarray, new_std: np.ndarray, rel_tol: float = 0.2) -> bool:
    """Has the noise std changed enough to tell the predictor again?

    True when a channel switches between 0 and non-zero or moves by more than ``rel_tol`` of the
    larger of the two values. (The GP refactorises when told, O(n^3): not every step.)
    """
    for old, new in zip(old_std.tolist(), new_std.tolist(), strict=True):
        if (old > 0.0) != (new > 0.0) or abs(new - old) > rel_tol * max(old, new):
            return True
    return False


class TVKalmanFilter:
    """Linear Kalman filter for ``[x, vx, y, vy]`` with full-state measurements.

    The TV is modelled as the paper's double integrator with its unknown input as white
    acceleration noise (std ``accel_std = (longitudinal, lateral)``); the measurement is the full
    state with noise std ``meas_std`` (:meth:`set_measurement_std` follows a changing estimate).
    The filtered covariance is what the SMPC adds to the prediction variance before tightening,
    so a noisy measurement widens the safety rectangle instead of jittering it.
    """

    def __init__(self, dt: float, accel_std: tuple[float, float], meas_std: np.ndarray) -> None:
        self.a, b = tv_matrices(dt)
        self.q = b @ np.diag(np.square(accel_std)) @ b.T
        self.set_measurement_std(meas_std)
        self.mean = np.zeros(4)
        self.cov = np.eye(4)
        self.initialized = False

    def set_measurement_std(self, meas_std: np.ndarray) -> None:
        """Use measurement noise std ``meas_std`` (scalar or (4,)) from the next update on."""
        meas_std = np.broadcast_to(np.asarray(meas_std, dtype=float), (4,))
        self.meas_std = np.maximum(meas_std, MIN_FILTER_STD)
        self.r = np.diag(self.meas_std**2)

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

    def steady_state_covariance(self, iterations: int = 500, tol: float = 1e-12) -> np.ndarray:
        """The filtered covariance the filter converges to (Riccati recursion from ``r``).

        Stops early once an iteration changes no entry by more than ``tol`` (relative to the
        largest entry): it is recomputed whenever the noise estimate moves materially.
        """
        cov = self.r.copy()
        for _ in range(iterations):
            pred = self.a @ cov @ self.a.T + self.q
            gain = np.linalg.solve(pred + self.r, pred).T
            new = (np.eye(4) - gain) @ pred
            done = np.max(np.abs(new - cov)) <= tol * max(float(np.max(np.abs(new))), 1e-300)
            cov = new
            if done:
                break
        return 0.5 * (cov + cov.T)

    def propagate_variance(self, horizon: int) -> np.ndarray:
        """Diagonal of ``A^k P A^k'`` for ``k = 0..horizon``: the estimate's own error carried forward."""
        out = np.empty((horizon + 1, 4))
        cov = self.cov
        for k in range(horizon + 1):
            out[k] = np.diag(cov)
            cov = self.a @ cov @ self.a.T
        return out
