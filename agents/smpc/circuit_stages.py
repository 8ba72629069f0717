"""A circuit's time-varying QP data (SPEC §9): per-stage model, bounds and references.

On the straight road the MPC agents solve the paper's time-invariant QP, linearised once at the
current state. On a circuit the curvature changes along the horizon, so :func:`circuit_stages`
linearises the Frenet model at each stage of the expected plan (the previous plan shifted) and
gives each stage its own road bounds, grip limits and references (:class:`CircuitStages`, which
:meth:`agents.smpc.qp.OvertakeQP.solve` takes; the QP's sparsity pattern is the same).
:func:`tightened_for` is the road check's re-solve on a circuit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from agents.road import AgentRoad
from agents.smpc.edge_heading import edge_heading_bounds
from agents.smpc.prediction_model import StageModel, linearize_along

NX, NU = 4, 2
GRIP_SHARE = 0.98
"""The plan's steering stays within this share of the grip's limit at the expected speed."""
SPEED_SLACK = 0.5
"""[m/s] Headroom of the speed bound over the slowest speed the car can brake down to."""
TERMINAL_HEADING = 0.06
"""[rad] The plan's last heading lies within this of the curve's steady-state heading ``-alpha``."""
ROAD_TOLERANCE = 0.005
"""[m] A rollout beyond a stage's road bound by more than this is re-solved tightened."""


@dataclass(frozen=True)
class CircuitStages:
    """Per-stage data of a time-varying solve (on a circuit), in absolute arc length.

    Stage ``k`` (0-based over ``N``): the model ``xi_{k+1} = a_d[k] xi_k + b_d[k] u_k + c_d[k]``
    (linearised along the previous plan, :func:`~agents.smpc.prediction_model.linearize_along`),
    the bounds of ``xi_{k+1}`` (``d_lo[k] <= d <= d_hi[k]``, ``0 <= v <= v_max[k]``) and of
    ``u_k`` (``|delta| <= delta_max[k]``, the grip), and the references of ``xi_{k+1}``
    (``v_ref[k]``) and ``u_k`` (``u_ref[k]``: the steering a corner needs, so that holding it
    is not penalised as effort). On the straight road no stages are given and the QP is the
    paper's time-invariant one.
    """

    a_d: np.ndarray
    b_d: np.ndarray
    c_d: np.ndarray
    d_lo: np.ndarray
    d_hi: np.ndarray
    v_max: np.ndarray
    delta_max: np.ndarray
    v_ref: np.ndarray
    u_ref: np.ndarray
    grip_slope: np.ndarray
    """``(N,)`` ``d delta_max / dv`` at ``v_bar``: the grip limit linearised in the speed (``<= 0``)."""
    v_bar: np.ndarray
    """``(N,)`` the expected speed at the start of stage ``k``, where ``delta_max[k]`` holds."""
    phi_lo: np.ndarray
    phi_hi: np.ndarray
    """``(N,)`` bounds of the heading of ``xi_{k+1}``: unbounded but at the last stage, where the
    heading must be within ``TERMINAL_HEADING`` of the one that holds the curve there (a plan that
    ends pointing off the road at the grip limit has no way back after the horizon)."""

    def check(self, n: int) -> None:
        """Raise ``ValueError`` unless every array has the shape of horizon ``n`` and is finite
        where it must be (bounds may be ``inf``)."""
        shapes = {
            "a_d": (n, NX, NX), "b_d": (n, NX, NU), "c_d": (n, NX), "d_lo": (n,), "d_hi": (n,),
            "v_max": (n,), "delta_max": (n,), "v_ref": (n,), "u_ref": (n, NU), "grip_slope": (n,),
            "v_bar": (n,), "phi_lo": (n,), "phi_hi": (n,),
        }  # fmt: skip
        values = {name: np.asarray(getattr(self, name), dtype=float) for name in shapes}
        for name, shape in shapes.items():
            if values[name].shape != shape:
                raise ValueError(f"CircuitStages.{name} must have shape {shape}, got {values[name].shape}")
        # One pass over all of them (a call per array cost ~0.3 ms a solve); the name only on failure.
        if np.isnan(np.concatenate([v.ravel() for v in values.values()])).any():
            name = next(name for name, v in values.items() if np.isnan(v).any())
            raise ValueError(f"CircuitStages.{name} holds NaN")
        if not np.isfinite(np.concatenate([values[name].ravel() for name in _FINITE])).all():
            name = next(name for name in _FINITE if not np.isfinite(values[name]).all())
            raise ValueError(f"CircuitStages.{name} must be finite")
        if np.any(self.d_lo > self.d_hi) or np.any(self.v_max < 0.0) or np.any(self.delta_max < 0.0):
            raise ValueError("CircuitStages bounds are empty (d_lo > d_hi, v_max < 0 or delta_max < 0)")

    def shifted(self, s0: float) -> CircuitStages:
        """The stages where ``s`` is measured from ``s0`` (:meth:`StageModel.shifted`)."""
        return dataclasses.replace(self, c_d=StageModel(self.a_d, self.b_d, self.c_d).shifted(s0).c_d)


_FINITE = ("a_d", "b_d", "c_d", "v_ref", "u_ref", "grip_slope", "v_bar")
"""The fields that must be finite (the others are bounds, which may be infinite)."""


def circuit_stages(
    road: AgentRoad,
    ev: np.ndarray,
    expected: np.ndarray,
    shifted_inputs: np.ndarray | None,
    u_prev: np.ndarray,
    road_margin: float,
    edge_heading: bool = False,
) -> CircuitStages:
    """The circuit's time-varying QP data along the expected plan ``expected (N+1, 4)``.

    Stage ``k`` is linearised at the expected state ``k`` and its input (``shifted_inputs``, the
    previous plan's, where there are any, else the steering that follows the centre line); the
    bounds are the road's widths at the expected ``s_{k+1}`` less ``road_margin``, the grip's
    steering limit at the expected speed (the env clips the steering at the step's speed), and
    the speed the grip allows there, relaxed to the slowest speed the car can brake down to from
    now (``u_prev`` and the rate limit): a car arriving too fast still has a feasible QP, it brakes
    as hard as it can. The speed reference is the grip profile capped by ``ev_v_ref``; the
    steering reference the one that follows the centre line (holding it is not effort).
    ``edge_heading`` (``QPTuning.edge_heading``): every stage's heading also bounded to what the
    grip can still take back before the road's edge (:mod:`agents.smpc.edge_heading`).
    """
    spec = road.spec
    n = len(expected) - 1
    s_now = np.asarray(expected[:n, 0], dtype=float)
    kappa = road.kappa_along(s_now)
    inputs = np.empty((n, NU))
    inputs[:, 0] = 0.0
    inputs[:, 1] = road.steering_along(s_now, kappa)
    u_ref = inputs.copy()
    if shifted_inputs is not None:
        inputs[: len(shifted_inputs)] = shifted_inputs[:n]
    a_d, b_d, c_d = linearize_along(
        expected[:n], inputs, spec.dt, spec.l_f, spec.l_r, kappa, road.dkappa_along(s_now)
    )
    s_next = expected[1:, 0]
    d_lo, d_hi = road.limits_along(s_next)
    d_lo, d_hi = d_lo + road_margin, d_hi - road_margin
    d_hi = np.maximum(d_hi, d_lo)  # never an empty bound (a stretch narrower than the margins)
    profile = road.speed_limit_along(s_next)
    v, a = float(ev[3]), float(u_prev[0])
    reachable = np.empty(n)
    for k in range(n):  # the slowest speeds the car can reach, braking at its rate limit
        a = max(spec.ev_u_min[0], a - spec.ev_du_max[0])
        v = max(v + a * spec.dt, 0.0)
        reachable[k] = v
    # On a curve the body holds its line at phi = -alpha (the velocity, not the body, follows the
    # tangent): tan(alpha) = l_r / (l_f + l_r) tan(delta) with the steering that follows the curve.
    hold = -np.arctan(spec.l_r / (spec.l_f + spec.l_r) * np.tan(road.steering_for(float(s_next[-1]))))
    phi_lo, phi_hi = np.full(n, -np.inf), np.full(n, np.inf)
    phi_lo[-1], phi_hi[-1] = hold - TERMINAL_HEADING, hold + TERMINAL_HEADING
    v_bar = expected[:n, 3].copy()
    steering = road.grip_steering_along(v_bar)
    grip = steering * GRIP_SHARE
    slope = road.grip_slope_along(v_bar, steering) * GRIP_SHARE
    if edge_heading:
        kappa_all = np.append(kappa, road.kappa_along(s_next[-1:]))  # at s_0..s_N
        edge_lo, edge_hi = edge_heading_bounds(road, ev, expected, u_prev, d_lo, d_hi, kappa_all, steering)
        # Never empty: the edge bounds hold the curve-holding heading, the terminal ones centre on it.
        phi_lo, phi_hi = np.maximum(phi_lo, edge_lo), np.minimum(phi_hi, edge_hi)
    return CircuitStages(
        a_d=a_d, b_d=b_d, c_d=c_d, d_lo=d_lo, d_hi=d_hi,
        v_max=np.maximum(profile, reachable + SPEED_SLACK), delta_max=grip,
        v_ref=np.minimum(profile, spec.ev_v_ref), u_ref=u_ref, grip_slope=slope, v_bar=v_bar,
        phi_lo=phi_lo, phi_hi=phi_hi,
    )  # fmt: skip


def tightened_for(stages: CircuitStages, rolled: np.ndarray) -> CircuitStages | None:
    """The stages with each side's road bound tightened by how far the rollout ``rolled (N, 4)``
    (the plan under the car's own nonlinear model) passes it; ``None`` if it stays within
    ``ROAD_TOLERANCE`` (nothing to re-solve). A bound never crosses the stage's middle."""
    d = rolled[:, 1]
    over_hi, over_lo = d - stages.d_hi, stages.d_lo - d
    if max(float(np.max(over_hi)), float(np.max(over_lo))) <= ROAD_TOLERANCE:
        return None
    mid = 0.5 * (stages.d_lo + stages.d_hi)
    d_hi = np.maximum(stages.d_hi - np.maximum(over_hi, 0.0), mid)
    d_lo = np.minimum(stages.d_lo + np.maximum(over_lo, 0.0), mid)
    return dataclasses.replace(stages, d_lo=d_lo, d_hi=d_hi)
