"""What an MPC agent keeps of one opponent: its sensor-noise estimate, state filter, predictor and
constraint generator (with its own pass-side memory).

The agent holds one :class:`OpponentModel` per opponent (``config["opponents"]``); with one opponent
this is the agent of the paper, exactly. Each control step :meth:`OpponentModel.estimate` turns the
opponent's measurement into its state estimate, the agent predicts every opponent at once
(:func:`~agents.smpc.predictors.predict_together`), :meth:`OpponentModel.expected` adds what the
predictor does not know, and :meth:`OpponentModel.constraints_for` turns it into collision rows.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from agents.road import AgentRoad
from agents.smpc.constraints import (
    ConstraintGenerator,
    ConstraintGeometry,
    ConstraintSet,
    SafetyRectangle,
    arc_stretch,
    safety_rectangle,
)
from agents.smpc.escape import ASSUMED_STEPS, BRAKING_DROP, assumed_braking_speeds, time_behind
from agents.smpc.estimation import SensorNoiseEstimator, TVKalmanFilter, changed_materially
from agents.smpc.gap_choice import OpponentGap, lateral_trend
from agents.smpc.options import SMPCOptions
from agents.smpc.passed_lane import passed_lane_rows
from agents.smpc.predictors import TVPrediction, TVPredictor, shift_longitudinally
from agents.spec import ControllerSpec

TREND_STEPS = 2
"""Steps over which the opponent's lateral acceleration is measured (its estimated lateral speeds)."""
PAST_HORIZONS = 3
"""The gap choice looks at most this many horizons ahead for the time the EV needs to get past."""
PASSED_MARGIN = 5.0
"""[m] beyond the safety rectangle's front (at its uncertainty's least) an opponent counts as passed."""


class OpponentModel:
    """One opponent's estimator, predictor and constraint generator (see the module doc)."""

    def __init__(
        self, options: SMPCOptions, spec: ControllerSpec, predictor: TVPredictor, road: AgentRoad
    ) -> None:
        self.options, self.spec, self.road = options, spec, road
        self.constraints = ConstraintGenerator(
            options.constraints,
            ConstraintGeometry(
                veh_length=spec.veh_length, veh_width=spec.veh_width, d_max=spec.d_max,
                brake_decel=-spec.ev_u_min[0],
            ),
        )  # fmt: skip
        self.noise_estimator = self._make_noise_estimator(spec)
        self.initial_noise_std = self._prior_noise_std(spec)
        self.noise_std = self.initial_noise_std.copy()
        self.told_noise_std = self.noise_std.copy()  # what the predictor was last told
        self.tv_filter: TVKalmanFilter | None = None
        self._sync_filter(self.noise_std)
        self.predictor = predictor
        chosen = options.constraints.lateral_trend
        self.uses_lateral_trend = road.circuit if chosen is None else chosen
        self._lateral_speeds: deque[float] = deque(maxlen=TREND_STEPS + 1)
        self._speeds: deque[float] = deque(maxlen=TREND_STEPS + 1)

    # --- sensor noise and the filter ---------------------------------------------------------
    def _prior_noise_std(self, spec: ControllerSpec) -> np.ndarray:
        """The noise std before any measurement: the explicit prior, else the spec's sensor model."""
        opt = self.options.estimator
        if opt.sensor_noise == "estimate" and opt.sensor_noise_prior is not None:
            return np.broadcast_to(np.asarray(opt.sensor_noise_prior, dtype=float), (4,)).copy()
        return spec.tv_noise_std

    def _make_noise_estimator(self, spec: ControllerSpec) -> SensorNoiseEstimator | None:
        opt = self.options.estimator
        if opt.sensor_noise == "config":
            return None
        return SensorNoiseEstimator(
            spec.dt,
            self._prior_noise_std(spec),
            prior_weight=opt.noise_prior_weight,
            noise_floor=opt.noise_floor,
        )

    def _sync_filter(self, noise_std: np.ndarray) -> None:
        """Filter (or not) according to ``state_estimator`` and the noise std; R follows it.

        With ``auto`` the filter exists only while some channel's noise is above 0: it switches on
        (starting from the next measurement) when noise is detected, also if the prior said
        noise-free, and off when the data show the measurement is exact.
        """
        opt = self.options.estimator
        wanted = opt.state_estimator == "kalman" or (
            opt.state_estimator == "auto" and bool(np.any(noise_std > 0))
        )
        if not wanted:
            self.tv_filter = None
        elif self.tv_filter is None:
            self.tv_filter = TVKalmanFilter(self.spec.dt, opt.filter_accel_std, noise_std)
        else:
            self.tv_filter.set_measurement_std(noise_std)

    def estimate_error_var(self) -> np.ndarray:
        """Variance ``(4,)`` of the error of the TV estimates the predictor learns from.

        Filtered: the filter's steady-state covariance at the current noise estimate; raw
        measurements: the noise variance itself (0 when noise-free).
        """
        if self.tv_filter is not None:
            return np.diag(self.tv_filter.steady_state_covariance()).copy()
        return np.square(self.noise_std)

    def _observe_noise(self, z: np.ndarray) -> None:
        """Update the noise estimate with measurement ``z``; the filter follows it every step, the
        predictor only on a material change (the GP refactorises when told)."""
        if self.noise_estimator is None:
            return
        self.noise_std = self.noise_estimator.update(z)
        self._sync_filter(self.noise_std)
        if changed_materially(self.told_noise_std, self.noise_std):
            self.told_noise_std = self.noise_std.copy()
            self.predictor.set_estimate_error(self.estimate_error_var())

    # --- the episode ---------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        self.predictor.reset(rng)
        self.constraints.reset()
        if self.noise_estimator is not None:
            self.noise_estimator.reset()
        self.noise_std = self.initial_noise_std.copy()
        self._sync_filter(self.noise_std)
        if self.tv_filter is not None:
            self.tv_filter.reset()
        self.told_noise_std = self.noise_std.copy()
        self.predictor.set_estimate_error(self.estimate_error_var())
        self._lateral_speeds.clear()
        self._speeds.clear()

    def estimate(self, measurement: np.ndarray, ev: np.ndarray) -> np.ndarray:
        """The opponent's state estimate from its measured ``[x, vx, y, vy]``; the predictor observes
        the step (a GP adds a data point)."""
        self._observe_noise(measurement)
        if self.tv_filter is not None:
            tv, _ = self.tv_filter.update(measurement)
        else:
            tv = measurement.copy()
        self.predictor.observe(ev, tv)
        self._lateral_speeds.append(float(tv[3]))
        self._speeds.append(float(tv[1]))
        return tv

    def longitudinal_acceleration(self) -> float:
        """The opponent's acceleration over the last :data:`TREND_STEPS` estimates [m/s²]."""
        speeds = self._speeds
        if len(speeds) < 2:
            return 0.0
        return (speeds[-1] - speeds[0]) / ((len(speeds) - 1) * self.spec.dt)

    def braking_speeds(self, tv: np.ndarray, prediction: TVPrediction) -> np.ndarray | None:
        """``escape_braking``: the speeds the way back behind this opponent assumes
        (:func:`~agents.smpc.escape.assumed_braking_speeds`, from its estimate ``tv`` and the
        constraints' ``prediction``), or ``None`` if they do not lose :data:`~agents.smpc.escape.BRAKING_DROP`
        over the horizon (no bound needed: ``keep_escape``'s cost is for cars that brake)."""
        law = self.road.opponent_braking_speeds(tv, ASSUMED_STEPS, self.spec.dt)
        speeds = assumed_braking_speeds(
            prediction.mean[:, 1], law, float(tv[1]), -self.longitudinal_acceleration(), self.spec.dt
        )
        n = prediction.mean.shape[0] - 1
        return speeds if float(speeds[0] - speeds[n]) > BRAKING_DROP else None

    def lateral_acceleration(self) -> float:
        """The opponent's lateral acceleration over the last :data:`TREND_STEPS` estimates [m/s²]."""
        speeds = self._lateral_speeds
        if len(speeds) < 2:
            return 0.0
        return (speeds[-1] - speeds[0]) / ((len(speeds) - 1) * self.spec.dt)

    def expected(
        self, tv: np.ndarray, prediction: TVPrediction, horizon: int
    ) -> tuple[TVPrediction, np.ndarray]:
        """``(prediction, variance)`` the constraints use, from the estimate ``tv`` and the predictor's
        prediction: on a circuit the TV is expected to brake for
        the corners ahead (no predictor knows the track); the variance adds the filter's propagated
        estimate error."""
        if self.road.circuit:
            dx, dvx = self.road.brake_for_corners(tv, horizon, self.spec.dt, prediction.mean[:, 1])
            prediction = shift_longitudinally(prediction, dx, dvx)
        var = prediction.var
        if self.tv_filter is not None:
            var = var + self.tv_filter.propagate_variance(horizon)
        return prediction, var

    def gp_points(self) -> int:
        """How many points this opponent's GP holds; -1 for a predictor without one."""
        gp = getattr(self.predictor, "gp", None)
        return -1 if gp is None else int(gp.n)

    def may_constrain(self, tv: np.ndarray, ev: np.ndarray) -> bool:
        """Can this opponent constrain this step's plan? No if it is beyond ``far_gap`` (case A) or
        passed by more than a car length plus ``PASSED_MARGIN`` with the EV at least as fast: then
        its collision rows are all zero and the gap choice leaves it out whatever the prediction,
        which may be a rough one (:func:`~agents.smpc.predictors.predict_together`)."""
        gen = self.constraints
        gap = float(tv[0]) - float(ev[0])
        if gap > gen.tuning.far_gap:
            return False
        ahead = -gap - gen.geometry.veh_length - gen.tuning.front_margin
        return not (ahead > PASSED_MARGIN and float(ev[3]) >= float(tv[1]))

    def constraints_for(
        self,
        ev: np.ndarray,
        ev_expected: np.ndarray,
        prediction: TVPrediction,
        var: np.ndarray,
        reach_cap: np.ndarray | None,
        side: str | None = None,
    ) -> ConstraintSet:
        """Collision rows ``(N, 3)`` against this opponent's prediction (cases A-F), on ``side`` if given."""
        road_at_tv = self.road.limits_along(prediction.mean[1:, 0]) if self.road.circuit else None
        cons = self.constraints.generate(
            ev,
            ev_expected[1:, 0],
            prediction.mean,
            var,
            road_at_tv,
            reach_cap,
            side,
            self._heading(ev_expected),
            self._stretch(ev_expected, prediction.mean) if self._stretches_rectangle else None,
        )
        if cons.case == "A" and self.options.constraints.passed_lane:  # past it: keep out of its lane
            rows = passed_lane_rows(
                ev_expected, prediction.mean, self.spec, self.options.constraints.eps_safe
            )
            if rows is not None:
                cons.rows = rows
        return cons

    @property
    def _stretches_rectangle(self) -> bool:
        return self.constraints.tuning.arc_stretch == "rectangle"

    def _stretch(self, ev_expected: np.ndarray, mean: np.ndarray) -> np.ndarray | None:
        """On a circuit (option ``arc_stretch``), a metre of car in arc length along the EV's expected
        ``(s, d)`` and the opponent's predicted ``(x, y)`` at steps ``1..N``."""
        if not self.road.circuit or self.constraints.tuning.arc_stretch == "off":
            return None
        s, d = ev_expected[1:, 0], ev_expected[1:, 1]
        return arc_stretch(self.road.kappa, s, d, mean[1:, 0], mean[1:, 2])

    def _heading(self, ev_expected: np.ndarray) -> np.ndarray | None:
        """The EV's expected headings at steps ``1..N`` on a circuit (the rectangles' yaw widening)."""
        if not self.road.circuit:
            return None
        return ev_expected[1:, 2]

    def gap(
        self,
        ev: np.ndarray,
        prediction: TVPrediction,
        var: np.ndarray,
        ev_expected: np.ndarray,
        a_prev: float,
    ) -> OpponentGap | None:
        """What the gap choice needs of this opponent, or ``None`` if it does not matter now (far
        ahead or passed: case A). With the lateral trend (option ``lateral_trend``) the pass-side
        targets are the wider of the prediction and the trend, and they and the room are taken
        over the time until the EV is past it (:meth:`_until_past`). ``a_prev``: the EV's last
        applied acceleration (where its braking starts, :func:`~agents.smpc.escape.time_behind`)."""
        gen = self.constraints
        mean = prediction.mean
        stretch = self._stretch(ev_expected, mean) if self._stretches_rectangle else None
        rect = safety_rectangle(
            float(ev[3]), mean[1:], var[1:], gen.tuning, gen.geometry, self._heading(ev_expected), stretch
        )
        x0, s0 = float(mean[0, 0]), float(ev[0])
        if x0 - s0 > gen.tuning.far_gap or s0 >= x0 + float(rect.front[0]):
            return None
        closing = max(float(ev[3]) - float(mean[0, 1]), 0.0)
        x_path, y_path, half_width = mean[1:, 0], rect.center_y, rect.half_width
        trend_path = None
        if self.uses_lateral_trend:
            x_path, y_path, half_width, trend_path = self._until_past(
                mean, rect, x0 + float(rect.front[0]) - s0, closing, ev
            )
        lo, hi = self.road.limits_along(x_path)  # the straight road's: ±d_max
        if trend_path is not None:  # the wider of the two predictions (the option's doc)
            trend = lateral_trend(
                float(mean[0, 2]), float(mean[0, 3]), self.lateral_acceleration(), trend_path, (lo, hi)
            )
            y_left, y_right = np.maximum(y_path, trend), np.minimum(y_path, trend)
        else:
            y_left = y_right = y_path
        margin = gen.tuning.block_margin  # a side this close to the road limit counts as blocked
        room = (float(np.max(lo)) + margin, float(np.min(hi)) - margin)
        can_follow = gen.can_follow(x0 - s0, float(rect.front[0]), closing)
        t_behind = math.inf  # only asked where can_follow fails (gap_choice.follow_instead): skip the loop
        if not can_follow and (gen.tuning.follow_way_back or gen.tuning.alongside_by_braking):
            t_behind = time_behind(
                # the body's length in arc length, at the most it takes over the horizon
                x0 - s0 - self._extra_length(ev_expected, mean, stretch),
                float(ev[3]),
                a_prev,
                mean[:, 1],
                self.spec,
                inside_margin=gen.tuning.way_back_inside_margin,
            )
        way_back = gen.tuning.follow_way_back and not can_follow and math.isinf(t_behind)
        return OpponentGap(
            x=x0, vx=float(mean[0, 1]), left_target=float(np.max(y_left + half_width)),
            right_target=float(np.min(y_right - half_width)),
            rear=gen.geometry.veh_length, front=float(rect.front[0]), room=room, held=gen.side, locked=gen.locked,
            can_follow=can_follow, way_back=way_back,
            time_behind=t_behind if gen.tuning.alongside_by_braking else math.inf,
        )  # fmt: skip

    def _extra_length(self, ev_expected: np.ndarray, mean: np.ndarray, stretch: np.ndarray | None) -> float:
        """[m] How much longer than ``l_veh`` the body is in arc length, at most over the horizon
        (0 with ``arc_stretch`` off or on the straight road); ``stretch``: if already computed."""
        stretch = self._stretch(ev_expected, mean) if stretch is None else stretch
        return 0.0 if stretch is None else self.spec.veh_length * (float(np.max(stretch)) - 1.0)

    def _until_past(
        self,
        mean: np.ndarray,
        rect: SafetyRectangle,
        to_pass: float,
        closing: float,
        ev: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The opponent's predicted ``x``, ``y``, rectangle half widths and times ``(n,)`` until the EV
        is expected past it (``to_pass`` [m]; at least the horizon, at most :data:`PAST_HORIZONS` of
        it): beyond the horizon its last predicted speeds are held. On the straight road the pass
        takes ``to_pass`` at today's ``closing`` [m/s]; on a circuit (given the EV's state ``ev``)
        until the gain of both cars on their grip-limited profiles
        (:meth:`~agents.road.AgentRoad.progress_on_profiles`) reaches ``to_pass``: into a slow
        corner the closing speed vanishes, and a side judged open for today's closing speed was
        closed by the blocker taking the inside line before the EV was past (measured:
        ``circuit_norisring`` 4143422355, a collision at the hairpin)."""
        n, dt = len(mean) - 1, self.spec.dt
        most = PAST_HORIZONS * n
        if ev is not None and self.road.circuit:
            gain = self.road.progress_on_profiles(
                (float(ev[0]), float(ev[3])), (float(mean[0, 0]), float(mean[0, 1])), most, dt
            )
            reached = np.flatnonzero(gain >= to_pass)
            steps = max(n, int(reached[0]) + 1 if len(reached) else most)
        else:
            steps = min(max(n, math.ceil(to_pass / max(closing, 0.5) / dt)), most)
        t = dt * np.arange(1, steps + 1)
        beyond = t[n:] - t[n - 1]
        x = np.concatenate([mean[1:, 0], mean[n, 0] + mean[n, 1] * beyond])
        y = np.concatenate([rect.center_y, mean[n, 2] + mean[n, 3] * beyond])
        half_width = np.concatenate([rect.half_width, np.full(len(beyond), rect.half_width[-1])])
        return x, y, half_width, t
