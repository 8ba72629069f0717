"""What one control step of an MPC agent did: :class:`SMPCDiagnostics` (``agent.diagnostics``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.base import Diagnostics
from agents.smpc.constraints import SafetyRectangle


@dataclass(kw_only=True)
class SMPCDiagnostics(Diagnostics):
    """What one control step of an MPC agent did (``agent.diagnostics``).

    ``counters`` holds the episode totals ``qp_failures``, ``fallback_shifted``, ``fallback_safe``
    and, from the recovery (hard rows, or several opponents), ``fallback_follow``,
    ``fallback_least_violation``, ``fallback_brake``, ``fallback_tolerated``;
    ``timings_ms`` the phases ``gp_update``, ``sampling``, ``constraints``, ``qp``, ``total``.
    """

    plan_states: np.ndarray
    """``(N+1, 4)`` the EV plan in use (linearised-model prediction)."""
    plan_inputs: np.ndarray
    """``(N, 2)`` its inputs."""
    tv_estimate: np.ndarray
    """The TV state the step used (filtered under sensor noise)."""
    tv_mean: np.ndarray
    """``(N+1, 4)`` predicted TV mean over ``[x, vx, y, vy]`` at steps 0..N."""
    tv_var: np.ndarray
    """``(N+1, 4)`` predicted TV variance used for tightening (incl. the filter's)."""
    tv_samples: np.ndarray | None = None
    """``(M, N+1, 4)`` sampled TV trajectories (GP only)."""
    opponent_means: np.ndarray | None = None
    """Several opponents: ``(K, N+1, 4)`` every opponent's predicted mean (``tv_mean`` is the first's)."""
    opponent_vars: np.ndarray | None = None
    """Several opponents: ``(K, N+1, 4)`` every opponent's variance used for tightening."""
    opponent_rough: tuple[bool, ...] = ()
    """Per opponent, whether its prediction is a rough stand-in (``tv_rough``; only with several)."""
    tv_rough: bool = False
    """``tv_mean``/``tv_var`` are a rough stand-in, not the predictor's model: the opponent could
    not constrain the plan (far ahead or passed, several opponents); calibration leaves the step out."""
    constraint_rows: np.ndarray
    """``(K N, 3)`` collision rows ``(q_y, q_x, q_t)`` for steps 1..N, one block per opponent."""
    case: str
    """Constraint case A-F (of the first opponent; ``opponent_cases`` holds every one's)."""
    side: str | None
    """The pass side, ``left``/``right``, or None."""
    rectangles: SafetyRectangle
    levelled: np.ndarray
    beta: float
    eta: float
    """``chi2.ppf(beta, 2)``, the tightening constant."""
    solver_status: str
    solved: bool
    fallback: str
    """``none``, ``shifted_plan``, ``safe``, or (the recovery) ``follow``, ``least_violation``, ``brake``,
    ``tolerated`` (:data:`agents.smpc.recovery.FALLBACKS`)."""
    slack: np.ndarray
    """``(N,)`` the QP's collision-row slacks [m] (NaN when not solved)."""
    recovery_status: str = ""
    """After a failed solve: the status of the relaxed re-solve (``""`` if none ran)."""
    road_check: str = ""
    """``""``: the plan stays on the road; else the status of the re-solve with tightened road
    bounds (its rollout left the road), ``kept: <status>`` when that failed and the plan was kept,
    ``failed: <status>`` when it failed and the step took the fallback chain (several opponents on
    the straight road)."""
    gp_size: int = 0
    """Data points in the GP (0 for predictors without one)."""
    sensor_noise_estimate: np.ndarray = field(default_factory=lambda: np.zeros(4))
    """``(4,)`` the sensor-noise std ``[x, vx, y, vy]`` the step used (estimated, or the configured one)."""
    opponent_cases: tuple[str, ...] = ()
    """Per opponent: its constraint case and pass side's initial (``"Bl"``: case B, passing left)."""
