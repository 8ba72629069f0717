"""The speed reference's cap while the EV follows an opponent (:func:`follow_speed`), used by the
plan's QP and by :mod:`agents.smpc.recovery` (the caps of its candidates)."""

from __future__ import annotations

import numpy as np

from agents.smpc.fallback import BRAKING_MARGIN, follow_rows

APPROACH_BRAKING_SHARE = 0.5
"""Share of the EV's full braking with which the speed reference may still close on a followed
car's bound (:func:`follow_speed`): half, leaving the rest and the rate limit's ramp for surprises."""
APPROACH_MARGIN = 5.0
"""[m] Within this of a followed car's bound the reference is that car's speed (:func:`follow_speed`):
closing on the bound itself, the EV crept up to it at a hair above the car's speed until the hard
rows had no solution (measured: ``mixed_traffic`` 1952532156 of seed 3, a swerve off the road)."""


def follow_speed(
    rows: np.ndarray,
    speeds: list[np.ndarray],
    braking: tuple[np.ndarray, np.ndarray] | None = None,
    approach: tuple[np.ndarray, float] | None = None,
) -> np.ndarray | None:
    """The speed reference's cap ``(N,)`` while following: per step the least predicted speed
    (``speeds[i] (N,)``, steps ``1..N``) of the opponents whose block of ``rows (K N, 3)`` holds
    follow rows (``q_y = 0``, ``q_x > 0``: stay behind it); ``None`` if none does.

    Behind a slower car the cost's speed reference would price every m/s braked; the cheapest
    way to lose distance is then anything else (swerving across the road shortens the progress
    of the linearised model), measured: slaloms to the road edge while braking on circuits.
    ``braking = (s, v)`` (:func:`~agents.smpc.fallback.braking_profile`): at a step where a follow
    row asks for the hardest braking (eased to it, :func:`~agents.smpc.fallback.behind_within_reach`),
    the cap is that braking's speed — behind a car that brakes for a corner the followed car's
    speed is not enough (measured: ``circuit_spa`` 101011354 slalomed off the road at 56 m/s).

    ``approach = (s, b)``: the EV's expected progress ``s (N,)`` at steps ``1..N`` and a
    deceleration ``b`` [m/s²]. A followed car's cap is then ``sqrt(v² + 2 b gap)`` with ``gap``
    the room left to its follow bound at that step less :data:`APPROACH_MARGIN`: the speed from
    which braking at ``b`` still meets the car's speed short of the bound, its own speed once close. Far from the bound the EV
    may go faster: with several opponents the car followed is often the next one up the road,
    and the EV must out-run the one it passes to slot in between (capped at their common speed
    it sat beside the passed car until that one squeezed it against the road edge, measured:
    ``circuit_train`` 1645743489, 3480017998, 4150455410 of seed 3).
    """
    n = len(speeds[0])
    cap: np.ndarray | None = None
    follow = follow_rows(rows)
    bound = np.full(len(rows), np.inf)
    bound[follow] = -rows[follow, 2] / rows[follow, 1]
    for i, speed in enumerate(speeds):
        block = slice(i * n, (i + 1) * n)
        if not np.any(follow[block]):
            continue
        own = speed.copy()
        if approach is not None:
            s_expected, decel = approach
            gap = np.where(follow[block], np.maximum(bound[block] - s_expected - APPROACH_MARGIN, 0.0), 0.0)
            own = np.sqrt(np.maximum(own, 0.0) ** 2 + 2.0 * decel * gap)
        cap = own if cap is None else np.minimum(cap, own)
    if cap is None:
        return None
    if braking is not None:
        s_brake, v_brake = braking
        hardest = np.any(bound.reshape(-1, n) <= s_brake + BRAKING_MARGIN + 1e-6, axis=0)
        cap = np.where(hardest, np.minimum(cap, v_brake), cap)
    return np.maximum(cap, 0.0)
