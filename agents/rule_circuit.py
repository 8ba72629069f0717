"""What the rule-based baselines (:mod:`agents.rule`) add on a circuit: a speed cap, the
curvature feed-forward of the steering and the local limits of the road.

All three read the agent's road (:func:`agents.road.agent_road`), i.e. the track a team knows,
never the opponent's configuration. On the straight road none of this is used (the baselines
stay the paper-road controllers, bit for bit).

Speed cap
---------
The car's grip-limited speed profile ``speed_limit(s)`` (centre line, braking ahead of corners
built in) is read over the distance the car covers in the next ``speed_preview`` seconds, at
``samples`` points, and the smallest value is the cap. A car at offset ``d`` drives a parallel
of curvature ``κ / (1 − κ d)``, so its grip speed scales with ``sqrt(1 − κ d)``: slower on the
inside of a corner (the scale is kept in ``[min_scale, 1]``: the outside is not taken faster).

Curvature feed-forward
----------------------
Holding a parallel (``d`` and ``φ`` constant) takes ``d' = v sin(φ + α) = 0``, so ``φ = −α``,
and ``φ' = 0``, i.e. ``v / l_r sin α = κ s'`` with ``s' = v / (1 − κ d)``:
``sin α = l_r κ / (1 − κ d)`` (to first order at ``d = 0`` the slip angle of
``road.steering_for(s)``, ``tan δ = κ (l_f + l_r)``). ``κ`` is read half a control period
ahead, the middle of the step the steering is held for.
"""

from __future__ import annotations

import math

from agents.road import AgentRoad

MIN_DENOMINATOR = 0.25
"""``1 − κ d`` is floored here (the inside of a corner tighter than the car can take)."""


def parallel_scale(kappa: float, d: float, min_scale: float) -> float:
    """``sqrt(1 − κ d)`` in ``[min_scale, 1]``: the grip speed on the parallel at ``d`` over the centre line's."""
    return min(max(math.sqrt(max(1.0 - kappa * d, 0.0)), min_scale), 1.0)


def speed_cap(
    road: AgentRoad,
    s: float,
    v: float,
    d: float,
    preview: float,
    samples: int,
    min_scale: float,
) -> float:
    """The smallest grip speed at offset ``d`` over the next ``preview`` seconds at speed ``v``."""
    reach = max(v, 0.0) * preview
    cap = math.inf
    for i in range(samples + 1):
        s_i = s + reach * i / samples
        scale = parallel_scale(road.kappa(s_i), d, min_scale)
        cap = min(cap, road.speed_limit(s_i) * scale)
    return cap


def curvature_alpha(road: AgentRoad, s: float, d: float, v: float, dt: float, l_r: float) -> float:
    """The slip angle that holds the parallel through ``d`` at ``s`` (module doc)."""
    kappa = road.kappa(s + 0.5 * max(v, 0.0) * dt)
    return math.asin(min(max(l_r * kappa / max(1.0 - kappa * d, MIN_DENOMINATOR), -1.0), 1.0))


def local_limits(road: AgentRoad, stations: tuple[float, ...]) -> tuple[float, float]:
    """``(d_lo, d_hi)`` of the car centre that holds at every one of ``stations``."""
    lo, hi = -math.inf, math.inf
    for s in stations:
        d_lo, d_hi = road.limits(s)
        lo, hi = max(lo, d_lo), min(hi, d_hi)
    return lo, hi
