"""Several opponents: their observations, and the rules that keep them apart and on the road.

Pure functions on state tuples ``(x, vx, y, vy)`` (no Gymnasium import); the env applies them
every step, in this order, to each opponent's input ``[ux, uy]``:

1. **Road keeper** (policies other than the built-in behaviours, which have their own reference
   governor): ``uy`` is limited so that the TV can still stop laterally, at its full lateral
   authority, before its lateral limit (``d_max``, on a circuit the local half width), checked
   at the end of every step. Exact under the double integrator: full braking keeps the stop.
2. **Top speed and no reversing** (same policies): the speed after the step is at most the TV's
   reference speed (``tv_vx_ref``, else its start speed; on a circuit also the grip-limited
   profile, its braking for corners) and never below 0 — a learned opponent blocks, it cannot
   simply outrun the EV with an engine the built-in TVs do not have.
3. **Order keeping** (several opponents, every policy): the opponents keep the order of their
   starts along the road, front to back. Each follower's ``ux`` is capped so that, after the
   step, the gap to the car ahead satisfies the responsibility-sensitive-safety distance

   ``gap - g_min - headway * v_f >= max(0, v_f² / (2 b_f) - v_l² / (2 b_l))``

   with ``g_min = veh_length + SPACING_MARGIN``, ``headway = HEADWAY`` and ``b`` each car's full
   braking (``-tv_u_min[0]``): whatever the car ahead does, the follower can always brake in
   time, so the cars never touch. On a circuit the gap is measured on the inner of the two
   lateral offsets (an arc of length Δx at offset y spans ``(1 - κ y) Δx``), which is what
   keeps bodies apart inside tight corners; the factor is floored at ``MIN_ARC_FACTOR``.

   The EV counts as a car ahead for every opponent behind it in its lane (laterally within
   ``veh_width + LANE_MARGIN``): the rule is held against the EV's hardest braking over the
   step (its worst next state, ``b`` its full braking ``-ev_u_min[0]``), so a blocker the EV has
   passed never runs into it from behind, whatever the EV does. Blocking (moving sideways into
   the EV's path, from beside or ahead) stays the opponents' game.

The leader's input is fixed first, so each follower's cap uses the leader's true next state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from gp_overtake_env.dynamics import tv_advance
from gp_overtake_env.policies import BehaviorPolicy, OpponentPolicy, make_policy
from gp_overtake_env.scalars import clip, larger, smaller

if TYPE_CHECKING:  # the config imports this module
    from gp_overtake_env.circuit import CircuitRoad
    from gp_overtake_env.config import OvertakeConfig

State = tuple[float, float, float, float]

MAX_OPPONENTS = 4
"""Most opponents in one race."""
SPACING_MARGIN = 1.5
"""[m] Clearance beyond a car length that order keeping holds between consecutive opponents."""
HEADWAY = 0.2
"""[s] Time gap (one step at the default ``dt``) on top of the clearance: covers the discrete step."""
LANE_MARGIN = 0.5
"""[m] An opponent behind the EV is in its lane while their centres are within ``veh_width`` plus this."""
MIN_ARC_FACTOR = 0.2
"""Floor of ``1 - κ y`` when measuring a gap on a circuit (a centre of curvature within the road)."""
_BISECTIONS = 30


def _nearest_safe(safe: float, unsafe: float, ok: Callable[[float], bool]) -> float:
    """The input nearest to ``unsafe`` that is still ``ok``, by bisection from a known ``safe`` one."""
    for _ in range(_BISECTIONS):
        mid = 0.5 * (safe + unsafe)
        if ok(mid):
            safe = mid
        else:
            unsafe = mid
    return safe


def opponent_observation(
    ev_state: Sequence[float], tv_states: Sequence[Sequence[float]], index: int
) -> np.ndarray:
    """What opponent ``index`` sees (true states): ``[ev(4), own(4), others(4 (K - 1))]``, the others in order."""
    own = tv_states[index]
    others = [v for j, tv in enumerate(tv_states) if j != index for v in tv]
    return np.array([*ev_state, *own, *others], dtype=np.float64)


def train_order(tv_states: Sequence[Sequence[float]]) -> tuple[int, ...]:
    """Opponent indices from the front of the train to its back (by ``x``; ties by index)."""
    return tuple(sorted(range(len(tv_states)), key=lambda i: (-tv_states[i][0], i)))


def arc_factor(
    kappa: Callable[[float], float] | None, x_back: float, x_front: float, y_back: float, y_front: float
) -> float:
    """How much of an arc length between two cars their inner side spans: ``min(1 - κ y)``, floored.

    ``κ`` is sampled at both cars and half-way; 1 on the straight road (``kappa=None``).
    """
    if kappa is None:
        return 1.0
    worst = 1.0
    for x in (x_back, 0.5 * (x_back + x_front), x_front):
        k = kappa(x)
        worst = smaller(smaller(worst, 1.0 - k * y_back), 1.0 - k * y_front)
    return larger(worst, MIN_ARC_FACTOR)


def spacing_margin(
    back: Sequence[float],
    front: Sequence[float],
    b_back: float,
    b_front: float,
    gap_min: float,
    kappa: Callable[[float], float] | None = None,
    factor: float | None = None,
) -> float:
    """The order-keeping condition's slack [m] for a follower ``back`` and the car ahead ``front``:
    ``>= 0`` when the follower can brake in time whatever the car ahead does (module doc).

    ``factor``: the gap's :func:`arc_factor`, if already known (else sampled from ``kappa``).
    """
    v_b, v_f = larger(back[1], 0.0), larger(front[1], 0.0)
    if factor is None:
        factor = arc_factor(kappa, back[0], front[0], back[2], front[2])
    stopping = larger(0.0, v_b * v_b / (2.0 * b_back) - v_f * v_f / (2.0 * b_front))
    return (front[0] - back[0]) * factor - gap_min - HEADWAY * v_b - stopping


def keep_order(
    back: State,
    ux: float,
    front_next: State,
    b_back: float,
    b_front: float,
    gap_min: float,
    ux_lo: float,
    dt: float,
    kappa: Callable[[float], float] | None = None,
) -> float:
    """The follower's ``ux``, capped so that its next state keeps the spacing to ``front_next``.

    ``ux`` if that is already safe; else the largest safe input above ``ux_lo`` (bisection; the
    slack falls as ``ux`` grows); ``ux_lo`` (full braking) if none is. The arc factor is taken
    once, over the stretch from the follower now to the car ahead next (it moves by less than a
    step's braking distance over the bisection).
    """
    x, vx, y, vy = back
    half = 0.5 * dt * dt
    factor = arc_factor(kappa, x, front_next[0], y, front_next[2])

    def slack(u: float) -> float:
        follower = (x + dt * vx + half * u, vx + dt * u, y, vy)
        return spacing_margin(follower, front_next, b_back, b_front, gap_min, factor=factor)

    if slack(ux) >= 0.0:
        return ux
    if ux <= ux_lo or slack(ux_lo) < 0.0:
        return min(ux, ux_lo)  # nothing safer than full braking
    return _nearest_safe(ux_lo, ux, lambda u: slack(u) >= 0.0)


def keep_on_road(tv_state: State, uy: float, uy_lo: float, uy_hi: float, limit: float, dt: float) -> float:
    """``uy`` limited so that after the step the TV can still stop within ``|y| <= limit``.

    The furthest the TV gets to the left after the step is ``y' + vy'² / (2 b)`` while it moves
    left (``b = -uy_lo``, its full braking of that motion), else ``y'``; mirrored to the right.
    Both grow with ``uy``, so the admissible inputs are an interval and ``uy`` is clipped into it
    (bisection). Full braking always stays admissible from an admissible state: the bound holds at
    the end of every step.
    """
    _, _, y, vy = tv_state
    half = 0.5 * dt * dt
    b_left, b_right = -uy_lo, uy_hi

    def reach(u: float, left: bool) -> float:
        y_next, vy_next = y + dt * vy + half * u, vy + dt * u
        moving, brake = (vy_next > 0.0, b_left) if left else (vy_next < 0.0, b_right)
        if not moving:
            return y_next
        if brake <= 0.0:
            return math.copysign(math.inf, vy_next)
        return y_next + vy_next * abs(vy_next) / (2.0 * brake)

    if reach(uy, True) > limit:  # towards the left edge: the largest uy that stops in time (else full right)
        if reach(uy_lo, True) > limit:
            return uy_lo
        return _nearest_safe(uy_lo, uy, lambda u: reach(u, True) <= limit)
    if reach(uy, False) < -limit:  # towards the right edge: the smallest uy that stops in time
        if reach(uy_hi, False) < -limit:
            return uy_hi
        return _nearest_safe(uy_hi, uy, lambda u: reach(u, False) >= -limit)
    return uy


def top_speed(vx: float, ux: float, v_top: float, ux_lo: float, dt: float) -> float:
    """``ux`` capped so that the speed after the step is at most ``v_top`` (above it, the car brakes
    towards it, at most at full braking ``ux_lo``)."""
    return smaller(ux, larger((v_top - vx) / dt, ux_lo))


def no_reverse(vx: float, ux: float, dt: float) -> float:
    """``ux`` raised so that the speed after the step is not below 0 (a car brakes to a stop, no further)."""
    return larger(ux, -larger(vx, 0.0) / dt)


def spacing_problems(
    tv_states: Sequence[Sequence[float]],
    brakes: Sequence[float],
    gap_min: float,
    kappa: Callable[[float], float] | None = None,
) -> list[str]:
    """Why the opponents' starts break order keeping (empty if they do not): each follower must
    start with the spacing :func:`spacing_margin` holds it to."""
    order = train_order(tv_states)
    problems = []
    for front, back in zip(order, order[1:], strict=False):
        slack = spacing_margin(tv_states[back], tv_states[front], brakes[back], brakes[front], gap_min, kappa)
        if slack < 0.0:
            gap = tv_states[front][0] - tv_states[back][0]
            problems.append(
                f"opponents {front} and {back} start too close: {gap:g} m apart, {gap - slack:.3g} m needed "
                f"at their speeds ({gap_min:g} m + {HEADWAY:g} s of the follower's speed + the braking "
                "difference; start them further apart)"
            )
    return problems


class Traffic:
    """The opponents of one env: their policies, and the rules above applied to their inputs.

    ``reset`` at every episode (policies are kept across episodes while their name is unchanged,
    so a trained model loads once); ``inputs`` every step, from the true states.
    """

    def __init__(self) -> None:
        self._cache: dict[tuple[int, str], OpponentPolicy] = {}
        self.configs: tuple[OvertakeConfig, ...] = ()
        self.policies: list[OpponentPolicy] = []
        self.order: tuple[int, ...] = ()
        self.road: CircuitRoad | None = None
        self._builtin = False  # every policy a built-in behaviour (the fast path of inputs)

    def reset(
        self,
        config: OvertakeConfig,
        road: CircuitRoad | None,
        tv_states: Sequence[State],
        seeds: Sequence[int],
    ) -> None:
        self.configs = config.opponent_configs
        self.policies = [self._policy(i, c.tv_behavior) for i, c in enumerate(self.configs)]
        self._builtin = all(isinstance(policy, BehaviorPolicy) for policy in self.policies)
        for policy, opponent, seed in zip(self.policies, self.configs, seeds, strict=True):
            policy.reset(seed, opponent)
        self.road, self.dt = road, config.dt
        self.order = train_order(tv_states)
        self.gap_min = config.veh_length + SPACING_MARGIN
        self.brakes = [max(-c.tv_u_min[0], 1e-9) for c in self.configs]
        self.ev_brake, self.lane = max(-config.ev_u_min[0], 1e-9), config.veh_width + LANE_MARGIN

    def _policy(self, index: int, name: str) -> OpponentPolicy:
        key = (index, name)
        if key not in self._cache:
            self._cache[key] = make_policy(name)
        return self._cache[key]

    def inputs(
        self, ev_state: State, tv_states: Sequence[State], external: Sequence[Sequence[float]] | None = None
    ) -> list[tuple[float, float]]:
        """Each opponent's input ``(ux, uy)`` for this step; ``external`` replaces the policies' own."""
        if external is None and self._builtin and len(self.policies) == 1:  # the common case, briefly
            return [self.policies[0].control(ev_state, tv_states[0])]  # type: ignore[attr-defined]
        raw: list[tuple[float, float]] = []
        for i, (policy, opponent) in enumerate(zip(self.policies, self.configs, strict=True)):
            if external is None and isinstance(policy, BehaviorPolicy):
                raw.append(policy.control(ev_state, tv_states[i]))
                continue
            if external is None:
                wanted = policy.act(opponent_observation(ev_state, tv_states, i))
                who = f"opponent {i} ({opponent.tv_behavior!r})"
            else:
                wanted, who = external[i], f"the action of tv_{i}"
            raw.append(self._governed(checked_input(wanted, who), tv_states[i], opponent))
        if len(raw) > 1:
            self._keep_order(raw, tv_states, ev_state)
        return raw

    def _governed(self, u: tuple[float, float], tv: State, opponent: OvertakeConfig) -> tuple[float, float]:
        """Clip to the bounds, keep on the road, no reversing, the top speed (inputs not from a
        built-in behaviour)."""
        (ux_lo, uy_lo), (ux_hi, uy_hi) = opponent.tv_u_min, opponent.tv_u_max
        ux, uy = clip(u[0], ux_lo, ux_hi), clip(u[1], uy_lo, uy_hi)
        x, vx = tv[0], tv[1]
        if self.road is None:
            limit, top = opponent.d_max, opponent.tv_reference_speed
        else:  # the grip-limited profile caps it too (the TV's own braking for corners)
            limit, top = (
                self.road.tv_half_width(x),
                smaller(opponent.tv_reference_speed, self.road.tv_speed(x)),
            )
        uy = keep_on_road(tv, uy, uy_lo, uy_hi, limit, self.dt)
        return no_reverse(vx, top_speed(vx, ux, top, ux_lo, self.dt), self.dt), uy

    def _keep_order(
        self, inputs: list[tuple[float, float]], tv_states: Sequence[State], ev_state: State
    ) -> None:
        kappa = None if self.road is None else self.road.kappa
        ahead: State | None = None
        front = -1
        s, d, _, v = ev_state
        dv = self.ev_brake * self.dt  # the EV's hardest braking over the step: its worst next state
        ev_worst = (
            s + self.dt * (v - 0.5 * dv) if v > dv else s + 0.5 * v * v / self.ev_brake,
            larger(v - dv, 0.0),
            d,
            0.0,
        )
        for i in self.order:
            ux, uy = inputs[i]
            x, vx, y, vy = tv_states[i]
            in_ev_lane = x < s and abs(y - d) < self.lane  # behind the EV, in its lane
            leaders = [(ev_worst, self.ev_brake)] if in_ev_lane else []
            if ahead is not None:
                leaders.append((ahead, self.brakes[front]))
            lo = self.configs[i].tv_u_min[0]
            for leader, leader_brake in leaders:
                ux = keep_order(
                    tv_states[i], ux, leader, self.brakes[i], leader_brake, self.gap_min, lo, self.dt, kappa
                )
            inputs[i] = (ux, uy)
            ahead, front = tv_advance(x, vx, y, vy, ux, uy, self.dt), i


def checked_input(value: object, who: str) -> tuple[float, float]:
    """``(ux, uy)`` from a policy's or agent's output: two finite numbers, else ``ValueError`` naming ``who``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{who} must be numeric [ux, uy], got {value!r}") from exc
    if arr.size != 2:
        raise ValueError(f"{who} must be two numbers [ux, uy], got shape {arr.shape}")
    arr = arr.reshape(2)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} must be finite, got {arr.tolist()}")
    return float(arr[0]), float(arr[1])
