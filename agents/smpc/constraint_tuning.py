"""The constraint generator's settings: :class:`ConstraintTuning` (agent options) and
:class:`ConstraintGeometry` (the cars and the road, from the controller spec), frozen dataclasses
that validate on construction (:mod:`agents.smpc.constraints` uses them)."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal, get_args

from scipy.stats import chi2

from agents.validation import check_bool, check_int, check_real

ArcStretch = Literal["off", "way_back", "rectangle"]
"""What :attr:`ConstraintTuning.arc_stretch` measures in arc length on a circuit."""

CLOSING_SPEED = 0.25
"""[m/s] ``ConstraintTuning.escape_closing_speed`` ``None``'s speed on a circuit against one opponent: the lateral safety
distance ``eps_safe`` (0.5 m) eaten within the horizon (N dt = 2 s) — a blocker closing a side that
fast takes the margin of a pass the plan sees as just in time before the EV is beside it."""


@dataclass(frozen=True)
class ConstraintTuning:
    """The tunable part of constraint generation (agent options; defaults chosen on the paper scenario)."""

    beta: float = 0.95
    """Risk parameter: the TV lies in the tightened rectangle's ellipse with probability ``beta``."""
    tighten: bool = True
    """Chance-constraint tightening on (False: the nominal rectangle, the deterministic MPC)."""
    eps_safe: float = 0.5
    """Lateral safety distance [m] between the bodies."""
    c_a: float = 0.7
    """Share of the braking-distance difference in the rectangle's rear extent ``ã_r``."""
    far_gap: float = 60.0
    """Case A (no constraint) beyond this gap ``x - s`` [m]."""
    front_margin: float = 3.0
    """Front extent beyond ``l_veh + e_x`` [m]: the EV does not swing back while its tail is beside the TV."""
    c_sd: float = 0.05
    """Least slope of an inclined constraint."""
    slope_margin: float = 0.3
    """The inclined line passes at least this far [m] from the EV's current position."""
    block_margin: float = 1.0
    """A side is blocked when the rectangle comes this close [m] to the road limit (cases D/E)."""
    lock_gap: float = 7.0
    """The pass side is locked below this gap [m]."""
    lateral_reach: float = 1.0
    """[m per step] How far sideways the EV is assumed to get per step when deciding to level a row,
    or whether a switch against its own sideways motion can be completed."""
    lock_while_closing: bool = False
    """A locked side stays locked while the EV still closes on the TV within ``2 lock_gap`` of it (the
    rectangle's rear extent shrinks as the EV brakes; released 7 m behind a blocker braking for a
    corner, the side flipped and the EV crossed behind it: ``circuit`` 4138119192 of circuit seed 35).
    Off: measured on GP-SMPC (0.12.3), it fixed that collision, and on the fresh circuit seeds 36 and 37
    and seed 36's ``circuit_vs_*`` and ``circuit_train`` (600 episodes) it changed 6: a new collision
    (``circuit_vs_late_blocker`` 3029755957), passes 2, 11 and 16 s slower, one 4 s faster, one the same
    (README, Circuits)."""
    switch_dwell: int = 5
    """Steps after a side switch during which the side is kept (no flip-flopping on a noisy prediction)."""
    side_memory: bool = True
    """Keep the chosen pass side until it is blocked (False: re-decide every step)."""
    gap_choice: bool | None = None
    """Choose the pass sides with :mod:`agents.smpc.gap_choice` (the opponents' predicted drift, the
    road's room, a fall-back behind the first). ``None``: with several opponents, and with one on a
    circuit; one opponent on the straight road keeps the paper's rule (its generator decides, bit
    for bit). ``False``: the generators decide whatever the race."""
    lateral_trend: bool | None = None
    """In the gap choice, a side is judged also against the opponent keeping its current lateral
    acceleration (until its lateral speed is spent, within the road): the predictors' lateral
    mean underestimated a blocker that accelerates sideways for seconds into a corner. Only ever
    narrows a side (:func:`~agents.smpc.gap_choice.lateral_trend`). ``None``: on circuits."""
    keep_escape: bool = False
    """Bound the first acceleration so that the EV can still brake behind every opponent it has not
    surely passed (:mod:`agents.smpc.escape`). Off by default: on held-out circuit seeds it traded
    one collision for slower overtakes and more planned violations (README, "Keeping the way back")."""
    escape_braking: bool = False
    """Bound the first acceleration so that the EV can still brake behind every opponent that brakes
    and that it has not surely passed (``keep_escape``'s bound, :mod:`agents.smpc.escape`), against
    the lowest of its predicted speeds, its corner law and its braking of now kept
    (:func:`~agents.smpc.escape.assumed_braking_speeds`). Off: on GP-SMPC ``circuit_train`` (0.19.0, with
    0.18.0's least violation and ``passed_lane``, which it needs) it removed the five collisions it was traced on
    and none net on 1200 held-out episodes (1 -> 1 on never-run seeds 86-97), for more time limits and
    planned violations; ``mpc`` 0 -> 1 collision on seeds 70-75 (README, "Keeping the way back")."""
    follow_from_body: bool = False
    """``can_follow`` asks for braking room behind the body plus :data:`~agents.smpc.constraints.FOLLOW_BODY_MARGIN`, not behind
    the rectangle's front extent. Off: on GP-SMPC (0.12.4) traffic seeds 27–32 collisions + off-road
    17 → 16 with 6 more time limits, circuit seeds 3 → 5 (README, traffic; ``follow_way_back`` is on)."""
    follow_way_back: bool = True
    """With the gap choice: where ``can_follow`` fails (the rectangle's front extent reaches the EV)
    but braking at the rate limit still stops 1 m behind the body against the opponent's predicted
    speeds (:func:`~agents.smpc.escape.has_way_back`), the EV may still follow, when no pass works
    and in the recovery (:func:`~agents.smpc.gap_choice.follow_instead`). 0.14.0 (README, traffic)."""
    way_back_inside_margin: bool = True
    """The way back (``follow_way_back``, ``alongside_by_braking``) where the EV's nose is already
    less than :data:`~agents.smpc.escape.ESCAPE_MARGIN` behind the body but apart from it: it holds
    while braking keeps the EV from getting any closer (:func:`~agents.smpc.escape.time_behind`'s
    ``inside_margin``; ``circuit_train`` 2551765289, a collision). 0.18.0, on GP-SMPC over 720
    ``circuit_train`` episodes: collisions 5 -> 3, time limits 26 -> 29 (README, traffic "Status");
    ``False``: there is none (0.14.0-0.17.0)."""
    alongside_by_braking: bool = True
    """In the gap choice, the time the EV has to get to a side before it is alongside an opponent is
    at most how long it can still stay behind the body braking at its hardest against the opponent's
    predicted speeds (:func:`~agents.smpc.escape.time_behind`; only where it can no longer fall in
    behind): at a walking closing speed the constant-speed estimate gave seconds for crossing behind
    a car braking 2.6 m ahead of the EV's nose (``circuit_train`` 1145092136, a collision). 0.18.0;
    ``False`` = 0.17.0."""
    arc_stretch: ArcStretch = "way_back"
    """On a circuit, what is measured in arc length at the inner of the two cars' offsets
    (:func:`~agents.smpc.constraints.arc_stretch`; on the inside of a 13 m hairpin 8.8 m of ``s`` were
    4.6 m between the centres, and the EV hit the car it followed there: ``circuit_train`` 2964215055
    of traffic seed 53). ``"way_back"``: the opponent's body in the way back
    (:func:`~agents.smpc.escape.has_way_back`), the most it spans over the horizon; ``"rectangle"``:
    also the rectangles' car lengths; ``"off"``: neither (0.14.0). 0.15.0, on GP-SMPC over never-run
    ``circuit_train`` seeds (README, Circuits): ``"way_back"`` the collisions of ``"off"``, ``"rectangle"``
    more."""
    escape_closing_speed: float | None = None
    """[m/s] Keep the way back (as ``keep_escape``) behind an opponent that moves sideways toward the
    EV at least this fast (:func:`~agents.smpc.escape_cap.closing_in`): a blocker closing the side
    the EV would pass on, whose pass is not yet made. ``None``: :data:`CLOSING_SPEED` on a circuit against
    one opponent, else off (in traffic the way back behind a car ahead can be a place beside the car the
    EV is passing: braking for it there, ``circuit_train`` 19858039 and 324041771 collided); 0: off.
    0.21.0 (README, Circuits, "A door closing on a just-in-time pass")."""
    escape_while_learning: int = 0
    """Keep the way back (as ``keep_escape``) behind an opponent only while its GP holds fewer than
    this many points (0: never): the door that closes while the GP is still empty. Off: at 20, on circuit
    seeds 0, 25, 39–42 it passed both such collisions and caused two others (README, Circuits)."""
    passed_lane: bool = False
    """Keep out of the lane of a car the EV has passed while it could not brake for the EV there
    (:mod:`agents.smpc.passed_lane`). Off: on GP-SMPC ``circuit_train`` (0.17.0) it removed the two hits
    from behind it was traced on (seeds 60, 69: 74 / 2 / 4 → 75 / 0 / 5 overtaken / collisions / time
    limits) and none on the held-out seeds 70–75 (233 / 3 / 4 → 232 / 3 / 5, planned violations 38 → 52).
    With ``escape_braking``, which holds the EV back behind braking cars and lets the passed ones come up
    behind it, it is what keeps those from hitting it (0.19.0)."""
    escape_lateral_accel: float = 0.5
    """[m/s²] The lateral acceleration toward the EV an opponent is assumed able to add while it is
    passed (on top of its observed one), for ``keep_escape``'s "surely past"."""

    def __post_init__(self) -> None:
        check_real("beta", self.beta, low=0.0, high=1.0, low_open=True, high_open=True)
        check_bool("tighten", self.tighten)
        check_bool("side_memory", self.side_memory)
        if self.gap_choice is not None:
            check_bool("gap_choice", self.gap_choice)
        if self.lateral_trend is not None:
            check_bool("lateral_trend", self.lateral_trend)
        check_bool("lock_while_closing", self.lock_while_closing)
        check_bool("keep_escape", self.keep_escape)
        check_bool("escape_braking", self.escape_braking)
        check_int("escape_while_learning", self.escape_while_learning, low=0)
        if self.escape_closing_speed is not None:
            check_real("escape_closing_speed", self.escape_closing_speed, low=0.0)
        check_bool("follow_from_body", self.follow_from_body)
        check_bool("follow_way_back", self.follow_way_back)
        check_bool("alongside_by_braking", self.alongside_by_braking)
        check_bool("way_back_inside_margin", self.way_back_inside_margin)
        check_bool("passed_lane", self.passed_lane)
        if self.arc_stretch not in get_args(ArcStretch):
            raise ValueError(f"arc_stretch must be one of {get_args(ArcStretch)}, got {self.arc_stretch!r}")
        check_real("escape_lateral_accel", self.escape_lateral_accel, low=0.0)
        for name in ("eps_safe", "c_a", "front_margin", "slope_margin", "block_margin", "lock_gap"):
            check_real(name, getattr(self, name), low=0.0)
        check_real("far_gap", self.far_gap, low=0.0, low_open=True)
        check_real("c_sd", self.c_sd, low=0.0, low_open=True)
        check_real("lateral_reach", self.lateral_reach, low=0.0, low_open=True)
        check_int("switch_dwell", self.switch_dwell, low=0)

    def closing_speed(self, circuit: bool, opponents: int) -> float:
        """``escape_closing_speed`` resolved for the race (0: off)."""
        if self.escape_closing_speed is None:
            return CLOSING_SPEED if circuit and opponents == 1 else 0.0
        return float(self.escape_closing_speed)

    @functools.cached_property
    def eta(self) -> float:
        """``chi2.ppf(beta, 2)``: squared radius of the ``beta``-ellipse of a 2-D Gaussian.

        Cached: scipy's ppf is slow next to the rest of a control step, which needs it every time.
        """
        return float(chi2.ppf(self.beta, 2))


@dataclass(frozen=True)
class ConstraintGeometry:
    """The vehicles and the road: what :class:`~agents.spec.ControllerSpec` fixes."""

    veh_length: float = 5.0
    veh_width: float = 2.0
    d_max: float = 5.0
    brake_decel: float = 15.0
    """The EV's brake limit [m/s^2] (the ``b`` of ``ã_r``)."""
