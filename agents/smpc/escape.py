"""Keeping the way back: no acceleration that the EV could not brake out of behind a car it has not
passed, while that car could still close the pass side (option ``keep_escape``).

The MPC plans against the *predicted* opponent. When the prediction is wrong — a blocker that
keeps accelerating sideways into the EV's gap for seconds, which a constant-velocity mean or a GP
that has seen a few steps of it does not foresee — the plan that was feasible a step ago is not,
and the EV must brake behind. With the input-rate limit (``ev_du_max``: 5 m/s² per 0.2 s step)
going from full throttle (+10) to full braking (−15) takes five steps, 1 s, in which the EV keeps
closing: a plan that accelerates hard 20 m behind a car that is 13 m/s slower has given up the
way back before anything is wrong (0.12.0's collision on held-out circuit seed 25,
``circuit_melbourne`` 855001687: the door closed, the recovery had no braking left). This module
bounds the *first* acceleration
so that braking at the rate limit from it still stops the closing ``ESCAPE_MARGIN`` behind the
car, for every opponent the EV is still behind (bumpers apart), within ``far_gap``, and not
surely past: the pass is *sure* when the lateral room between the bodies exceeds how far the
opponent could come sideways toward the EV until the EV is past it, at its current lateral speed
and trend plus ``escape_lateral_accel`` (an assumption about opponents, not read from the env).

Where the way back is already gone (not even the hardest braking the rate allows keeps it) there
is no bound: braking then only ends the pass that is the EV's best chance. The opponent is taken
at its estimated speed (as :meth:`ConstraintGenerator.generate`'s ``can_follow``): one that brakes
makes the real way back shorter than this one.

Measured (README, "Keeping the way back"): on circuit seeds 0, 24 and 25 it removes that collision
but not the others, costs 1.1–1.8 s of time to overtake and about doubles the episodes with
planned violations, for all three MPCs — so it is an option, off by default.

The same bound only behind the cars that brake (option ``escape_braking``, off): there the constant
speed is the wrong guess, and so are the predictor's mean and the corner law, which both foresee the
braking late or softly. Against each braking car (:func:`assumed_braking_speeds` loses more than
:data:`BRAKING_DROP` over the horizon) the way back takes the lowest of its predicted speeds, its
corner law and its braking of now kept down to the corner (:func:`time_behind` with the first
acceleration, ``a_first``): 40 m behind a train braking at 6.5 m/s² into a slow corner, predicted at
4.5, the EV had accelerated to 17.5 m/s of closing before its pass fell through (``circuit_train``
2174529863). Measured (README, "Keeping the way back"): with ``passed_lane`` it removes the collisions
it was traced on, but on held-out seeds as many appear as go, for more time limits and planned
violations — an option, off by default.

The same braking answers a second question, on by default (option ``follow_way_back``):
:func:`has_way_back` — can the EV still fall in behind an opponent's body from where it is, against
the opponent's predicted speeds? The gap choice and the recovery then may follow it where the
safety rectangle's test says it is too late (:mod:`agents.smpc.gap_choice`). Where it cannot,
:func:`time_behind` says how long it still can stay behind: the gap choice's bound on the time to
reach a side before the EV is alongside (option ``alongside_by_braking``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agents.spec import ControllerSpec

State = Sequence[float] | np.ndarray
"""A state vector: the EV's ``[s, d, phi, v]`` or an opponent's ``[x, vx, y, vy]``."""

ESCAPE_MARGIN = 1.0
"""[m] Bumper-to-bumper room that braking from the bounded acceleration leaves behind the car."""
BISECTION_STEPS = 20
"""Halvings of the admissible acceleration interval (25 m/s² / 2^20: far below what matters)."""
MAX_BRAKING_STEPS = 100
"""The braking simulation's horizon [steps] (20 s: any closing speed is spent long before)."""
BRAKING_DROP = 1.0
"""[m/s] ``escape_braking``: an opponent assumed to lose more speed than this over the horizon is braking."""
KEPT_BRAKING = 1.0
"""[m/s²] ``escape_braking``: an opponent observed braking harder than this is assumed to keep braking so."""
ASSUMED_STEPS = 50
"""[steps] How far ahead ``escape_braking`` spells out an opponent's speeds (10 s; then held)."""


def stopping_room(bumper: float, closing: float, a_first: float, spec: ControllerSpec) -> float:
    """The least bumper-to-bumper distance [m] when the EV applies ``a_first`` for one step and then
    brakes at its rate limit (down to its hardest), behind a car at constant speed ``closing`` m/s
    slower, from ``bumper`` m behind it. Exact for piecewise-constant accelerations."""
    dt, du, a_min = spec.dt, float(spec.ev_du_max[0]), float(spec.ev_u_min[0])
    gap, c, a = bumper, closing, a_first
    for _ in range(MAX_BRAKING_STEPS):
        if a < 0.0 and c + a * dt <= 0.0:  # the closing ends within this step
            return gap - c * c / (-2.0 * a) if c > 0.0 else gap
        gap -= c * dt + 0.5 * a * dt * dt
        c += a * dt
        a = max(a_min, a - du)
    return gap


def has_way_back(
    gap: float, ev_speed: float, a_prev: float, tv_speeds: np.ndarray, spec: ControllerSpec
) -> bool:
    """Can the EV, ``gap`` m behind an opponent's centre at ``ev_speed``, still stop the closing
    :data:`ESCAPE_MARGIN` behind its body, braking from now as hard as the input-rate limit allows
    from its last acceleration ``a_prev``, while the opponent follows its predicted speeds
    ``tv_speeds`` (``(N + 1,)`` at steps 0..N, linear in between, then held)?

    The opponent's predicted braking counts: on circuits a blocker brakes for the corner the EV is
    closing on it into, and at constant speed the test allowed a follow that braking could not
    make (measured: ``circuit_silverstone`` 1107311272 of circuit seed 59, 17 m behind a car
    predicted to brake from 40 to 28 m/s). Exact for piecewise-constant accelerations."""
    return math.isinf(time_behind(gap, ev_speed, a_prev, tv_speeds, spec))


def time_behind(
    gap: float,
    ev_speed: float,
    a_prev: float,
    tv_speeds: np.ndarray,
    spec: ControllerSpec,
    inside_margin: bool = False,
    a_first: float | None = None,
) -> float:
    """[s] How long the EV, braking as :func:`has_way_back` does, stays :data:`ESCAPE_MARGIN` behind
    the opponent's body: ``inf`` where that braking stops the closing (the way back), else the end
    of the step in which the bumpers come closer (0 if they already are). The longest the EV can
    still be behind the opponent, whatever it does: a crossing behind it must be done by then.

    ``inside_margin``: where the bumpers are already closer than the margin but apart, the margin is
    the room there is — the way back is to get no closer (a car pulling away from the EV's nose is
    one it can fall in behind: 1.5 m behind a car 2 m/s faster in a hairpin the test said "no way
    back", every pass missed room, and the EV accelerated into it, ``circuit_train`` 2551765289).

    ``a_first``: the EV first applies this acceleration for one step, then brakes at the rate limit
    from it (the escape cap's question, :func:`escape_accel_cap`); ``None``: braking starts now."""
    bumper = gap - spec.veh_length
    margin = ESCAPE_MARGIN
    if bumper < ESCAPE_MARGIN:
        if not inside_margin or bumper <= 0.0:
            return 0.0  # already closer than the margin, whatever comes next
        margin = bumper
    dt, du, a_min = spec.dt, float(spec.ev_du_max[0]), float(spec.ev_u_min[0])
    speeds = np.asarray(tv_speeds, dtype=float).tolist()  # Python floats: ~3x faster in this loop
    last = len(speeds) - 1
    v, a = ev_speed, max(a_min, a_prev - du) if a_first is None else a_first
    for k in range(MAX_BRAKING_STEPS):
        b = (speeds[k + 1] - speeds[k]) / dt if k < last else 0.0
        closing, relative = v - speeds[min(k, last)], a - b
        if closing <= 0.0 and relative <= 0.0 and k >= last:
            return math.inf  # no longer closing, and nothing ahead changes that
        ends_within = relative < 0.0 and 0.0 < closing < -relative * dt  # the closing ends in this step
        if ends_within and bumper - closing * closing / (-2.0 * relative) < margin:
            return (k + 1) * dt
        bumper -= closing * dt + 0.5 * relative * dt * dt
        if bumper < margin:
            return (k + 1) * dt
        v = max(v + a * dt, 0.0)
        a = max(a_min, a - du)
    return math.inf


def assumed_braking_speeds(
    predicted: np.ndarray, law: np.ndarray, speed: float, braking_now: float, dt: float
) -> np.ndarray:
    """``(len(law),)`` the speeds ``escape_braking`` takes for an opponent's way back: at each step the
    lowest of its predicted speeds (``(N + 1,)``, the last held), the corner law's ``law`` (its
    braking for the corners ahead, :meth:`~agents.road.AgentRoad.opponent_braking_speeds`) and,
    while it is observed braking harder than :data:`KEPT_BRAKING` (``braking_now`` [m/s²] from its
    estimated ``speed``), that braking kept down to the law's lowest speed. The predictor and the
    law both foresee braking late or softly: into a corner the GP's mean braked at ~4.5 m/s² where
    the car braked at 6.5 (``circuit_train`` 2174529863)."""
    n, steps = len(predicted) - 1, len(law) - 1
    speeds = np.minimum(law, np.concatenate([predicted, np.full(steps - n, predicted[-1])]))
    if braking_now > KEPT_BRAKING:
        kept = np.maximum(float(np.min(law)), speed - braking_now * (np.arange(steps + 1) * dt))
        speeds = np.minimum(speeds, kept)
    # The speeds are held after the last one (time_behind): dropping the repeats at the end changes
    # nothing but the cost, which is in the steps before time_behind sees no more change.
    changes = np.flatnonzero(speeds[1:] != speeds[:-1])
    return speeds[: max(int(changes[-1]) + 2 if changes.size else 1, n + 1)]


def surely_past(
    ev: State, tv: State, lateral_accel: float, spec: ControllerSpec, assumed_accel: float
) -> bool:
    """Is the lateral room between the bodies larger than how far the opponent ``tv = [x, vx, y, vy]``
    can come toward the EV ``ev = [s, d, phi, v]`` until the EV's tail is past its nose, at its
    lateral speed, its observed lateral acceleration ``lateral_accel`` and ``assumed_accel`` more?"""
    s, d, v = float(ev[0]), float(ev[1]), float(ev[3])
    x, vx, y, vy = (float(value) for value in tv)
    closing = v - vx
    if closing <= 0.0:
        return False  # never past at this speed: the way back stays needed
    toward = 1.0 if d > y else -1.0  # the opponent's sideways direction toward the EV
    t = (x - s + spec.veh_length) / closing
    speed, accel = max(toward * vy, 0.0), max(toward * lateral_accel, 0.0) + assumed_accel
    reach = speed * t + 0.5 * accel * t * t
    return abs(d - y) - spec.veh_width > reach


def needs_way_back(
    ev: State, tv: State, lateral_accel: float, spec: ControllerSpec, far_gap: float, assumed_accel: float
) -> bool:
    """Is the opponent ``tv`` one the escape bound keeps the way back behind: still ahead of the EV
    (bumpers apart), within ``far_gap``, and not :func:`surely_past`?"""
    gap = float(tv[0]) - float(ev[0])
    if gap - spec.veh_length <= 0.0 or gap > far_gap:
        return False
    return not surely_past(ev, tv, lateral_accel, spec, assumed_accel)


def escape_accel_cap(
    ev: State,
    a_prev: float,
    opponents: Sequence[tuple[State, float]],
    spec: ControllerSpec,
    far_gap: float,
    assumed_accel: float,
    speeds: Sequence[np.ndarray] | None = None,
) -> float | None:
    """The largest first acceleration that keeps the way back behind every opponent (module doc),
    or ``None`` if none needs a bound. ``opponents``: per opponent its estimated state
    ``[x, vx, y, vy]`` and observed lateral acceleration [m/s²]; ``a_prev`` the last applied
    acceleration (the rate limit starts from it). ``speeds``: per opponent its predicted speeds
    ``(N + 1,)`` (as :func:`time_behind` takes them); ``None``: each at its estimated speed."""
    s, v = float(ev[0]), float(ev[3])
    du = float(spec.ev_du_max[0])
    lo = max(float(spec.ev_u_min[0]), a_prev - du)
    hi = min(float(spec.ev_u_max[0]), a_prev + du)
    cap: float | None = None
    for i, (tv, lateral_accel) in enumerate(opponents):
        if not needs_way_back(ev, tv, lateral_accel, spec, far_gap, assumed_accel):
            continue
        gap = float(tv[0]) - s
        tv_speeds = None if speeds is None else speeds[i]

        def keeps(
            a_first: float, gap: float = gap, tv: State = tv, tv_speeds: np.ndarray | None = tv_speeds
        ) -> bool:
            if tv_speeds is None:  # at its estimated speed: the closed form
                return stopping_room(gap - spec.veh_length, v - float(tv[1]), a_first, spec) >= ESCAPE_MARGIN
            return math.isinf(time_behind(gap, v, 0.0, tv_speeds, spec, a_first=a_first))

        if keeps(hi):
            continue  # full throttle keeps the way back
        if not keeps(lo):
            continue  # already gone: braking would only end the pass
        good, bad = lo, hi
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (good + bad)
            if keeps(mid):
                good = mid
            else:
                bad = mid
        cap = good if cap is None else min(cap, good)
    return cap
