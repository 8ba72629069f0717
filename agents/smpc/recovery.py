"""What an MPC agent does when a plan or the QP fails: :class:`PlanRecovery`, a mixin of
:class:`~agents.smpc.agent.SMPCAgent`.

* :meth:`~PlanRecovery._relinearized` — on a circuit, a solved plan that steers beyond the grip at
  its own speeds (its stages were linearised along a much slower one) is re-solved once along itself;
* the road check (:mod:`agents.smpc.road_check`, the base class :class:`~agents.smpc.road_check.RoadCheck`);
* :meth:`~PlanRecovery._recover` — several opponents, or hard rows, and the QP
  failed: (if ``QPTuning.tolerated_slack`` allows) the chosen rows' soft plan when it needs only a
  little slack, else follow the nearest opponent the EV can still brake behind, else the plan of
  least violation (among them dropping back behind the nearest opponent ahead), else brake;
* :meth:`~PlanRecovery._fallback` — nothing solved: the paper's shifted plan, a relaxed re-solve,
  or braking and holding the lane;
* :meth:`~PlanRecovery._retry_cap` — the step after a recovery gives the plan's QP
  ``QPTuning.retry_max_iter`` iterations (it fails again more often than not).

Every recovery and fallback is counted in ``counters`` (``qp_failures`` and ``fallback_<how>``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.smpc.circuit_stages import CircuitStages, circuit_stages
from agents.smpc.constraints import FOLLOW, ConstraintSet
from agents.smpc.fallback import (
    BRAKING_MARGIN,
    behind_front_within_reach,
    behind_within_reach,
    brake_and_hold_lane,
    braking_profile,
    braking_progress,
    follow_rows,
    relax_rows,
    rollout_ev,
)
from agents.smpc.follow_speed import APPROACH_BRAKING_SHARE, follow_speed
from agents.smpc.gap_choice import OpponentGap, follow_instead
from agents.smpc.least_violation import least_violation_plan, row_weights
from agents.smpc.prediction_model import linearize_discretize
from agents.smpc.qp import QPResult
from agents.smpc.road_check import RoadCheck

FALLBACKS = ("none", "shifted_plan", "safe", "follow", "brake", "least_violation", "tolerated")
"""What a control step applied: the plan (``none``) or how it recovered (module doc)."""
REACH_MARGIN = 10.0
"""[m] Several opponents: an opponent's rows count once the plan comes this close to its rectangle's rear."""


def reachable(ev_expected: np.ndarray, cons: ConstraintSet) -> bool:
    """Can the EV's expected plan reach the rear of this opponent's safety rectangle within the
    horizon? (Several opponents: one further up the road, out of reach, does not yet bend the
    plan towards its corner; the gap choice has already made its side consistent.)"""
    rect = cons.rectangles
    return bool(np.any(ev_expected[1:, 0] >= rect.center_x - rect.rear - REACH_MARGIN))


GRIP_TOLERANCE = 1e-3
"""[rad] A plan steering more than this beyond the grip at its own speed is re-linearised
(:meth:`PlanRecovery._relinearized`): the solver's tolerance is not a broken linearisation."""


class PlanRecovery(RoadCheck):
    """The failure handling of :class:`~agents.smpc.agent.SMPCAgent` (module doc); it uses the
    agent's state declared here and in :class:`~agents.smpc.road_check.RoadCheck`."""

    _pressing: bool
    """This step follows one opponent on a circuit with pressure (:mod:`agents.smpc.pressure`)."""
    _mattering: list[tuple[int, OpponentGap]]
    _plan_states: np.ndarray | None
    _plan_inputs: np.ndarray | None
    _plan_age: int
    _last_fallback: str
    """What the previous control step applied (:data:`FALLBACKS`)."""

    @property
    def horizon(self) -> int:
        """The prediction horizon ``N``."""
        return self.options.qp.horizon

    def _circuit_stages(self, ev: np.ndarray, plan: np.ndarray, inputs: np.ndarray | None) -> CircuitStages:
        """The circuit's stages along ``plan`` with the options' edge margin and heading bounds."""
        margin, heading = self.options.qp.edge_margin(True), self.options.qp.edge_heading
        return circuit_stages(self.road, ev, plan, inputs, self._u_prev, margin, heading)

    def _retry_cap(self) -> int | None:
        """``QPTuning.retry_max_iter`` for the plan's QP when the previous step did not apply its own plan
        (several opponents, the straight road); else ``None`` (the mode's cap)."""
        if len(self.opponent_models) > 1 and not self.road.circuit and self._last_fallback != "none":
            return self.options.qp.retry_max_iter
        return None

    def _recover(
        self,
        ev: np.ndarray,
        ev_expected: np.ndarray,
        tracked: list[tuple[np.ndarray, Any, np.ndarray]],
        sets: list[ConstraintSet],
        reach_cap: np.ndarray | None,
        rows: np.ndarray,
        failed: QPResult,
    ) -> tuple[QPResult, np.ndarray, str]:
        """Several opponents, or hard rows (on any road), and the QP failed: no pass that meets every
        row exists now.

        0. ``tolerated`` (only with ``QPTuning.tolerated_slack`` > 0): the rows as chosen, solved soft,
           if no step needs more slack than that (:meth:`_tolerated`);
        1. ``follow``: fall in behind the nearest opponent the EV can still brake behind
           (:func:`~agents.smpc.gap_choice.follow_instead`), those it is already beside kept on
           their sides, those beyond out of reach;
        2. ``least violation``: the rows as chosen, those of 1 (if there was one to follow) and
           (``QPTuning.drop_back``) those of dropping back behind the nearest opponent ahead if it
           is not the one followed (:meth:`_drop_back`), solved soft at :data:`~agents.smpc.qp.MIN_VIOLATION_PENALTY`,
           the plan of least total slack kept (:func:`~agents.smpc.least_violation.least_violation_plan`):
           made now, from the current prediction (the shifted plan of an older step knows nothing of
           what the opponents did since);
        3. ``brake``: if neither solves and there was one to follow, brake and hold the lane.

        ``(result, rows, recovery)``; the failed solve itself when nothing solves (the fallback
        chain takes over). Each recovery counts as a QP failure and as a fallback.
        """
        self._pressing, self.qp.lateral_reference = False, None  # a recovery is no time to probe
        tolerated = self._tolerated(ev, rows)
        if tolerated is not None:
            return self._recovered(tolerated, rows, "tolerated")
        candidates = [rows]
        followed = follow_instead(self._mattering)
        if followed is not None:
            behind_rows = self._behind(followed, ev, ev_expected, tracked, sets, reach_cap)
            cap = self._follow_cap(behind_rows, tracked, ev, ev_expected)
            result = self.qp.solve(ev, self._u_prev, behind_rows, stages=self._stages, speed_cap=cap)
            if result.solved:
                self._speed_cap = cap
                return self._recovered(result, behind_rows, "follow")
            candidates.append(behind_rows)
        if self.options.qp.drop_back:
            dropping = self._drop_back(ev, ev_expected, tracked, sets, reach_cap, followed)
            if dropping is not None:
                candidates.append(dropping)
        centres = [float(p.mean[0, 0]) for _, p, _ in tracked]  # the nearest opponent's rows first
        weights = row_weights(centres, float(ev[0]), self.horizon, self.options.qp.nearest_rows_weight)

        def solve(candidate: np.ndarray, solved: np.ndarray) -> tuple[QPResult, np.ndarray | None]:
            cap = self._follow_cap(candidate, tracked, ev, ev_expected)
            return self.qp.solve(
                ev, self._u_prev, solved, stages=self._stages, min_violation=True, speed_cap=cap
            ), cap

        best = least_violation_plan(candidates, solve, weights)
        if best is not None:
            self._speed_cap = best[2]
            return self._recovered(best[0], best[1], "least_violation")
        if followed is not None:
            inputs, states = brake_and_hold_lane(ev, self._u_prev, self.spec, self.horizon)
            braking = QPResult(solved=True, status="brake and hold lane", inputs=inputs, states=states)
            return self._recovered(braking, rows, "brake")
        return failed, rows, "least violation failed"

    def _tolerated(self, ev: np.ndarray, rows: np.ndarray) -> QPResult | None:
        """The plan of the rows as chosen, solved soft, if none of its steps needs more slack than
        ``QPTuning.tolerated_slack`` (0, the default: never; see there for what it trades)."""
        tolerance = self.options.qp.tolerated_slack
        if tolerance <= 0.0 or self.qp.soft_collision:
            return None  # off, or the solve that failed was that soft plan already
        soft = self.qp.solve(
            ev, self._u_prev, rows, stages=self._stages, speed_cap=self._speed_cap, soften=True
        )
        return soft if soft.solved and float(np.max(soft.slack, initial=0.0)) <= tolerance else None

    def _behind(
        self,
        index: int,
        ev: np.ndarray,
        ev_expected: np.ndarray,
        tracked: list[tuple[np.ndarray, Any, np.ndarray]],
        sets: list[ConstraintSet],
        reach_cap: np.ndarray | None,
    ) -> np.ndarray:
        """The rows with opponent ``index`` followed (case F, eased: :func:`behind_within_reach`),
        those beyond it out of reach, the others as they are."""
        x_followed = float(tracked[index][1].mean[0, 0])
        blocks = []
        for i, (model, (_, prediction, var), cons) in enumerate(
            zip(self.opponent_models, tracked, sets, strict=True)
        ):
            if i == index:
                blocks.append(model.constraints_for(ev, ev_expected, prediction, var, reach_cap, FOLLOW).rows)
            elif float(prediction.mean[0, 0]) > x_followed or not reachable(ev_expected, cons):
                blocks.append(np.zeros_like(cons.rows))  # beyond the one followed: out of reach
            else:
                blocks.append(cons.rows)
        return behind_within_reach(
            np.concatenate(blocks),
            braking_progress(ev, self._u_prev, self.spec, self.horizon),
            self._holding(ev, tracked),
        )

    def _drop_back(
        self,
        ev: np.ndarray,
        ev_expected: np.ndarray,
        tracked: list[tuple[np.ndarray, Any, np.ndarray]],
        sets: list[ConstraintSet],
        reach_cap: np.ndarray | None,
        followed: int | None,
    ) -> np.ndarray | None:
        """Rows for dropping back behind the nearest opponent ahead when the EV cannot follow it at
        once (``QPTuning.drop_back``): per step its follow row where the EV's hardest braking gets it
        behind by then (``drop_back_spread``: its spread forgiven, :func:`behind_front_within_reach`),
        its rows as chosen (be beside it) where it does not; those beyond it out of reach, the others
        as they are. ``None`` if no opponent is ahead, if it is the one followed (``followed``: the
        follow candidate falls in behind it), or if braking cannot get behind it within the horizon.

        The candidate's slack is honest: only the steps before braking can clear the car count, by how far
        the plan is then inside its rectangle (spread forgiven). Without it (0.12.6) the plan of least
        violation sat beside the middle of three blockers 2 m/s faster for 18 steps while it moved into
        the EV at the road edge (``train`` 281884104, seed 38)."""
        ahead = [
            (float(prediction.mean[0, 0]), i)
            for i, (_, prediction, _) in enumerate(tracked)
            if float(prediction.mean[0, 0]) > float(ev[0])
        ]
        if not ahead:
            return None
        x_nearest, index = min(ahead)
        if index == followed:
            return None  # the follow candidate already falls in behind it
        _, prediction, var = tracked[index]
        behind = self.opponent_models[index].constraints_for(
            ev, ev_expected, prediction, var, reach_cap, FOLLOW
        )
        follow, rect = behind.rows, behind.rectangles
        n = self.horizon
        s_brake = braking_progress(ev, self._u_prev, self.spec, n)
        is_follow = follow_rows(follow)
        bound = np.full(n, -np.inf)
        bound[is_follow] = -follow[is_follow, 2] / follow[is_follow, 1]
        if self.options.qp.drop_back_spread:
            front = rect.center_x - (rect.front - rect.spread)  # the rectangle's front, spread forgiven
            clears, eased = behind_front_within_reach(bound, front, s_brake, is_follow)
            follow[is_follow, 2] = -eased[is_follow] * follow[is_follow, 1]
        else:
            clears = is_follow & (s_brake + BRAKING_MARGIN <= bound)
        if not np.any(clears):
            return None  # braking cannot get behind it within the horizon: nothing new to try
        blocks = []
        for i, ((_, opponent_prediction, _), cons) in enumerate(zip(tracked, sets, strict=True)):
            if i == index:
                blocks.append(np.where(clears[:, None], follow, cons.rows))
            elif float(opponent_prediction.mean[0, 0]) > x_nearest or not reachable(ev_expected, cons):
                blocks.append(np.zeros_like(cons.rows))
            else:
                blocks.append(cons.rows)
        return np.concatenate(blocks)

    @staticmethod
    def _holding(ev: np.ndarray, tracked: list[tuple[np.ndarray, Any, np.ndarray]]) -> np.ndarray:
        """``(K N,)`` per opponent the EV progress that holds today's gap to it (:func:`behind_within_reach`)."""
        return np.concatenate(
            [prediction.mean[1:, 0] - (prediction.mean[0, 0] - float(ev[0])) for _, prediction, _ in tracked]
        )

    def _follow_cap(
        self,
        rows: np.ndarray,
        tracked: list[tuple[np.ndarray, Any, np.ndarray]],
        ev: np.ndarray,
        ev_expected: np.ndarray,
    ) -> np.ndarray | None:
        """:func:`follow_speed` of ``rows`` with the opponents' predicted speeds, and on a circuit the
        EV's hardest braking (on the straight road it changed two ``mpc`` traffic episodes of the
        tuning seed, one into a collision: not kept there). With several opponents the reference
        may close on each follow bound at :data:`APPROACH_BRAKING_SHARE` of the EV's braking from
        its expected progress (the car followed may be beyond one the EV passes); with one it is
        the followed car's speed (measured: closing on the bound, one-opponent circuits ran off the
        road braking into corners, ``circuit_monza`` 459389182 and 524118925 of seed 3), or with
        pressure (:mod:`agents.smpc.pressure`) closing at only ``approach_decel`` of braking."""
        if not np.any(follow_rows(rows)):  # most steps: nothing followed, no braking profile to compute
            return None
        speeds = [prediction.mean[1:, 1] for _, prediction, _ in tracked]
        braking = (
            braking_profile(ev, self._u_prev, self.spec, self.horizon) if self._stages is not None else None
        )
        approach = None
        if len(self.opponent_models) > 1:
            approach = (ev_expected[1:, 0], -APPROACH_BRAKING_SHARE * self.spec.ev_u_min[0])
        elif self._pressing and self.options.pressure.approach_decel > 0.0:
            approach = (ev_expected[1:, 0], self.options.pressure.approach_decel)
        return follow_speed(rows, speeds, braking, approach)

    def _recovered(self, result: QPResult, rows: np.ndarray, how: str) -> tuple[QPResult, np.ndarray, str]:
        self.counters["qp_failures"] += 1
        self.counters[f"fallback_{how}"] += 1
        return result, rows, how

    def _relinearized(self, ev: np.ndarray, rows: np.ndarray, result: QPResult) -> QPResult:
        """On a circuit: the solved plan, re-solved once with the stages linearised along itself
        when it steers beyond the grip at its own speeds (one more SQP step).

        The stages are linearised along the previous plan, and so is the grip's steering limit
        (its tangent at the expected speed never allows more than the grip, but where that speed is
        low the steering lock binds and the tangent is flat). When the new plan drives much faster
        than the old one (a followed car predicted to stop, then to pull away), its late stages may
        steer what the car cannot at their speed, and the QP's model of them is the slow plan's
        (measured: 0.6 rad at 22 m/s in the plan, a swerve to the road edge and off it behind a
        ``paper_blocker`` pulling out of a Budapest corner). A plan within the grip everywhere is
        kept as it is; if the re-solve fails, so is this one (counted, ``relinearize_failed``).
        """
        stages = self._stages
        if stages is None or not self.options.qp.relinearize:
            return result
        speeds, steering = result.states[:-1, 3], np.abs(result.inputs[:, 1])
        grip = self.road.grip_steering_along(speeds)
        if not np.any(steering > grip + GRIP_TOLERANCE):
            return result
        self.counters["relinearized"] += 1
        along = self._circuit_stages(ev, result.states, result.inputs)
        again = self.qp.solve(
            ev, self._u_prev, rows, stages=along, speed_cap=self._speed_cap, iteration_cap=self._retry_cap()
        )
        if not again.solved:
            self.counters["relinearize_failed"] += 1
            return result
        self._stages = along
        return again

    # --- when the QP fails ---------------------------------------------------------------------
    def _fallback(self, ev: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, str, str]:
        """``(action, fallback, recovery_status)`` after a failed solve.

        1. ``shifted_plan`` (the paper's rule): the previous optimal inputs shifted by one step,
           if any are left and, rolled out from the *current* state with the EV's own (nonlinear)
           model, they keep it on the road (a plan made at an older state can drift off it).
        2. ``safe``: the QP re-solved once with each collision row relaxed just enough that the
           brake-and-hold-lane trajectory satisfies it (so the problem is feasible whenever that
           trajectory is: as safe as braking, better where the QP can do more), accepted if it
           solves and its rollout stays on the road; ``recovery_status`` is its solver status.
        3. ``safe``: else the brake-and-hold-lane input itself.

        The failed solve is counted by the caller, each fallback here by its counter.
        """
        n = self.horizon
        self._pressing, self.qp.lateral_reference = False, None
        self._plan_age += 1
        if self._plan_inputs is not None and self._plan_age < n:
            shifted = self._plan_inputs[self._plan_age :]
            if self._stays_on_road(rollout_ev(ev, shifted, self.spec)):
                return shifted[0].copy(), "shifted_plan", ""
        safe_inputs, safe_states = brake_and_hold_lane(ev, self._u_prev, self.spec, n)
        if self._stages is None:
            model = linearize_discretize(ev, self.spec.dt, self.spec.l_f, self.spec.l_r)
            relaxed = relax_rows(rows, self._per_row(model.rollout(safe_inputs)[1:]))
        else:  # on a circuit the linear model of one point is no guide: the true trajectory
            relaxed = relax_rows(rows, self._per_row(safe_states[1:]))
        result = self.qp.solve(ev, self._u_prev, relaxed, stages=self._stages, speed_cap=self._speed_cap)
        if result.solved and self._stays_on_road(rollout_ev(ev, result.inputs, self.spec)):
            self._plan_states, self._plan_inputs, self._plan_age = result.states, result.inputs, 0
            return result.inputs[0].copy(), "safe", result.status
        # Not stored as a plan: recomputed at every failing step, the hold-lane input is feedback.
        return safe_inputs[0].copy(), "safe", result.status

    def _per_row(self, states: np.ndarray) -> np.ndarray:
        """EV states ``(N, 4)`` repeated for every opponent's block of collision rows."""
        count = len(self.opponent_models)
        return states if count == 1 else np.tile(states, (count, 1))
