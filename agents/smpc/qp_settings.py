"""The settings of the MPC QP (:mod:`agents.smpc.qp`): its tuning, the paper's cost weights and the
EV's model limits, each a frozen dataclass (the agent options' ``qp`` group is :class:`QPTuning`),
and what one solve returns (:class:`QPResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.validation import check_bool, check_int, check_real

NX, NU = 4, 2
MAX_HORIZON = 200
"""Longest horizon accepted (40 s at 0.2 s; the QP grows with it)."""


@dataclass(frozen=True)
class QPTuning:
    """The tunable part of the QP (agent options)."""

    horizon: int = 10
    """Prediction horizon ``N``."""
    soft_collision: bool | None = None
    """Collision rows with an exact-penalty slack (True); False or None (default): the paper's
    hard rows, with the recovery of :mod:`agents.smpc.recovery` for a step that has no solution.
    Hard everywhere since 0.13.0; until then None meant soft against one opponent on the straight
    road. Measured for the switch (one opponent, the straight road, seven families x 100 episodes;
    hard rows with the exact rescue below): planned violations of GP-SMPC soft / hard 86 / 3 of 700
    on benchmark seed 0 and 89 / 4 on the held-out seed 8, 0 collisions and every episode overtaken
    in both modes; time to overtake 6.8 / 7.2 s (median, seed 8, before the rescue); seed 8,
    ``smpc_fixed`` 81 / 3 and ``mpc`` 186 / 18.
    Against several opponents hard since 0.6.0 (three traffic families, 60 episodes: with soft
    rows GP-SMPC planned violations in 54 and collided in 28, with hard rows and the recovery in
    25 and 2; README, traffic), on a circuit since 0.9.0 (three benchmark seeds x 180 episodes: 10
    collisions and 0 off-road against soft rows' 15 and 1)."""
    recover: bool = True
    """A QP without solution under hard rows (or against several opponents) is first recovered
    (:meth:`~agents.smpc.recovery.PlanRecovery._recover`: fall in behind an opponent, else the plan
    of least violation, counted as a planned violation), and only what that cannot solve goes to
    the fallback chain; False: the fallback chain alone, the paper's rule (the shifted previous
    plan, a relaxed re-solve, brake and hold the lane). Measured (0.11.1, one opponent on the
    straight road, six families x 100 episodes, hard rows; README, safety): collisions with the
    chain alone / with the recovery first, GP-SMPC 10 / 0 of 600, ``smpc_fixed`` 12 / 0, ``mpc`` 12 / 3."""
    nearest_rows_weight: float = 0.25
    """In the recovery's plan of least violation against several opponents, the rows of every
    opponent but the nearest count this much (:mod:`agents.smpc.least_violation`; 1: all alike, the
    slack shared per step pricing the largest violation whoever it is against, until 0.18.0). 0.19.0,
    GP-SMPC ``circuit_train``: collisions 2 -> 0 on the never-run seeds 86-105 (800 episodes), 3 -> 1
    on seeds 57-77, time limits and planned violations the same (README, traffic "Status")."""
    drop_back: bool = True
    """When no opponent can be followed at once, the plan of least violation is also sought with the
    nearest opponent ahead dropped back behind: its follow rows from the step the EV's hardest
    braking gets it behind, its chosen rows before (:meth:`~agents.smpc.recovery.PlanRecovery._drop_back`;
    False: 0.12.6)."""
    drop_back_spread: bool = True
    """Dropping back counts a step as reachable where the hardest braking gets the EV behind the car's
    safety rectangle without its longitudinal spread (a car length plus ``front_margin`` behind its
    predicted centre); its rows there ask for that braking where the spread puts the rectangle's front
    out of reach (:func:`~agents.smpc.fallback.behind_front_within_reach`). False: behind the whole
    rectangle only (0.16.0). Measured on GP-SMPC ``circuit_train`` (0.16.0 → 0.17.0; overtaken /
    collisions / time limits): tuning seeds 57–64, 69 (360) 338 / 9 / 12 → 343 / 2 / 14, held-out seeds
    70–75 (240) 230 / 4 / 6 → 233 / 3 / 4; one-opponent circuit seeds 70–73 (720) 720 / 0 / 0 both
    (README, traffic)."""
    tolerated_slack: float = 0.0
    """[m] With hard rows, a QP without solution is first solved again with soft rows (the exact
    penalty ``slack_linear``); if no step of that plan needs more slack than this, it is kept
    (fallback ``tolerated``: a counted QP failure, and a planned violation above 0.05 m) before the
    recovery's follow / least-violation plans. 0 (default): never — the hard rows as they are.
    Measured with 0.1 m (0.13.0, one opponent on the straight road): against the unseen
    ``brake_blocker`` (60 episodes) GP-SMPC 1 collision → 0 (the recovery had dropped back behind the
    braking blocker where the soft plan passed with 7 cm of slack), ``mpc`` 1 → 0; the difficulty
    dial's Δv = 10 m/s cells (80 episodes) GP-SMPC 1 → 0, ``mpc`` 1 → 1; benchmark seeds 0 and 8
    (seven families, 1400 episodes per agent) the same outcomes but one ``mpc`` off-road exit fewer,
    with GP-SMPC's planned violations 3 → 23 and 4 → 24 (of them above 0.1 m: 2 → 1 and 3 → 1). A
    trade of many small planned violations for a few collisions: not the default."""
    slack_linear: float = 100.0
    """Linear slack penalty ``rho_1`` per metre and step (the largest multiplier of a feasible
    hard problem seen on the benchmark was ~2, so the penalty is exact)."""
    slack_quadratic: float = 100.0
    """Quadratic slack penalty ``rho_2``."""
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 10000
    several_hard_max_iter: int = 2500
    """OSQP's iteration cap (at most ``max_iter``) for hard rows against several opponents on the
    straight road: such a solve that converges takes at most ~700 iterations (measured, 504 solves
    of ``train``), while an infeasible one OSQP does not certify ran to ``max_iter`` (75 ms). Not on
    circuits, where converging solves need up to 8800."""
    retry_max_iter: int = 600
    """OSQP's iteration cap for the first solve after a step that recovered (several opponents,
    hard rows, the straight road; :meth:`~agents.smpc.recovery.PlanRecovery._retry_cap`): most such
    solves fail again (measured on 40 ``train`` and ``mixed_traffic`` episodes: 1188 of them, 280
    solved) and ran to ``several_hard_max_iter`` (20 ms each), while those that solve take 100
    iterations at the median, 350 at p90. One that would need more is tried again on the next
    step, after one more step of recovery. Not on circuits: there a solve after a recovery needs
    600 iterations at the median, up to 9800. Where ``exact_rescue`` applies its ``rescue_after``
    comes first."""
    exact_rescue: bool | None = None
    """Hand a solve OSQP leaves unfinished after ``rescue_after`` iterations (its cap reached, or
    "solved inaccurate") to DAQP's exact active-set method (:mod:`agents.smpc.exact_qp`); a
    certificate of infeasibility from OSQP stands. None (default): on circuits, and with hard rows
    against one opponent on the straight road (since 0.13.0; not with soft rows, which keep the
    paper's OSQP alone, bit for bit). Straight road, one opponent, hard rows (0.13.0, the target
    of ``scripts/bench_agent.py``, 20 paper episodes with a full GP): at step 20 of every episode
    the plan's solve ran to 10 000 iterations (26 ms) and then the recovery's least-violation
    solves took up to 3400 more: step p99 37 ms; with the rescue 9.6 ms. Measured on 15 ``circuit`` episodes (seeds
    500–514, GP-SMPC): 26 of 713 solves ran to 10 000 iterations (70–80 ms each) and 11 of them
    still failed; DAQP solves each in under 80 active-set iterations (~1 ms). With the rescue
    after 400 iterations every solve of those episodes was solved and the step's p99 fell from 83
    to 35 ms (same VM). Not by default against several opponents on the straight road: there it
    is faster (80 ``train``/``mixed_traffic`` episodes of benchmark seed 1: step median / p95 17.1
    / 31.6 → 13.7 / 22.2 ms) but it solves hard problems OSQP gave up on, whose tight plans the
    recovery would have replaced: GP-SMPC's collisions 6 → 5 there, 2 → 2 on seed 0, but 3 → 8 on
    seed 2 (120 episodes; README, traffic)."""
    rescue_after: int = 400
    """OSQP's iteration cap where ``exact_rescue`` applies: a circuit solve that converges takes
    100 iterations at the median and ~400 at p90 (same episodes; 1000 gave a p99 of 39 ms)."""
    rescue_max_iter: int = 2000
    """DAQP's iteration limit (active-set changes) for the exact solve."""
    infeasibility_probe: bool = True
    """Hard rows against several opponents on the straight road (where ``exact_rescue`` is off): DAQP
    decides whether a QP has a solution before the first solve after a step that recovered, and after
    ``probe_after`` OSQP iterations of any other; its certificate of infeasibility ends the solve, a
    problem it solves stays OSQP's to answer, for at most ``probe_after`` more iterations
    (:mod:`agents.smpc.qp_solvers`). OSQP needs 600–2500 iterations (2–9 ms) to certify or give up on
    such a problem, DAQP ~0.5 ms. ``False``: OSQP alone (until 0.21.0)."""
    probe_after: int = 600
    """OSQP iterations before the infeasibility probe: a solve that converges takes 100 iterations at the
    median and rarely more than ~700 (``several_hard_max_iter``)."""
    exact_least_violation: bool = True
    """Against several opponents on the straight road, the recovery's plans of least violation (the rows
    soft at ``MIN_VIOLATION_PENALTY``) are DAQP's exact optima, OSQP's only where DAQP finds none. OSQP
    took 600 iterations at the median and up to its 10 000 cap for them, and the plan it returned
    depended on its warm start (:mod:`agents.smpc.qp_solvers`). ``False``: OSQP's (until 0.21.0)."""
    polish: bool = True
    edge_heading: bool = True
    """On a circuit, every stage's heading is also bounded to what the grip can still take back before
    the road's edge (:mod:`agents.smpc.edge_heading`; False: only the last stage's, until 0.19.0).
    0.20.0, GP-SMPC ``circuit_train`` (overtaken / collisions / off-road / time limits), 880 episodes
    (seeds 57-64 and 106-119, of which 112-119 never run before): 842 / 3 / 3 / 32 -> 844 / 4 / 0 / 32,
    the collisions in other episodes; one opponent on the nine circuit families, seeds 84-85 (360),
    every episode overtaken both ways; ``mpc`` and ``smpc_fixed`` ``circuit_train`` 70-72 (240 each)
    no outcome changed (README, circuits, "Headings the grip can take back")."""
    stoppable_heading: bool = True
    """Against several opponents on the straight road, every stage's heading is bounded to one whose
    sideways motion the steering's rate can still stop before the road's edge
    (:func:`agents.smpc.edge_heading.stoppable_heading_bounds`; False: unbounded, until 0.23.0)."""
    relinearize: bool = True
    """On a circuit, a solved plan that steers beyond the grip at its own speeds is re-solved once
    with its stages linearised along it (one more SQP step,
    :meth:`~agents.smpc.recovery.PlanRecovery._relinearized`); ``False``: never (until 0.12.1)."""
    relinearize_rollout: bool = True
    """Against several opponents on the straight road, a solved plan whose rollout with the car's own
    model breaks a collision row by more than ``ROW_TOLERANCE`` where the plan meets it is re-solved
    once with the model linearised along that rollout (one SQP step, :mod:`agents.smpc.rollout_check`);
    if that fails, the step recovers as from a failed solve. ``False``: never (until 0.22.0)."""
    road_margin: float = 0.01
    """The QP keeps the EV's centre ``road_margin`` [m] inside the env's off-road limit: the
    solver's tolerance and the linearisation error would otherwise put it micrometres outside."""
    circuit_road_margin: float = 0.05
    """``road_margin`` on a circuit: there the stages are linearised along the previous plan and the
    widths change along ``s``, so a plan that holds the edge is a centimetre off where the car goes
    (0.12.2: ``circuit_train`` 2977595109, Spielberg, planned 4.44 m against a 4.45 m limit, drove
    4.453 m against 4.444 m: off the road)."""

    def edge_margin(self, on_circuit: bool) -> float:
        """The margin [m] the plan keeps from the road's edge: ``circuit_road_margin`` on a circuit."""
        return self.circuit_road_margin if on_circuit else self.road_margin

    def solve_limits(self, several_hard: bool, rescue_by_default: bool, cap: int | None) -> tuple[int, bool]:
        """``(OSQP's iteration cap, whether the exact rescue applies)`` for one solve: hard rows
        against several opponents on the straight road (``several_hard``), whether ``exact_rescue``
        None means a rescue here (on a circuit; hard rows against one opponent), and the caller's
        own ``cap`` (``retry_max_iter`` after a recovery) if any."""
        max_iter = min(self.max_iter, self.several_hard_max_iter) if several_hard else self.max_iter
        rescue = self.exact_rescue if self.exact_rescue is not None else rescue_by_default
        if rescue:
            max_iter = min(max_iter, self.rescue_after)
        if cap is not None:
            max_iter = min(max_iter, int(cap))
        return max_iter, rescue

    def __post_init__(self) -> None:
        check_int("horizon", self.horizon, low=1, high=MAX_HORIZON)
        if self.soft_collision is not None:
            check_bool("soft_collision", self.soft_collision)
        check_bool("recover", self.recover)
        check_bool("drop_back", self.drop_back)
        check_real("nearest_rows_weight", self.nearest_rows_weight, low=0.0, high=1.0, low_open=True)
        check_bool("drop_back_spread", self.drop_back_spread)
        check_real("slack_linear", self.slack_linear, low=0.0)
        check_real("tolerated_slack", self.tolerated_slack, low=0.0)
        check_real("slack_quadratic", self.slack_quadratic, low=0.0)
        check_real("eps_abs", self.eps_abs, low=0.0, low_open=True, high=1.0)
        check_real("eps_rel", self.eps_rel, low=0.0, low_open=True, high=1.0)
        check_int("max_iter", self.max_iter, low=1)
        check_int("several_hard_max_iter", self.several_hard_max_iter, low=1)
        check_int("retry_max_iter", self.retry_max_iter, low=1)
        if self.exact_rescue is not None:
            check_bool("exact_rescue", self.exact_rescue)
        check_int("rescue_after", self.rescue_after, low=1)
        check_int("rescue_max_iter", self.rescue_max_iter, low=1)
        check_bool("infeasibility_probe", self.infeasibility_probe)
        check_int("probe_after", self.probe_after, low=1)
        check_bool("exact_least_violation", self.exact_least_violation)
        check_bool("polish", self.polish)
        check_bool("relinearize", self.relinearize)
        check_bool("relinearize_rollout", self.relinearize_rollout)
        check_bool("edge_heading", self.edge_heading)
        check_bool("stoppable_heading", self.stoppable_heading)
        check_real("road_margin", self.road_margin, low=0.0, high=1.0)
        check_real("circuit_road_margin", self.circuit_road_margin, low=0.0, high=1.0)


@dataclass(frozen=True)
class CostWeights:
    """The paper's cost weights (``results.tex``)."""

    q: tuple[float, float, float, float] = (0.0, 0.25, 0.2, 10.0)
    """State weights ``Q`` on ``[s, d, phi, v]``."""
    r: tuple[float, float] = (0.33, 5.0)
    """Input weights ``R`` on ``[a, delta]``."""
    s: tuple[float, float] = (0.33, 15.0)
    """Input-rate weights ``S``."""


@dataclass(frozen=True)
class VehicleLimits:
    """The EV's model, bounds and references: what :class:`~agents.spec.ControllerSpec` fixes."""

    dt: float = 0.2
    u_min: tuple[float, float] = (-15.0, -0.2)
    u_max: tuple[float, float] = (10.0, 0.2)
    du_max: tuple[float, float] = (5.0, 0.1)
    d_max: float = 5.0
    """Road bound ``|d| <= d_max`` of the EV's centre [m]."""
    reference: tuple[float, float, float] = (0.0, 0.0, 60.0)
    """``(d_ref, phi_ref, v_ref)``."""
    l_f: float = 2.0
    l_r: float = 2.0
    grip_rows: bool = False
    """Circuits with grip: rows ``|delta_k| <= g_k + g'_k (v_k - v_bar_k)``, ``k >= 1`` (braking buys steering)."""


@dataclass
class QPResult:
    """Outcome of one solve. ``inputs``/``states`` are only meaningful when ``solved``."""

    solved: bool
    status: str
    inputs: np.ndarray = field(default_factory=lambda: np.zeros((0, NU)))
    """``(N, 2)`` optimal ``u_0 .. u_{N-1}``."""
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, NX)))
    """``(N+1, 4)`` predicted ``xi_0 .. xi_N`` (linearised model)."""
    slack: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """``(N,)`` collision-row slack (0 in hard mode)."""
    iterations: int = 0
    objective: float = float("nan")
