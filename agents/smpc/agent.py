"""The (stochastic) MPC agents: GP-SMPC of the paper and its MPC baselines, one implementation.

``gp_smpc``    GP-learned TV prediction, chance-constraint tightening (the paper).
``smpc_fixed`` Fixed, non-learned Gaussian TV model (constant velocity + white acceleration).
``mpc``        Deterministic constant-velocity TV prediction, no tightening.

Each control step (:meth:`SMPCAgent.act`):

1. estimate the sensor noise from the measurements (:class:`~agents.smpc.estimation.SensorNoiseEstimator`,
   the configured value only its prior) and the TV state (a Kalman filter while that estimate is
   above 0, see ``state_estimator``; on noise-free data the estimate is exactly 0 and there is
   no filter);
2. the predictor observes the step (the GP adds one data point) and predicts the TV over the
   horizon, its EV inputs taken from the previous plan shifted by one step. With several
   opponents the GPs sample in one pass (:func:`~agents.smpc.predictors.predict_together`, the
   same numbers as one call each), and an opponent that cannot constrain this step's plan
   (beyond ``far_gap``, or passed by a clear margin: :meth:`~agents.smpc.opponent_model.OpponentModel.may_constrain`)
   gets the warm-up model's rough prediction instead of samples;
3. the constraint generator turns the TV mean and variance into one half-plane per step
   (cases A-F, tightened by ``beta``), :mod:`agents.smpc.constraints`; with several opponents the
   pass sides are chosen together (:mod:`agents.smpc.gap_choice`), as is the one opponent's on a circuit. Follow rows (case F: stay
   behind it) ask no more than holding today's gap or the hardest braking, and while there are
   any the speed reference is the followed car's predicted speed
   (:func:`~agents.smpc.follow_speed.follow_speed`);
4. the QP (:mod:`agents.smpc.qp`) is updated about the current state and solved; a plan that
   comes near the road edge is rolled out with the EV's own nonlinear model and, if it would
   leave the road in reality, re-solved with the road bound tightened by the excess; against
   several opponents on the straight road a plan whose rollout breaks a collision row is first
   re-solved with the model linearised along that rollout (:mod:`agents.smpc.rollout_check`);
5. solved: apply ``u_0``. Not solved with several opponents or hard rows (``recover``): fall in behind the
   nearest opponent the EV can still brake behind, else the plan of least violation, else brake
   and hold the lane (:meth:`~agents.smpc.recovery.PlanRecovery._recover`). Still not solved
   (counted in ``qp_failures``): the previous optimal sequence shifted by one step (the paper's
   rule) if it keeps the EV on the road from where it is now; else the QP once more with the
   collision rows relaxed to what braking and holding the lane achieves; else that
   brake-and-hold-lane input itself (:meth:`~agents.smpc.recovery.PlanRecovery._fallback`).
   Every recovery and fallback is counted (``fallback_<how>``, :data:`~agents.smpc.recovery.FALLBACKS`).
   On the straight road the first solve after such a step gets at most
   ``retry_max_iter`` OSQP iterations (:class:`~agents.smpc.qp_settings.QPTuning`): it usually fails again.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.road import AgentRoad, agent_road
from agents.smpc.circuit_stages import CircuitStages
from agents.smpc.constraints import ConstraintGenerator
from agents.smpc.diagnostics import SMPCDiagnostics
from agents.smpc.edge_heading import stoppable_heading_bounds
from agents.smpc.escape_cap import first_accel_cap
from agents.smpc.estimation import SensorNoiseEstimator, TVKalmanFilter
from agents.smpc.fallback import behind_within_reach, braking_progress, follow_rows, rollout_ev
from agents.smpc.gap_choice import OpponentGap, choose_sides
from agents.smpc.opponent_model import OpponentModel
from agents.smpc.options import FixedSMPCOptions, GPSMPCOptions, MPCOptions, SMPCOptions
from agents.smpc.prediction_model import StageModel
from agents.smpc.predictors import (
    ConstantVelocityPredictor,
    FixedGaussianPredictor,
    GPPredictor,
    TVPredictor,
    predict_together,
)
from agents.smpc.pressure import FollowPressure
from agents.smpc.qp import OvertakeQP, QPResult, VehicleLimits
from agents.smpc.recovery import FALLBACKS, PlanRecovery, reachable
from agents.smpc.rollout_check import ROW_TOLERANCE, model_along, rollout_excess
from agents.spec import ControllerSpec
from agents.threads import ThreadScope
from gp_overtake_env.overlay import Overlay


class SMPCAgent(PlanRecovery, Agent):
    """MPC over the paper's QP with a pluggable TV predictor (subclasses pick the predictor)."""

    name: ClassVar[str] = "smpc"
    Options: ClassVar[type] = SMPCOptions
    max_opponents: ClassVar[int] = 4
    options: SMPCOptions
    diagnostics: SMPCDiagnostics | None

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        self._rng = np.random.default_rng()
        self._built_for: ControllerSpec | None = None
        self._threads = ThreadScope(self.options.threads)
        self._setup(self.spec)

    # --- construction from the controller spec (re-done only when it changes) ---------------
    def _setup(self, spec: ControllerSpec) -> None:
        opt = self.options
        self._built_for = spec
        self.road: AgentRoad = agent_road(spec)
        self.qp = OvertakeQP(
            opt.qp,
            VehicleLimits(
                dt=spec.dt, u_min=spec.ev_u_min, u_max=spec.ev_u_max, du_max=spec.ev_du_max,
                d_max=self.road.d_max - opt.qp.edge_margin(self.road.circuit),
                reference=(spec.ev_d_ref, spec.ev_phi_ref, spec.ev_v_ref),
                l_f=spec.l_f, l_r=spec.l_r, grip_rows=self.road.circuit and spec.ev_a_lat_max is not None,
            ),
            opponents=spec.opponent_count,
        )  # fmt: skip
        chosen = opt.constraints.gap_choice
        self._uses_gap_choice = (spec.opponent_count > 1 or self.road.circuit) if chosen is None else chosen
        pressing = opt.pressure.follow_pressure
        one_on_circuit = spec.opponent_count == 1 and self.road.circuit
        self._uses_pressure = one_on_circuit if pressing is None else pressing
        self._pressure = FollowPressure(opt.pressure, opt.constraints.block_margin)
        # One estimator, predictor and constraint generator per opponent (one: the paper's agent).
        self.opponent_models = [
            OpponentModel(opt, spec, self._make_predictor(spec), self.road)
            for _ in range(spec.opponent_count)
        ]

    # --- the first (or only) opponent's parts, by their old names ----------------------------
    @property
    def predictor(self) -> TVPredictor:
        return self.opponent_models[0].predictor

    @predictor.setter
    def predictor(self, predictor: TVPredictor) -> None:  # e.g. a recorder in its place
        self.opponent_models[0].predictor = predictor

    @property
    def constraints(self) -> ConstraintGenerator:
        return self.opponent_models[0].constraints

    @property
    def tv_filter(self) -> TVKalmanFilter | None:
        return self.opponent_models[0].tv_filter

    @property
    def noise_estimator(self) -> SensorNoiseEstimator | None:
        return self.opponent_models[0].noise_estimator

    @property
    def noise_std(self) -> np.ndarray:
        return self.opponent_models[0].noise_std

    def _make_predictor(self, spec: ControllerSpec) -> TVPredictor:
        return ConstantVelocityPredictor(spec.dt, self.options.qp.horizon)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        spec = self.spec
        if spec != self._built_for:  # e.g. another road or sensor model: rebuild
            self._setup(spec)
        self._rng = np.random.default_rng(seed)
        for model in self.opponent_models:
            model.reset(self._rng)
        self._u_prev = np.zeros(2)
        self._plan_states: np.ndarray | None = None
        self._plan_inputs: np.ndarray | None = None
        self._plan_age = 0
        self._stages: CircuitStages | None = None
        self._along: StageModel | None = None
        self._pressure.reset()
        self._pressing = False
        self._step = 0
        self._last_fallback = "none"
        # OSQP is set up here, once per episode, so that no control step pays for it; the
        # linearisation point is only a nominal one (the first solve updates it to the real state).
        nominal = np.array([0.0, spec.ev_d_ref, spec.ev_phi_ref, spec.ev_v_ref])
        self.qp.reset(nominal, self._u_prev)
        self.counters = {
            "qp_failures": 0,
            "fallback_shifted": 0,
            "fallback_safe": 0,
            "fallback_follow": 0,
            "fallback_brake": 0,
            "fallback_least_violation": 0,
            "fallback_tolerated": 0,
            "relinearized": 0,
            "relinearize_failed": 0,
            "stoppable_resolved": 0,
        }

    # --- the control step ------------------------------------------------------------------
    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        obs = self.checked_observation(obs)
        with self._threads:
            return self._control_step(obs)

    def _control_step(self, obs: np.ndarray) -> np.ndarray:
        t_start = time.perf_counter()
        ev = obs[:4].copy()
        n = self.horizon
        ev_expected = self._expected_ev_states(ev)
        reach_cap = self.road.lateral_reach(ev_expected, self.spec.dt) if self.road.circuit else None
        models = self.opponent_models
        estimates = [model.estimate(obs[4 + 4 * i : 8 + 4 * i], ev) for i, model in enumerate(models)]
        # With several opponents, one far ahead or well passed gets a rough prediction (no sampling)
        needed = [
            len(models) == 1 or m.may_constrain(tv, ev) for m, tv in zip(models, estimates, strict=True)
        ]
        predictions = predict_together(
            [m.predictor for m in models], estimates, self._predictor_ev_plan(ev, ev_expected), needed
        )
        tracked = [
            (tv, *model.expected(tv, prediction, n))
            for model, tv, prediction in zip(models, estimates, predictions, strict=True)
        ]
        t_pred = time.perf_counter()
        sides = self._gap_choice(ev, ev_expected, tracked)
        sets = [
            model.constraints_for(ev, ev_expected, prediction, var, reach_cap, side)
            for model, (_, prediction, var), side in zip(self.opponent_models, tracked, sides, strict=True)
        ]
        cons = sets[0]
        if len(sets) == 1:
            rows = cons.rows
        else:  # only the opponents the plan can reach constrain it: the others are for the gap choice
            reached = [reachable(ev_expected, c) for c in sets]
            rows = np.concatenate(
                [c.rows if r else np.zeros_like(c.rows) for c, r in zip(sets, reached, strict=True)]
            )
        if np.any(follow_rows(rows)):  # most steps have none: no braking profile to compute
            rows = behind_within_reach(
                rows, braking_progress(ev, self._u_prev, self.spec, n), self._holding(ev, tracked)
            )
        tv, prediction, var = tracked[0]
        u_prev, circuit = self._u_prev, self.road.circuit
        self.qp.first_accel_cap = first_accel_cap(
            ev, float(u_prev[0]), models, estimates, tracked, self.spec, self.options.constraints, circuit
        )
        stoppable = len(sets) > 1 and not circuit and self.options.qp.stoppable_heading
        self.qp.heading_bounds = (
            stoppable_heading_bounds(self.road, ev, ev_expected, u_prev, self.qp.limits.d_max)
            if stoppable
            else None
        )
        t_cons = time.perf_counter()

        self._stages = (
            self._circuit_stages(ev, ev_expected, self._shifted_inputs()) if self.road.circuit else None
        )
        self._pressing = self._uses_pressure and len(sets) == 1 and cons.case == "F"
        self.qp.lateral_reference = None
        if self._pressing and self._stages is not None:
            self.qp.lateral_reference = self._pressure.lateral_reference(
                cons, self._stages.d_lo, self._stages.d_hi, float(tv[0] - ev[0])
            )
        else:
            self._pressure.reset()
        self._speed_cap = self._follow_cap(rows, tracked, ev, ev_expected)
        retry_cap = self._retry_cap()
        result = self.qp.solve(
            ev,
            self._u_prev,
            rows,
            stages=self._stages,
            speed_cap=self._speed_cap,
            iteration_cap=retry_cap,
            probe=retry_cap is not None,
        )
        self._along = None
        if result.solved:
            result = self._relinearized(ev, rows, result)
        if result.solved and len(sets) > 1 and not self.road.circuit and self.options.qp.relinearize_rollout:
            result = self._along_rollout(ev, rows, result, retry_cap)
        recovery, road_check = "", ""
        # Hard rows anywhere, or several opponents: the recovery before the fallback chain (QPTuning.recover;
        # until 0.11.0 one opponent on the straight road went to the chain alone).
        if not result.solved and self.options.qp.recover and (len(sets) > 1 or not self.qp.soft_collision):
            result, rows, recovery = self._recover(ev, ev_expected, tracked, sets, reach_cap, rows, result)
        if result.solved:
            result, road_check = self._kept_on_road(
                ev, rows, result, min_violation=recovery == "least_violation", soften=recovery == "tolerated"
            )
        if result.solved:
            self._plan_states, self._plan_inputs, self._plan_age = result.states, result.inputs, 0
            action, fallback = result.inputs[0].copy(), (recovery if recovery in FALLBACKS else "none")
        else:
            self.counters["qp_failures"] += 1
            action, fallback, recovery = self._fallback(ev, rows)
            self.counters["fallback_shifted" if fallback == "shifted_plan" else "fallback_safe"] += 1
        t_qp = time.perf_counter()
        self._u_prev = action
        self._last_fallback = fallback
        self._step += 1

        timings: dict[str, float] = {}  # summed over the opponents (one: the predictor's own)
        for model in models:
            for key, ms in model.predictor.timings.items():
                timings[key] = timings.get(key, 0.0) + ms
        timings.update(
            constraints=(t_cons - t_pred) * 1e3,
            qp=(t_qp - t_cons) * 1e3,
            total=(time.perf_counter() - t_start) * 1e3,
        )
        gp = getattr(self.predictor, "gp", None)
        self.diagnostics = SMPCDiagnostics(
            step=self._step, action=action.copy(), counters=dict(self.counters), timings_ms=timings,
            plan_states=self._plan_states if self._plan_states is not None else ev_expected,
            plan_inputs=self._plan_inputs if self._plan_inputs is not None else np.zeros((n, 2)),
            tv_estimate=tv, tv_mean=prediction.mean, tv_var=var, tv_samples=prediction.samples, tv_rough=prediction.rough,
            opponent_means=np.stack([p.mean for _, p, _ in tracked]) if len(tracked) > 1 else None,
            opponent_vars=np.stack([v for _, _, v in tracked]) if len(tracked) > 1 else None,
            opponent_rough=tuple(p.rough for _, p, _ in tracked),
            constraint_rows=rows, case=cons.case, side=cons.side, rectangles=cons.rectangles,
            levelled=cons.levelled, beta=self.options.constraints.beta, eta=self.options.constraints.eta,
            solver_status=result.status, solved=result.solved, fallback=fallback, recovery_status=recovery,
            road_check=road_check,
            slack=result.slack if result.solved else np.full(n, np.nan),
            gp_size=0 if gp is None else int(gp.n), sensor_noise_estimate=self.noise_std.copy(),
            opponent_cases=tuple(f"{c.case}{'' if c.side is None else c.side[0]}" for c in sets),
        )  # fmt: skip
        return action

    def _along_rollout(
        self, ev: np.ndarray, rows: np.ndarray, result: QPResult, iteration_cap: int | None
    ) -> QPResult:
        """The plan, re-solved once with the model linearised along its rollout if that breaks a row
        by more than ``ROW_TOLERANCE`` where the plan meets it (:mod:`agents.smpc.rollout_check`;
        several opponents, the straight road). A failed re-solve is the step's result: it recovers."""
        if not np.any(rows):  # most steps: nothing to break
            return result
        rolled = rollout_ev(ev, result.inputs, self.spec)
        if rollout_excess(rows, result.states, rolled) <= ROW_TOLERANCE:
            return result
        self.counters["relinearized"] += 1
        along = model_along(ev, rolled, result.inputs, self.spec)
        again = self.qp.solve(
            ev, self._u_prev, rows, speed_cap=self._speed_cap, iteration_cap=iteration_cap, along=along
        )
        if not again.solved:
            self.counters["relinearize_failed"] += 1
        self._along = along if again.solved else None
        return again

    def _gap_choice(
        self, ev: np.ndarray, ev_expected: np.ndarray, tracked: list[tuple[np.ndarray, Any, np.ndarray]]
    ) -> list[str | None]:
        """Each opponent's pass side, chosen together (:mod:`agents.smpc.gap_choice`), or ``[None, ...]``
        where the option ``gap_choice`` resolves to off: each generator decides, as in the paper."""
        self._mattering: list[tuple[int, OpponentGap]] = []
        if not self._uses_gap_choice:
            return [None] * len(tracked)
        models = self.opponent_models
        found = [
            (i, model.gap(ev, p, var, ev_expected, float(self._u_prev[0])))
            for i, (model, (_, p, var)) in enumerate(zip(models, tracked, strict=True))
        ]
        mattering = sorted(((i, g) for i, g in found if g is not None), key=lambda item: item[1].x)
        self._mattering = mattering
        sides: list[str | None] = [None] * len(tracked)
        if mattering:
            speed = self.options.constraints.lateral_reach / self.spec.dt
            chosen = choose_sides([g for _, g in mattering], float(ev[0]), float(ev[1]), float(ev[3]), speed)
            for (i, _), side in zip(mattering, chosen, strict=True):
                sides[i] = side
        return sides

    def _expected_ev_states(self, ev: np.ndarray) -> np.ndarray:
        """EV states expected at steps 0..N: the previous plan shifted, extended at constant speed."""
        n, dt = self.horizon, self.spec.dt
        if self._plan_states is None:
            states = np.tile(ev, (n + 1, 1))
            states[:, 0] = ev[0] + ev[3] * dt * np.arange(n + 1)
            return states
        shift = self._plan_age + 1
        tail = self._plan_states[min(shift, n) :]
        states = np.empty((n + 1, 4))
        states[: len(tail)] = tail
        for k in range(len(tail), n + 1):
            states[k] = states[k - 1]
            states[k, 0] = states[k - 1, 0] + states[k - 1, 3] * dt
        states[0] = ev
        return states

    def _predictor_ev_plan(self, ev: np.ndarray, expected: np.ndarray) -> np.ndarray:
        """EV states ``(N, 4)`` for the TV predictor's inputs at steps 0..N-1."""
        return expected[: self.horizon]

    def _shifted_inputs(self) -> np.ndarray | None:
        """The previous plan's inputs still ahead (shifted like :meth:`_expected_ev_states`), or None."""
        if self._plan_inputs is None:
            return None
        return self._plan_inputs[min(self._plan_age + 1, self.horizon) :]

    # --- drawing -----------------------------------------------------------------------------
    def overlay(self) -> Overlay | None:
        diag = self.diagnostics
        if diag is None:
            return None
        rect = diag.rectangles
        rectangles = np.column_stack(
            [
                rect.center_x + 0.5 * (rect.front - rect.rear),
                rect.center_y,
                rect.rear + rect.front,
                2 * rect.half_width,
            ]
        )
        samples = None if diag.tv_samples is None else diag.tv_samples[:, :, [0, 2]]
        return Overlay(
            ev_plan=diag.plan_states[:, :2], tv_samples=samples, tv_mean=diag.tv_mean[:, [0, 2]],
            tv_sigma=np.sqrt(diag.tv_var[:, [0, 2]]), constraints=diag.constraint_rows,
            safety_rectangles=rectangles, label=f"case {diag.case}  {diag.solver_status}",
        )  # fmt: skip


class MPCAgent(SMPCAgent):
    """Deterministic MPC: constant-velocity TV prediction, no tightening."""

    name: ClassVar[str] = "mpc"
    Options: ClassVar[type] = MPCOptions


class FixedSMPCAgent(SMPCAgent):
    """SMPC with a fixed (non-learned) Gaussian TV model."""

    name: ClassVar[str] = "smpc_fixed"
    Options: ClassVar[type] = FixedSMPCOptions
    options: FixedSMPCOptions

    def _make_predictor(self, spec: ControllerSpec) -> TVPredictor:
        return FixedGaussianPredictor(spec.dt, self.horizon, self.options.accel_std)


class GPSMPCAgent(SMPCAgent):
    """The paper's GP-SMPC."""

    name: ClassVar[str] = "gp_smpc"
    Options: ClassVar[type] = GPSMPCOptions
    options: GPSMPCOptions
    predictor: GPPredictor

    def _make_predictor(self, spec: ControllerSpec) -> GPPredictor:
        # The GP starts from the configured hyperparameters (or its defaults); the sensor noise
        # reaches it through ``set_estimate_error`` (at reset and when the estimate moves).
        if spec.on_circuit and self.options.gp.hyperparameters is None:
            from agents.gp.shipped import CIRCUIT_PATH, shipped_hyperparameters

            return GPPredictor(spec.dt, self.horizon, self.options.gp, shipped_hyperparameters(CIRCUIT_PATH))
        return GPPredictor(spec.dt, self.horizon, self.options.gp)

    def _predictor_ev_plan(self, ev: np.ndarray, expected: np.ndarray) -> np.ndarray:
        if self.options.gp.ev_input == "constant":  # the ablation: hold the current EV state
            return np.tile(ev, (self.horizon, 1))
        return super()._predictor_ev_plan(ev, expected)
