"""Target-vehicle (TV) behaviours: each chooses the TV's reference, the paper's feedback tracks it.

Every behaviour produces ``xi_ref = [x, vx_ref, y_ref, 0]`` each step; the TV input is then
``u = clip(K (xi - xi_ref), u_min, u_max)``. ``x_ref`` is the TV's own ``x``, so the
longitudinal position is never tracked. All behaviours keep ``y_ref`` inside
``±tv_y_limit`` (the road limit minus ``tv_road_margin``).

That alone does not keep the TV on the road: the feedback is saturated (``|uy| <= 0.4``), so a
far reference builds up a lateral speed it cannot brake in time (a 9 m reference step
overshoots by 2 m, past the road edge). A *reference governor* therefore checks every new
reference: it predicts the TV's own closed loop holding it (with the behaviour's ratchet) and
accepts it only if the TV's centre stays within ``|y| <= road_width/2 - veh_width/2``;
otherwise it uses the furthest safe value between the last (safe) reference and the new one.
Away from the road edges it never intervenes, so the blockers behave exactly as described.

:data:`BEHAVIORS` is the registry of ``tv_behavior`` names (the config validates against it);
each class's docstring says what that TV does (``python -m gp_overtake_env.docs behaviors``
prints them as a table).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from gp_overtake_env.dynamics import tv_feedback
from gp_overtake_env.scalars import clip, larger, smaller

if TYPE_CHECKING:  # config imports this module for BEHAVIORS
    from gp_overtake_env.circuit import CircuitRoad
    from gp_overtake_env.config import OvertakeConfig

_PREDICTION_STEPS = 150
"""Horizon of the governor's prediction [steps]."""
_BISECTIONS = 12
"""Bisections when a reference is unsafe (resolution ``|target - safe| / 4096``)."""
_SETTLED_SPEED = 0.01
"""Lateral speed [m/s] towards the reference below which the prediction stops."""
_TABLE_DE, _TABLE_DV, _TABLE_VMAX, _TABLE_MARGIN = 0.05, 0.05, 3.0, 0.1
"""Overshoot table: lead and speed resolution, largest speed, and the safety margin added to it [SI]."""


def _clip(value: float, limit: float) -> float:
    """``min(max(value, -limit), limit)``."""
    return clip(value, -limit, limit)


@functools.lru_cache(maxsize=32)
def _overshoot_table(
    k_y: float, k_vy: float, u_lo: float, u_hi: float, dt: float, e_max: float
) -> tuple[list[list[float]], list[list[float]]]:
    """How far the TV's lateral loop carries it past a held reference, and back behind its start.

    Entry ``[i][j]`` starts ``i * _TABLE_DE`` behind the reference with speed
    ``j * _TABLE_DV - _TABLE_VMAX`` towards it; the reference ratchets to the TV's own ``y``
    once passed (the blockers' law; a plain held reference overshoots less, it pulls back).
    Returns ``(past, back)``: the largest excursion beyond the reference and the largest one
    behind the start (moving away at first). Built once per gain set with numpy.
    """
    lead = np.arange(0.0, e_max + 2.0 * _TABLE_DE, _TABLE_DE)
    speed = np.arange(-_TABLE_VMAX, _TABLE_VMAX + 2.0 * _TABLE_DV, _TABLE_DV)
    start, v = (a.copy() for a in np.meshgrid(-lead, speed, indexing="ij"))  # y - ref, vy
    p, ref = start.copy(), np.zeros_like(start)
    past, low = np.maximum(p, 0.0), p.copy()
    half = 0.5 * dt * dt
    for _ in range(_PREDICTION_STEPS):
        u = np.clip(k_y * (p - ref) + k_vy * v, u_lo, u_hi)
        p = p + dt * v + half * u
        v = v + dt * u
        np.maximum(ref, p, out=ref)
        np.maximum(past, p, out=past)
        np.minimum(low, p, out=low)
    return past.tolist(), (start - low).tolist()


class LateralGovernor:
    """Reference governor: keeps the TV's centre on the road (``|y| <= d_max``), see the module doc.

    :meth:`__call__` accepts a new lateral reference if the TV, holding it, stays on the road;
    otherwise it returns the furthest safe value (bisection) between a known-safe reference and
    the new one. "Stays on the road" is a look-up in a precomputed table of the lateral loop's
    overshoot (with a margin); for states outside the table (moving away from the reference,
    very fast, or gains that couple the lateral loop to the speed error) an exact prediction
    of the TV's saturated closed loop.
    """

    def __init__(self, config: OvertakeConfig, vx_ref: float) -> None:
        k = config.tv_gain
        self.kx = (k[0][1], k[0][2], k[0][3])
        self.ky = (k[1][1], k[1][2], k[1][3])
        self.u_lo, self.u_hi = config.tv_u_min, config.tv_u_max
        self.dt, self.limit, self.vx_ref = config.dt, config.d_max, vx_ref
        e_max = 2.0 * config.d_max
        uy_lo, uy_hi = config.tv_u_min[1], config.tv_u_max[1]
        # The table holds when the lateral loop ignores the longitudinal speed error.
        self.tables = (
            (k[1][2], k[1][3], uy_lo, uy_hi, config.dt, e_max),  # moving left
            (k[1][2], k[1][3], -uy_hi, -uy_lo, config.dt, e_max),  # moving right (mirrored)
        )
        self.e_max = e_max
        # The two tables of `tables`, fetched on first use: the lru cache's key, six floats,
        # costs more to hash on every look-up than the look-up itself.
        self._overshoot: list[tuple[list[list[float]], list[list[float]]] | None] = [None, None]

    def __call__(self, target: float, safe: float, tv_state: tuple[float, ...], ratchet: int) -> float:
        """``target`` if holding it keeps the TV on the road, else the furthest safe value towards it.

        ``safe`` is a reference known to be safe (the previous one, continued by the ratchet);
        ``ratchet`` is the committed direction (+1/-1) or 0 for a plain held reference.
        """
        if target == safe or self.is_safe(target, tv_state, ratchet):
            return target
        lo, hi = safe, target
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if self.is_safe(mid, tv_state, ratchet):
                lo = mid
            else:
                hi = mid
        return lo

    def is_safe(self, ref: float, tv_state: tuple[float, ...], ratchet: int) -> bool:
        """Does the TV stay on the road holding ``ref``? The table's answer, or else the exact one."""
        verdict = self.table_verdict(ref, tv_state)
        return self.stays_on_road(ref, tv_state, ratchet) if verdict is None else verdict

    def table_verdict(self, ref: float, tv_state: tuple[float, ...]) -> bool | None:
        """Table look-up (cheap): safe with a margin? ``None`` if the state is outside the table."""
        _, vx, y, vy = tv_state
        if self.ky[0] != 0.0 and vx != self.vx_ref:
            return None
        way = 1.0 if ref > y or (ref == y and vy >= 0.0) else -1.0
        lead, speed = (ref - y) * way, vy * way
        if abs(speed) >= _TABLE_VMAX or lead >= self.e_max:
            return None
        side = 0 if way > 0.0 else 1
        tables = self._overshoot[side]
        if tables is None:
            tables = self._overshoot[side] = _overshoot_table(*self.tables[side])
        past, back = tables
        # The worst of the four corners of the table cell around (lead, speed).
        i, j = int(lead / _TABLE_DE), int((speed + _TABLE_VMAX) / _TABLE_DV)
        row, below = past[i], past[i + 1]
        over = larger(larger(larger(row[j], row[j + 1]), below[j]), below[j + 1])
        row, below = back[i], back[i + 1]
        under = larger(larger(larger(row[j], row[j + 1]), below[j]), below[j + 1])
        return (
            ref * way + over + _TABLE_MARGIN <= self.limit and y * way - under - _TABLE_MARGIN >= -self.limit
        )

    def stays_on_road(self, ref: float, tv_state: tuple[float, ...], ratchet: int) -> bool:
        """Exact prediction of the TV holding ``ref`` (ratcheting to its own ``y`` if ``ratchet``)."""
        kx_v, kx_y, kx_vy = self.kx
        ky_v, ky_y, ky_vy = self.ky
        (ux_lo, uy_lo), (ux_hi, uy_hi) = self.u_lo, self.u_hi
        dt, limit, vx_ref = self.dt, self.limit, self.vx_ref
        half = 0.5 * dt * dt
        _, vx, y, vy = tv_state
        way = 1.0 if ref > y else -1.0 if ref < y else (1.0 if vy > 0.0 else -1.0 if vy < 0.0 else 0.0)
        if way == 0.0:
            return abs(y) <= limit  # at rest on its reference
        for _ in range(_PREDICTION_STEPS):
            if ratchet > 0 and y > ref or ratchet < 0 and y < ref:
                ref = y
            ev, ey = vx - vx_ref, y - ref
            ux = clip(kx_v * ev + kx_y * ey + kx_vy * vy, ux_lo, ux_hi)
            uy = clip(ky_v * ev + ky_y * ey + ky_vy * vy, uy_lo, uy_hi)
            y += dt * vy + half * uy
            vy += dt * uy
            vx += dt * ux
            if abs(y) > limit:
                return False
            # Past the reference and (nearly) stopped in the direction of travel: the first
            # overshoot is the largest excursion; what is left to drift is below |vy| * 1 s.
            if (y - ref) * way >= 0.0 and vy * way <= _SETTLED_SPEED:
                return abs(y) + abs(vy) <= limit
        return True


class TVBehavior:
    """Base class: subclasses implement :meth:`lateral_reference`."""

    def __init__(self, config: OvertakeConfig, road: CircuitRoad | None = None) -> None:
        self.config = config
        self.road = road
        self.top_speed = config.tv_reference_speed
        self.vx_ref = config.tv_reference_speed
        self.y_limit = config.tv_y_limit
        self.d_max = config.d_max
        self.governed = LateralGovernor(config, self.vx_ref)
        # Read every step: looked up once (the config is frozen; d_max and tv_y_limit are properties).
        self._road_margin = config.tv_road_margin
        self._gain, self._dt = config.tv_gain, config.dt
        self._u_min, self._u_max = config.tv_u_min, config.tv_u_max
        self.line = 0.0
        self.y_ref = 0.0
        self.step_count = 0
        self.passed = False

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        """Start of an episode (states as ``[x, vx, y, vy]`` and ``[s, d, phi, v]``)."""
        self.follow_road(tv_state[0], tv_state[1])
        self.line = _clip(tv_state[2], self.y_limit)  # the line it holds when not blocking
        self.y_ref = self.line
        self.step_count = 0
        self.passed = False

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        raise NotImplementedError

    def follow_road(self, x: float, vx: float) -> None:
        """On a circuit: the speed reference and lateral limits of the stretch at ``x`` (speed ``vx``).

        The speed is the grip-limited profile (capped by the configured reference speed), the
        lateral limit the narrowest half width just ahead (:class:`~gp_overtake_env.circuit.CircuitRoad`);
        the behaviours then act on the lateral offset exactly as on the straight road.
        """
        road = self.road
        if road is None:
            return
        # The speed loop lags a braking ramp by ~a_brake / |K_vx| (11 m/s); control() adds a
        # feed-forward of the profile along the next step, so the reference is the profile here.
        speed, half_width = road.tv_limits(x)
        self.vx_ref = vx_ref = smaller(self.top_speed, speed)
        self.d_max = half_width
        self.y_limit = larger(half_width - self._road_margin, 0.0)
        self.governed.vx_ref, self.governed.limit = vx_ref, half_width

    def control(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> tuple[float, float]:
        """The TV input ``[ux, uy]`` for this step (also advances the behaviour's memory)."""
        self.follow_road(tv_state[0], tv_state[1])
        self.y_ref = y_ref = self.lateral_reference(ev_state, tv_state)
        self.step_count += 1
        x, vx = tv_state[0], tv_state[1]
        u_min, u_max = self._u_min, self._u_max
        ux, uy = tv_feedback(tv_state, (x, self.vx_ref, y_ref, 0.0), self._gain, u_min, u_max)
        road = self.road
        if road is not None:
            # Feed-forward of the profile over the coming step: with the P loop alone the TV
            # lags a 6 m/s² braking ramp by 6 / 0.55 = 11 m/s and corners far above its grip.
            dt = self._dt
            ahead = smaller(self.top_speed, road.tv_speed(x + vx * dt))
            ux = clip(ux + (ahead - self.vx_ref) / dt, u_min[0], u_max[0])
        return ux, uy


class PaperBlocker(TVBehavior):
    """The paper's blocker: while the EV is behind (``s < x``) it sets ``y_ref`` to the
    EV's ``d``. The first time its reference leaves its line (by ``tv_commit_threshold``) it
    commits to that side; from then on ``y_ref`` only moves further that way and never lies
    behind the TV's own ``y`` (a ratchet: it never swings back). Once passed (``s >= x``) it
    drives straight: ``y_ref`` is its own ``y``, so only its lateral speed is damped.
    """

    def __init__(self, config: OvertakeConfig, road: CircuitRoad | None = None) -> None:
        super().__init__(config, road)
        self.direction = 0  # 0: not yet committed, +1: left, -1: right
        self.switches = 0
        self.max_switches = 0

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.direction = 0
        self.switches = 0

    def observed_ev_d(self, ev_state: tuple[float, ...]) -> float:
        return ev_state[1]

    def blocking_active(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> bool:
        return True

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        ev_d = self.observed_ev_d(ev_state)
        y = tv_state[2]
        if self.passed or ev_state[0] >= tv_state[0]:
            self.passed = True
            return _clip(y, self.d_max)  # drive straight: only damp the lateral speed
        if not self.blocking_active(ev_state, tv_state):
            return self.y_ref
        wanted = _clip(ev_d, self.y_limit)
        threshold = self.config.tv_commit_threshold
        if self.direction == 0:
            if abs(wanted - y) <= threshold:
                return self.y_ref
            self.direction = 1 if wanted > y else -1
        elif (wanted - y) * self.direction < -threshold and self.switches < self.max_switches:
            # The EV is now on the other side of the TV: change the blocking side.
            self.direction = -self.direction
            self.switches += 1
        # The ratchet: never back towards the other side, neither of the last reference nor
        # of the TV's own position (the saturated feedback overshoots; following it back
        # would be a swing back). Past the reference limit it may only hold its own y.
        bound = larger(self.y_limit, smaller(abs(y), self.d_max))
        if self.direction > 0:
            hold = _clip(larger(self.y_ref, y), bound)
            ref = larger(hold, wanted)
        else:
            hold = _clip(smaller(self.y_ref, y), bound)
            ref = smaller(hold, wanted)
        return self.governed(ref, hold, tv_state, self.direction)


class MultiBlocker(PaperBlocker):
    """Like the paper blocker, but reacts to the EV's ``d`` of ``tv_reaction_delay`` steps ago
    and may change its side up to ``tv_max_switches`` times: it switches when that ``d`` lies
    on the other side of its own ``y`` (by ``tv_commit_threshold``) than the side it is
    committed to.
    """

    def __init__(self, config: OvertakeConfig, road: CircuitRoad | None = None) -> None:
        super().__init__(config, road)
        self.max_switches = config.tv_max_switches
        self.ev_d_history: deque[float] = deque(maxlen=config.tv_reaction_delay + 1)

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.ev_d_history.clear()

    def observed_ev_d(self, ev_state: tuple[float, ...]) -> float:
        self.ev_d_history.append(ev_state[1])
        return self.ev_d_history[0]  # the oldest kept: tv_reaction_delay steps ago


class LateBlocker(PaperBlocker):
    """Holds its line until the gap ``x - s`` drops below ``tv_block_gap``, then blocks like the
    paper blocker.
    """

    def __init__(self, config: OvertakeConfig, road: CircuitRoad | None = None) -> None:
        super().__init__(config, road)
        self.active = False

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.active = False

    def blocking_active(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> bool:
        self.active = self.active or (tv_state[0] - ev_state[0] < self.config.tv_block_gap)
        return self.active


class CircuitBlocker(MultiBlocker):
    """On a circuit: the multi-blocker (delayed reaction, ``tv_max_switches`` side changes), which
    also defends the inside line: while the EV is behind and a corner lies within
    ``tv_corner_lookahead`` m, it blocks the corner's inside edge instead of the EV's ``d`` (the
    side an attacker would dive into under braking). On the straight road it is the multi-blocker.
    """

    def observed_ev_d(self, ev_state: tuple[float, ...]) -> float:
        delayed = super().observed_ev_d(ev_state)
        road = self.road
        if road is None:
            return delayed
        corner = road.corner_ahead(self.tv_x)
        if corner == 0.0:
            return delayed
        return math.copysign(self.y_limit, corner)  # κ > 0 turns left: the inside is on the left

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        self.tv_x = tv_state[0]
        return super().lateral_reference(ev_state, tv_state)

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.tv_x = tv_state[0]


class Weaver(TVBehavior):
    """Ignores the EV: ``y_ref`` is a sinusoid (amplitude ``tv_weave_amplitude``, period
    ``tv_weave_period``, phase ``tv_weave_phase``) about its start line.

    Following it takes a peak lateral acceleration of ``amplitude * (2 pi / period)^2``; above
    the TV's input limit ``tv_u_max[1]`` it cannot keep up. The ``weaver`` preset draws only
    weaves within the limit.
    """

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        amplitude = min(self.config.tv_weave_amplitude, self.y_limit)
        self.amplitude = amplitude
        self.centre = _clip(tv_state[2], self.y_limit - amplitude)

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        cfg = self.config
        t = self.step_count * cfg.dt
        phase = 2.0 * math.pi * t / cfg.tv_weave_period + cfg.tv_weave_phase
        return self.governed(self.centre + self.amplitude * math.sin(phase), self.y_ref, tv_state, 0)


class Passive(TVBehavior):
    """Holds its initial line and speed."""

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        return self.y_ref


BEHAVIORS: dict[str, type[TVBehavior]] = {  # the one list of tv_behavior names
    "paper_blocker": PaperBlocker,
    "multi_blocker": MultiBlocker,
    "late_blocker": LateBlocker,
    "weaver": Weaver,
    "passive": Passive,
    "circuit_blocker": CircuitBlocker,
}


def make_behavior(config: OvertakeConfig, road: CircuitRoad | None = None) -> TVBehavior:
    """The behaviour named by ``config.tv_behavior``, on the circuit ``road`` if given."""
    return BEHAVIORS[config.tv_behavior](config, road)
