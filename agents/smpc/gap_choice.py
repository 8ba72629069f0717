"""Which gap to go for with several opponents: one pass side per opponent, chosen together.

Each opponent's constraint generator would choose its side on its own (the side the EV is on),
and two opponents a few car lengths apart can then ask for a slalom no car can drive: right of
the first, left of the second 20 m later (measured: ``mpc`` collided in 7 of 10 ``train``
episodes that way). So with ``K > 1`` the agent enumerates the ``2^m`` side combinations of the
``m`` opponents that matter now (within ``far_gap`` and not yet passed; at most 16) and scores
each one along the pack, front of the EV to the back of the pack:

* the EV's centre must get beyond the pass-side edge of each opponent's safety rectangles over
  the horizon (``max(y_k + half_width_k)`` on the left, the predicted motion included), its
  ``target``, before it is alongside: lateral travel from where it is (or
  from where passing the previous opponent left it) at ``lateral_reach`` per step, in the time
  until the EV reaches its body, ``(x - l_veh - s) / (v - vx)``, after the previous one is cleared
  — and, where the EV can no longer fall in behind it, no longer than its hardest braking keeps it
  behind the body against the opponent's predicted speeds (``time_behind``, option
  ``alongside_by_braking``): 2.6 m behind a braking car at 0.5 m/s closing, the constant-speed
  time (5.2 s) let a crossing behind it "miss no time", and the EV swerved across into the car
  (``circuit_train`` 1145092136 of traffic seed 73);
* the target must lie within the road beside the opponent, ``block_margin`` inside its limits
  (where the generator would call the side blocked);

``cost = travel + 100 (missing room + missing time)`` [m], plus ``switch_cost`` for every
opponent whose side changes from the one its generator holds (no flip-flopping on a noisy
prediction). A locked side (the generator's own lock: close behind or inside the rectangle's
rear) is kept while it can still be passed (:func:`choose_sides`). The cheapest combination is
imposed on the generators (``side=``).

With one opponent on the straight road nothing here runs: the paper's agent, exactly. On a
circuit the one opponent gets the choice too (``gap_choice``, :class:`~agents.smpc.constraints.ConstraintTuning`):
there a blocker defends the inside into the corners, and the generator's rule (the side the EV is
on) kept the EV on the side the blocker was closing, braking beside it at the road edge. Measured
(9 circuit families x 20 episodes, GP-SMPC, soft rows): collisions 9 -> 7 on the tuning seed 1,
8 -> 6 on seed 0, 5 -> 2 on seed 3.

On a circuit a side must also hold against the opponent keeping its lateral acceleration
(:func:`lateral_trend`, option ``lateral_trend``), and until the EV is past it, not only over the
QP's horizon: the blocker accelerates sideways into a corner's inside for seconds, the predictors'
lateral means fell 0.5-0.8 m short of it at k = 10, and a pass that takes 3 s at 15 m/s closing
ends beyond the 2 s horizon, where the road may narrow. And a
locked side that can no longer be passed yields to one that misses nothing (:func:`choose_sides`).
Measured (GP-SMPC, 9 circuit families x 20, hard rows; README, Circuits): collisions + off-road
2 -> 1 on the tuning seed 1, 5 -> 0 on seed 0, 15 -> 1 on seeds 0, 3, 4, 5 together.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.smpc.constraints import FOLLOW

SIDES = ("left", "right")
PENALTY = 100.0
"""Cost [per m] of missing room or missing lateral time: a combination that needs either loses."""
SWITCH_COST = 0.5
"""Cost [m] of changing an opponent's side from the one its generator holds."""
FOLLOW_COST = 50.0
"""Cost [m] of not passing now (falling in behind the first opponent): cheaper than a pass that
misses half a metre of room or lateral time."""


@dataclass(frozen=True)
class OpponentGap:
    """What the choice needs of one opponent that matters now."""

    x: float
    vx: float
    left_target: float
    """Where the EV's centre must be to pass on the left: the predicted rectangles' highest left
    edge over the horizon (``max(y_k + half_width_k)``) [m]."""
    right_target: float
    """...on the right: their lowest right edge (``min(y_k - half_width_k)``) [m]."""
    rear: float
    """How far behind its centre the EV must be beside it: its body's length (a late pass inclines
    through the body, :class:`~agents.smpc.constraints.ConstraintGenerator`) [m]."""
    front: float
    """How far ahead of its centre the EV is past it: the rectangle's front extent [m]."""
    room: tuple[float, float]
    """``(d_lo, d_hi)``: where the EV's centre may be beside it, ``block_margin`` inside the road
    limits (as the generator judges a side blocked)."""
    held: str | None
    """The side its generator holds (``None``: none yet)."""
    locked: bool
    can_follow: bool = False
    """Can the EV still fall in behind it, braking at its limit (the generator's case F test)?"""
    way_back: bool = False
    """Can it still stop the closing :data:`~agents.smpc.escape.ESCAPE_MARGIN` behind the body,
    braking from now at the input-rate limit (option ``follow_way_back``; closer in than
    ``can_follow`` allows): a follow when no pass works (:func:`choose_sides`, :func:`follow_instead`).
    Only computed where ``can_follow`` fails (else ``False``: it is never asked there)."""
    time_behind: float = math.inf
    """[s] The longest the EV can still be behind its body, braking at its hardest against its
    predicted speeds (:func:`~agents.smpc.escape.time_behind`; option ``alongside_by_braking``):
    the lateral travel to a side must be done by then, whatever the closing speed says. ``inf``
    where the EV can still fall in behind it (``can_follow`` or the way back) or the option is off."""


def combination_cost(
    sides: Sequence[str], gaps: Sequence[OpponentGap], s0: float, d0: float, v0: float, lateral_speed: float
) -> float:
    """The cost of passing ``gaps`` (sorted by ``x``) on ``sides`` (module doc)."""
    return _scored(sides, gaps, s0, d0, v0, lateral_speed)[0]


def _scored(
    sides: Sequence[str], gaps: Sequence[OpponentGap], s0: float, d0: float, v0: float, lateral_speed: float
) -> tuple[float, float]:
    """``(cost, missing)``: :func:`combination_cost` and the room plus lateral time it misses [m]."""
    cost, missing, d, t_free = 0.0, 0.0, d0, 0.0
    for side, gap in zip(sides, gaps, strict=True):
        closing = max(v0 - gap.vx, 0.5)
        lo, hi = gap.room
        if side == "left":
            target = gap.left_target
            travel, missing_room = max(target - d, 0.0), max(target - hi, 0.0)
            d = max(d, target)
        else:
            target = gap.right_target
            travel, missing_room = max(d - target, 0.0), max(lo - target, 0.0)
            d = min(d, target)
        t_alongside = min(max(gap.x - gap.rear - s0, 0.0) / closing, gap.time_behind)
        missing_time = max(travel - lateral_speed * max(t_alongside - t_free, 0.0), 0.0)
        cost += travel + PENALTY * (missing_room + missing_time)
        missing += missing_room + missing_time
        if gap.held is not None and side != gap.held:
            cost += SWITCH_COST
        t_free = max(gap.x + gap.front - s0, 0.0) / closing  # past it: free to move again
    return cost, missing


def choose_sides(
    gaps: Sequence[OpponentGap], s0: float, d0: float, v0: float, lateral_speed: float
) -> tuple[str | None, ...]:
    """The cheapest side combination for ``gaps`` (sorted by ``x``).

    Locked sides are kept, unless every combination that keeps them misses room or lateral time
    and one that changes them misses nothing: the lock guards against a late swerve behind the
    opponent, and a side that misses nothing leaves the time to get there (measured: a blocker that
    closed the locked side for a corner left the other open, and the EV stayed and collided).
    When even the best one misses room or time (costs more than :data:`FOLLOW_COST`) and the EV can
    still fall in behind the first opponent (``can_follow``, or its ``way_back``):
    ``(FOLLOW, None, ...)``, no pass now.
    """
    scored = {
        combo: _scored(combo, gaps, s0, d0, v0, lateral_speed)
        for combo in itertools.product(SIDES, repeat=len(gaps))
    }
    keeps_locks = [
        combo
        for combo in scored
        if all(
            side == gap.held
            for side, gap in zip(combo, gaps, strict=True)
            if gap.locked and gap.held is not None
        )
    ]
    best: tuple[str | None, ...] | None = None
    best_cost = FOLLOW_COST if gaps and (gaps[0].can_follow or gaps[0].way_back) else np.inf
    if np.isfinite(best_cost):
        best = (FOLLOW, *([None] * (len(gaps) - 1)))
    kept = min(keeps_locks, key=lambda combo: scored[combo][0])  # the first of equal costs, as before
    if scored[kept][0] < best_cost:
        best, best_cost = kept, scored[kept][0]
        if scored[kept][1] > 0.0:  # it misses room or time: a combination that misses nothing wins
            clean = [combo for combo in scored if scored[combo][1] == 0.0]
            cheapest = min(clean, key=lambda combo: scored[combo][0], default=None)
            if cheapest is not None and scored[cheapest][0] < best_cost:
                best = cheapest
    assert best is not None
    return best


def lateral_trend(
    y0: float, vy0: float, accel: float, t: np.ndarray, limits: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Where an opponent that keeps its lateral acceleration ``accel`` is at times ``t`` ``(n,)``
    [s] from ``(y0, vy0)``: its lateral offsets ``(n,)``.

    A blocker heading for a corner's inside accelerates sideways at its limit for seconds; the
    predictors' lateral means (constant speed, or a GP that has seen a few steps of it) fell short
    of where it got by 0.5-0.8 m at k = 10 (measured on the circuit collisions of 0.9.0). The
    acceleration is held until it has spent the lateral speed (an opponent braking its sideways
    motion stops, it is not assumed to come back) and the path stays within ``limits`` (its centre's
    road bounds at ``t``).
    """
    if accel * vy0 < 0.0:  # braking its sideways motion: it stops at t_stop and holds
        t = np.minimum(t, -vy0 / accel)
    return np.clip(y0 + vy0 * t + 0.5 * accel * t * t, limits[0], limits[1])


def follow_instead(mattering: Sequence[tuple[int, OpponentGap]]) -> int | None:
    """The opponent to fall in behind when the chosen passes cannot be planned (the QP failed):
    the nearest of ``mattering`` (``(index, gap)`` sorted by ``x``) that the EV can still brake
    behind (``can_follow``); else the nearest it still has the way back behind (``way_back``:
    behind its body, braking from now at the rate limit); ``None`` if there is none.

    The second test matters where the rectangle's front extent (``l_veh + e_x + front_margin``,
    with ``e_x`` growing with the predicted longitudinal spread) already reaches the EV: from there
    it could never fall in behind by the first test, and the plans of least violation of the passes
    it could not make held it beside a blocker drifting into its side (measured: ``mixed_traffic``
    2872214356 of traffic seed 23, eight steps at the road edge, then a collision; README, traffic)."""
    for index, gap in mattering:
        if gap.can_follow:
            return index
    for index, gap in mattering:
        if gap.way_back:
            return index
    return None
