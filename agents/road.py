"""The road as an MPC agent knows it: its own car's model on it and where its edges are.

:func:`agent_road` gives the :class:`AgentRoad` of a :class:`~agents.spec.ControllerSpec`
(cached: one per road and car). On the straight road it is the paper's: the bicycle model of
:func:`gp_overtake_env.dynamics.ev_advance` and the bound ``|d| <= d_max``, exactly as before.
On a circuit (``spec.track``) a team knows its track: the Frenet model with curvature
(:func:`gp_overtake_env.frenet.ev_advance_frenet`), the local widths ``w_left(s)``,
``w_right(s)`` and, with a grip limit, the speed profile its car can drive
(:func:`gp_overtake_env.frenet.grip_speed_profile` at the car's own lateral grip, braking and
acceleration). The env's grip limit on the steering is applied in every rollout, as the env does.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from agents.spec import ControllerSpec
from gp_overtake_env.dynamics import ev_advance
from gp_overtake_env.frenet import (
    ev_advance_frenet,
    ev_advance_tabulated,
    grip_speed_profile,
    periodic_lerp,
    steering_limit_for_grip,
)
from gp_overtake_env.frenet_batched import periodic_lerp_batched, steering_limit_for_grip_batched

GRIP_MARGIN = 0.97
"""The speed profile plans with this share of the car's grip (the rest absorbs the linearisation)."""
_FULL_LOCK = 1.5
"""[rad] Steering beyond this is no steering a car has (and tan would blow up)."""
BRAKE_SHARE = 0.8
OPPONENT_GRIP = 0.75
"""The opponent's assumed lateral grip, as a share of the car's own (a prior: the team does not
know the other car; a constant-speed prediction through a corner is the worse guess)."""
OPPONENT_BRAKE = 6.0
"""[m/s²] The opponent's assumed braking ahead of corners."""
"""...and this share of its braking (leaving room to react to the opponent)."""
SHORT_ALONG = 64
"""The ``*_along`` look-ups (a plan's stages at once) take up to this many points one by one with
the scalar look-up (Python floats), more with numpy: below ~50 points a numpy call's overhead
costs more than the scalar arithmetic (measured at a horizon of 10: the grip limit in numpy 27 µs,
one by one 6 µs), as in :meth:`~gp_overtake_env.tracks.track.Track.curvature_preview`."""


class AgentRoad:
    """The agent's road (see the module doc). ``circuit`` tells which kind it is."""

    def __init__(self, spec: ControllerSpec) -> None:
        self.spec = spec
        self.circuit = spec.track != "straight"
        self.d_max = spec.d_max
        self.track = None
        self._speed: list[float] = []
        self._opponent_speed: list[float] = []
        self._dkappa: list[float] = []
        if self.circuit:
            from gp_overtake_env.tracks import load  # lazy: only a circuit needs the data

            track = self.track = load(spec.track)
            kappa = np.asarray(track.curvature(track.s_grid), dtype=float)
            a_lat = math.inf if spec.ev_a_lat_max is None else GRIP_MARGIN * spec.ev_a_lat_max
            if math.isfinite(a_lat):
                self._speed = grip_speed_profile(
                    kappa, track.ds, a_lat, -BRAKE_SHARE * spec.ev_u_min[0], max(spec.ev_u_max[0], 1e-3),
                    max(spec.ev_v_ref, 1e-3), closed=True,
                ).tolist()  # fmt: skip
                # What the car believes of an opponent's corner speeds: a race car with
                # OPPONENT_GRIP of its own grip, braking at OPPONENT_BRAKE (see brake_for_corners).
                # No acceleration limit: how fast it speeds up is the predictor's to learn, the
                # profile only caps it (0.15.0's 10 m/s² limit cut a learned acceleration out of
                # corners short: one-step misses of the 95 % ellipse on circuit seeds 70-73 were
                # 14.5 % with it, 7.8 % without, 7.4 % in 0.15.0).
                self._opponent_speed = grip_speed_profile(
                    kappa, track.ds, OPPONENT_GRIP * float(spec.ev_a_lat_max or 0.0), OPPONENT_BRAKE, math.inf,
                    150.0, closed=True,
                ).tolist()  # fmt: skip
            # dκ/ds by central differences of the table (the QP's linearisation needs it).
            self._dkappa = ((np.roll(kappa, -1) - np.roll(kappa, 1)) / (2.0 * track.ds)).tolist()
            self.d_max = max(
                float(np.max(track.width_left(track.s_grid))), float(np.max(track.width_right(track.s_grid)))
            )
        # The same tables as arrays, for the look-ups along a plan (the `*_along` methods).
        self._speed_array, self._dkappa_array = np.array(self._speed), np.array(self._dkappa)

    # --- the car's own model ---------------------------------------------------------------
    def grip_steering(self, v: float) -> float:
        """The largest ``|delta|`` the env lets through at speed ``v`` (no limit: ``inf``)."""
        spec = self.spec
        lock = max(abs(spec.ev_u_min[1]), abs(spec.ev_u_max[1]))
        return steering_limit_for_grip(v, spec.ev_a_lat_max, spec.l_f, spec.l_r, min(lock, _FULL_LOCK))

    def grip_slope(self, v: float) -> float:
        """``d/dv`` of :meth:`grip_steering` (``<= 0``; 0 where the steering lock binds or without grip).

        ``atan(a L / v^2)`` is convex in ``v``, so its tangent lies below it: a linearised bound
        ``|delta| <= g(v_bar) + g'(v_bar) (v - v_bar)`` never allows more steering than the grip.
        """
        spec = self.spec
        if spec.ev_a_lat_max is None or v <= 0.0:
            return 0.0
        lock = max(abs(spec.ev_u_min[1]), abs(spec.ev_u_max[1]))
        if self.grip_steering(v) >= min(lock, _FULL_LOCK):
            return 0.0
        return float(_tangent_slope(spec.ev_a_lat_max * (spec.l_f + spec.l_r), v))

    def grip_steering_along(self, v: np.ndarray) -> np.ndarray:
        """:meth:`grip_steering` at each of the speeds ``v (N,)`` (see :data:`SHORT_ALONG`)."""
        spec = self.spec
        lock = min(max(abs(spec.ev_u_min[1]), abs(spec.ev_u_max[1])), _FULL_LOCK)
        v = np.asarray(v, dtype=float)
        if v.size > SHORT_ALONG:
            return steering_limit_for_grip_batched(v, spec.ev_a_lat_max, spec.l_f, spec.l_r, lock)
        a_lat, l_f, l_r = spec.ev_a_lat_max, spec.l_f, spec.l_r
        return np.array([steering_limit_for_grip(x, a_lat, l_f, l_r, lock) for x in v.tolist()], dtype=float)

    def grip_slope_along(self, v: np.ndarray, steering: np.ndarray | None = None) -> np.ndarray:
        """:meth:`grip_slope` at each of the speeds ``v (N,)`` (``steering``: their
        :meth:`grip_steering_along`, if already at hand; see :data:`SHORT_ALONG`)."""
        spec = self.spec
        v = np.asarray(v, dtype=float)
        if spec.ev_a_lat_max is None:
            return np.zeros(v.shape)
        lock = min(max(abs(spec.ev_u_min[1]), abs(spec.ev_u_max[1])), _FULL_LOCK)
        steering = np.asarray(self.grip_steering_along(v) if steering is None else steering, dtype=float)
        c = spec.ev_a_lat_max * (spec.l_f + spec.l_r)
        if v.size <= SHORT_ALONG:
            return np.array(
                [
                    0.0 if x <= 0.0 or g >= lock else _tangent_slope(c, x)
                    for x, g in zip(v.tolist(), steering.tolist(), strict=True)
                ],
                dtype=float,
            )
        with np.errstate(all="ignore"):  # at v = 0 (or nearly) the lock binds: 0 there
            slope = _tangent_slope(c, v)
        slope[(v <= 0.0) | (steering >= lock)] = 0.0
        return slope

    def advance(
        self, state: tuple[float, float, float, float], a: float, delta: float, substeps: int
    ) -> tuple[float, float, float, float]:
        """One control period of the car's own model from ``state`` under ``[a, delta]``."""
        spec = self.spec
        if spec.ev_a_lat_max is not None:
            grip = self.grip_steering(state[3])
            delta = min(max(delta, -grip), grip)
        if self.track is None:
            return ev_advance(*state, a, delta, spec.dt, substeps, spec.l_f, spec.l_r)
        table = self.track.kappa_table()
        if table is None:
            return ev_advance_frenet(
                *state, a, delta, spec.dt, substeps, spec.l_f, spec.l_r, self.track.kappa_at
            )
        # the same numbers as with kappa_at, bit for bit, with the look-ups written out (faster)
        return ev_advance_tabulated(*state, a, delta, spec.dt, substeps, spec.l_f, spec.l_r, table)

    def lateral_reach(self, expected: np.ndarray, dt: float) -> np.ndarray:
        """``(N,)`` how far sideways the car can move by steps ``1..N`` along ``expected (N+1, 4)``:
        ``0.5 a_spare t^2`` with the lateral grip the curve leaves, ``a_spare = a_lat - v^2 |κ|``
        (smallest along the plan; unlimited without a grip limit)."""
        n = len(expected) - 1
        if self.spec.ev_a_lat_max is None:
            return np.full(n, np.inf)
        v = expected[:, 3]
        used = v * v * np.abs(self.kappa_along(expected[:, 0]))
        spare = max(self.spec.ev_a_lat_max - float(np.max(used)), 0.0)
        t = dt * np.arange(1, n + 1)
        return 0.5 * spare * t * t

    # --- the road's edges ------------------------------------------------------------------
    def limits(self, s: float) -> tuple[float, float]:
        """``(d_lo, d_hi)``: the offsets of the car's centre that keep it on the road at ``s``."""
        if self.track is None:
            return -self.d_max, self.d_max
        w_left, w_right = self.track.widths_at(s)
        half = 0.5 * self.spec.veh_width
        return -(w_right - half), w_left - half

    def limits_along(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`limits` at each of ``s``, as two arrays."""
        if self.track is None:
            return np.full(len(s), -self.d_max), np.full(len(s), self.d_max)
        half = 0.5 * self.spec.veh_width
        s = np.asarray(s, dtype=float)
        if s.size <= SHORT_ALONG:  # one by one (see SHORT_ALONG): the same numbers
            widths_at = self.track.widths_at
            w = np.array([widths_at(x) for x in s.tolist()], dtype=float).reshape(-1, 2)
            return half - w[:, 1], w[:, 0] - half
        return half - np.asarray(self.track.width_right(s)), np.asarray(self.track.width_left(s)) - half

    def excess(self, states: np.ndarray) -> np.ndarray:
        """``(k,)`` how far each state's centre lies beyond the road edge (``<= 0``: on the road)."""
        d = states[:, 1]
        if self.track is None:
            return np.abs(d) - self.d_max
        lo, hi = self.limits_along(states[:, 0])
        return np.maximum(d - hi, lo - d)

    # --- the circuit's shape ---------------------------------------------------------------
    def kappa(self, s: float) -> float:
        return 0.0 if self.track is None else self.track.kappa_at(s)

    def dkappa(self, s: float) -> float:
        if self.track is None:
            return 0.0
        return periodic_lerp(self._dkappa, self.track.ds, self.track.length, s)

    def speed_limit(self, s: float) -> float:
        """The car's grip-limited speed at ``s`` (``ev_v_ref`` on the straight road or without grip)."""
        if not self._speed or self.track is None:
            return self.spec.ev_v_ref
        return periodic_lerp(self._speed, self.track.ds, self.track.length, s)

    # --- the same along a plan: at each of ``s (N,)`` in one call (see SHORT_ALONG) -----------
    def kappa_along(self, s: np.ndarray) -> np.ndarray:
        """:meth:`kappa` at each of ``s (N,)``."""
        s = np.asarray(s, dtype=float)
        if self.track is None:
            return np.zeros(s.shape)
        if s.size > SHORT_ALONG:
            return np.asarray(self.track.curvature(s), dtype=float)
        kappa_at = self.track.kappa_at
        return np.array([kappa_at(x) for x in s.tolist()], dtype=float)

    def dkappa_along(self, s: np.ndarray) -> np.ndarray:
        """:meth:`dkappa` at each of ``s (N,)``."""
        s = np.asarray(s, dtype=float)
        if self.track is None:
            return np.zeros(s.shape)
        return self._table_along(self._dkappa, self._dkappa_array, s)

    def speed_limit_along(self, s: np.ndarray) -> np.ndarray:
        """:meth:`speed_limit` at each of ``s (N,)``."""
        s = np.asarray(s, dtype=float)
        if not self._speed or self.track is None:
            return np.full(s.shape, float(self.spec.ev_v_ref))
        return self._table_along(self._speed, self._speed_array, s)

    def steering_along(self, s: np.ndarray, kappa: np.ndarray | None = None) -> np.ndarray:
        """:meth:`steering_for` at each of ``s (N,)`` (``kappa``: their :meth:`kappa_along`, if at hand)."""
        kappa = self.kappa_along(s) if kappa is None else kappa
        return np.arctan(kappa * (self.spec.l_f + self.spec.l_r))

    def _table_along(self, table: list[float], array: np.ndarray, s: np.ndarray) -> np.ndarray:
        """:func:`periodic_lerp` of a lap's table (as a list and as an array) at each of ``s``."""
        track = self.track
        assert track is not None
        ds, length = track.ds, track.length
        if s.size > SHORT_ALONG:
            return periodic_lerp_batched(array, ds, length, s)
        return np.array([periodic_lerp(table, ds, length, x) for x in s.tolist()], dtype=float)

    def brake_for_corners(
        self, tv_state: np.ndarray, n: int, dt: float, mean_vx: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(dx, dvx)`` ``(n+1,)``: how a TV that must make the corners ahead departs from a predicted path.

        Its speed follows ``min(vx + a_k dt, max(v_corner(x), vx - OPPONENT_BRAKE dt))`` step by step,
        ``v_corner`` the assumed opponent's grip-limited profile and ``a_k`` the acceleration of the
        predictor's mean speeds ``mean_vx`` (``(n+1,)`` at steps ``0..n``; ``None``: constant speed).
        The offsets are against the predicted path (``mean_vx`` integrated from the same state; zero
        on the straight road or without grip). A predictor that learned the opponent accelerating out
        of a corner keeps predicting it through the braking zone of the next (no predictor knows the
        track): measured ``circuit_melbourne`` 1801227896 of circuit seed 73, a blocker predicted at
        +10 m/s² braked at 5 m/s² with the EV following 3 m behind its bumper.
        """
        dx, dvx = np.zeros(n + 1), np.zeros(n + 1)
        if not self._opponent_speed or self.track is None:
            return dx, dvx
        x, vx = float(tv_state[0]), float(tv_state[1])
        speeds = [vx] * (n + 1) if mean_vx is None else np.asarray(mean_vx, dtype=float).tolist()
        x_path, vx_path = x, vx
        for k in range(1, n + 1):
            x, vx = self._opponent_step(x, vx, dt, vx + (speeds[k] - speeds[k - 1]))
            x_path, vx_path = x_path + 0.5 * dt * (vx_path + speeds[k]), speeds[k]
            dx[k], dvx[k] = x - x_path, vx - vx_path
        return dx, dvx

    def progress_on_profiles(
        self, ev: tuple[float, float], tv: tuple[float, float], steps: int, dt: float
    ) -> np.ndarray:
        """``(steps,)`` how far the car gains on an opponent at each of the next ``steps`` steps,
        both driving their grip-limited profiles from ``ev = (s, v)`` and ``tv = (x, vx)``.

        The car accelerates at full power (``ev_u_max[0]``) up to :meth:`speed_limit` (which brakes
        ahead of corners); the opponent follows the law of :meth:`brake_for_corners` (it brakes for
        the corners ahead at ``OPPONENT_BRAKE``, never speeds up). Into a slow corner both speeds
        fall to the corner's, so the gain stalls there: the closing speed of now is no guide to
        when a pass into a corner completes. Zero gain without a grip-limited profile.
        """
        gain = np.zeros(steps)
        if not self._opponent_speed or self.track is None:
            return gain
        (s, v), (x, vx) = (float(ev[0]), max(float(ev[1]), 0.0)), (float(tv[0]), max(float(tv[1]), 0.0))
        s0, x0, accel = s, x, max(self.spec.ev_u_max[0], 0.0)
        for k in range(steps):
            v_next = min(v + accel * dt, max(self.speed_limit(s), 0.0))
            s += 0.5 * dt * (v + v_next)
            v = v_next
            x, vx = self._opponent_step(x, vx, dt)
            gain[k] = (s - s0) - (x - x0)
        return gain

    def opponent_braking_speeds(self, tv_state: np.ndarray, steps: int, dt: float) -> np.ndarray:
        """``(steps + 1,)`` the speeds of an opponent that brakes for the corners ahead by the law of
        :meth:`progress_on_profiles` (never speeding up) from ``tv_state = [x, vx, ...]``; its speed
        held without a grip-limited profile."""
        x, vx = float(tv_state[0]), max(float(tv_state[1]), 0.0)
        speeds = [vx] * (steps + 1)
        if not self._opponent_speed or self.track is None:
            return np.asarray(speeds)
        for k in range(1, steps + 1):
            x, vx = self._opponent_step(x, vx, dt)
            speeds[k] = vx
        return np.asarray(speeds)

    def _opponent_step(
        self, x: float, vx: float, dt: float, free: float | None = None
    ) -> tuple[float, float]:
        """One step ``(x, vx)`` of the assumed opponent (a circuit's): it brakes at ``OPPONENT_BRAKE``
        towards its grip-limited corner speed ahead and otherwise holds its speed, or takes ``free``
        (the speed it would have by itself) where the corners allow (trapezoidal in ``x``)."""
        track = self.track
        assert track is not None
        cap = periodic_lerp(self._opponent_speed, track.ds, track.length, x)
        vx_next = min(vx if free is None else free, max(cap, vx - OPPONENT_BRAKE * dt))
        return x + 0.5 * dt * (vx + vx_next), vx_next

    def steering_for(self, s: float) -> float:
        """The steering that follows the centre line's curvature at ``s``: ``tan delta = κ (l_f + l_r)``."""
        return math.atan(self.kappa(s) * (self.spec.l_f + self.spec.l_r))


def _tangent_slope(c: Any, v: Any) -> Any:
    """``d/dv atan(c / v^2)`` (:meth:`AgentRoad.grip_slope`'s formula, on floats or arrays)."""
    ratio = c / (v * v)
    return -2.0 * ratio / v / (1.0 + ratio * ratio)


@functools.lru_cache(maxsize=32)
def agent_road(spec: ControllerSpec) -> AgentRoad:
    """The :class:`AgentRoad` of ``spec`` (cached per spec: building a circuit's tables takes ms)."""
    return AgentRoad(spec)
