"""Does a solved plan keep the EV on the road? :class:`RoadCheck`, a mixin of
:class:`~agents.smpc.agent.SMPCAgent` (through :class:`~agents.smpc.recovery.PlanRecovery`).

* :meth:`~RoadCheck._kept_on_road` — a plan that the EV's own nonlinear model says leaves the road
  is re-solved with the road bound tightened by the excess (if that fails against several opponents
  on the straight road, the step takes the fallback chain); there, against several opponents, also a
  plan whose rollout reaches a heading it cannot take back before the edge
  (:func:`~agents.smpc.edge_heading.stoppable_heading_bounds`, ``QPTuning.stoppable_heading``);
* :meth:`~RoadCheck._stays_on_road` — the fallbacks' test of a rollout.
"""

from __future__ import annotations

import numpy as np

from agents.road import AgentRoad
from agents.smpc.circuit_stages import CircuitStages, tightened_for
from agents.smpc.edge_heading import stoppable_heading_bounds, stopping_at_once
from agents.smpc.fallback import ROAD_CHECK_BAND, ROAD_TOLERANCE, rollout_ev
from agents.smpc.opponent_model import OpponentModel
from agents.smpc.options import SMPCOptions
from agents.smpc.prediction_model import StageModel
from agents.smpc.qp import OvertakeQP, QPResult
from agents.spec import ControllerSpec

HEADING_TOLERANCE = 0.01
"""[rad] A rollout beyond its stoppable heading by more than this is re-solved with that bound."""


class RoadCheck:
    """The road check of :class:`~agents.smpc.agent.SMPCAgent` (module doc); it uses the agent's
    state declared here."""

    options: SMPCOptions
    spec: ControllerSpec
    road: AgentRoad
    qp: OvertakeQP
    opponent_models: list[OpponentModel]
    counters: dict[str, int]
    _u_prev: np.ndarray
    _stages: CircuitStages | None
    _speed_cap: np.ndarray | None
    _along: StageModel | None
    """This step's plan was re-solved along its rollout with this model (:mod:`agents.smpc.rollout_check`)."""

    def _kept_on_road(
        self,
        ev: np.ndarray,
        rows: np.ndarray,
        result: QPResult,
        min_violation: bool = False,
        soften: bool = False,
    ) -> tuple[QPResult, str]:
        """The solved plan, re-solved once if the EV's own model says it leaves the road.

        The QP plans with the model linearised at the current state; a plan that swerves at the
        road bound (heading and speed changing together) can leave the road by centimetres in
        reality, and the next steps then start from a state with no way back. Plans that come
        within ``ROAD_CHECK_BAND`` of the bound are rolled out with the nonlinear model; where the
        rollout passes the bound, the bound is tightened by that excess and the QP re-solved.
        If the re-solve fails the plan is kept (its first input is still the best there is) and
        the status says so (``kept: …``) — except on the straight road against several opponents,
        where the failed result is returned (``failed: …``) and the caller takes the fallback chain:
        there such a plan was a slalom between two opponents at the limit of the paper's steering,
        and keeping it drove off the road (``mixed_traffic`` 3481963884 of seed 20; over traffic
        seeds 0, 2, 18, 19, 20 it also turned an `smpc_fixed` collision into an overtake and changed no
        other outcome). No plan far from the edge pays for any of it. A least-violation plan
        (``min_violation``) is re-solved as one: with hard rows the problem it relaxed is still
        infeasible (measured: the re-solve failed at every step and the kept plans left the road,
        ``circuit_shanghai`` 3975520962); a tolerated one (``soften``) as a soft one.

        Where the step's headings are bounded (``qp.heading_bounds``: several opponents, the straight
        road) those bounds stand at the *expected* plan's offsets; a plan that swerves far from it
        can still end up at a heading its rollout cannot take back before the edge. Then the
        re-solve also bounds the headings at the rollout's own offsets (``stoppable_resolved``).
        """
        if self._stages is not None:
            rolled = rollout_ev(ev, result.inputs, self.spec)
            tightened_stages = tightened_for(self._stages, rolled)
            if tightened_stages is None:
                return result, ""
            tightened = self.qp.solve(
                ev,
                self._u_prev,
                rows,
                stages=tightened_stages,
                speed_cap=self._speed_cap,
                min_violation=min_violation,
                soften=soften,
            )
            return (
                (tightened, tightened.status) if tightened.solved else (result, f"kept: {tightened.status}")
            )
        limit = self.spec.d_max - self.options.qp.edge_margin(self.road.circuit)  # the QP's own bound
        # the rollout: always where the headings are bounded, else only for a plan near the edge
        rollout: np.ndarray | None = None
        if self.qp.heading_bounds is not None:
            rollout = rollout_ev(ev, result.inputs, self.spec)
        headings = None if rollout is None else self._stoppable_headings(ev, rollout, limit)
        if headings is None and float(np.max(np.abs(result.states[1:, 1]))) < limit - ROAD_CHECK_BAND:
            return result, ""
        if rollout is None:
            rollout = rollout_ev(ev, result.inputs, self.spec)
        excess = np.abs(rollout[:, 1]) - limit
        leaves = float(np.max(excess)) > ROAD_TOLERANCE
        if headings is None and not leaves:
            return result, ""
        bounds = np.maximum(limit - np.maximum(excess, 0.0), 0.0) if leaves else None
        if headings is not None:
            self.qp.heading_bounds = headings  # for the rest of this step's solves too
            self.counters["stoppable_resolved"] += 1
        tightened = self.qp.solve(
            ev, self._u_prev, rows, road_bounds=bounds, speed_cap=self._speed_cap,
            min_violation=min_violation, soften=soften, along=self._along,
        )  # fmt: skip
        if tightened.solved:
            return tightened, tightened.status
        if len(self.opponent_models) > 1:  # the fallback chain, not a plan known to leave the road
            return tightened, f"failed: {tightened.status}"
        return result, f"kept: {tightened.status}"

    def _stoppable_headings(
        self, ev: np.ndarray, rolled: np.ndarray, limit: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The step's heading bounds (set) tightened to the plan's rollout ``rolled (N, 4)``, if that
        breaks its own (:func:`~agents.smpc.edge_heading.stoppable_heading_bounds` at the rollout's
        offsets) by more than ``HEADING_TOLERANCE``; ``None`` if it does not."""
        assert self.qp.heading_bounds is not None
        phi = rolled[:, 2]
        if float(np.max(np.abs(phi))) <= stopping_at_once(self.spec) + HEADING_TOLERANCE:
            return None  # (exact: every bound lies beyond these headings; the common case)
        lo, hi = stoppable_heading_bounds(self.road, ev, np.vstack([ev, rolled]), self._u_prev, limit)
        if float(np.max(np.maximum(phi - hi, lo - phi))) <= HEADING_TOLERANCE:
            return None
        step_lo, step_hi = self.qp.heading_bounds
        return np.maximum(step_lo, lo), np.minimum(step_hi, hi)

    def _stays_on_road(self, states: np.ndarray) -> bool:
        """Do the EV states ``(k, 4)`` keep its centre within the road (the env's off-road limit)?"""
        if not self.road.circuit:
            return bool(np.all(np.abs(states[:, 1]) <= self.spec.d_max))
        return bool(np.all(self.road.excess(states) <= 0.0))
