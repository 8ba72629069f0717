"""The env's view of a circuit: everything ``step()`` asks of the track, as fast scalar look-ups.

:class:`CircuitRoad` is built once per (track, TV grip, vehicle width) and cached. It answers,
in pure Python on floats (the env's hot path):

* ``kappa(s)``: the centre line's curvature (for the Frenet EV model, :mod:`gp_overtake_env.frenet`);
* ``ev_limits(s)``: the admissible offsets ``(d_lo, d_hi)`` of a vehicle centre at ``s``,
  ``(-(w_right - w/2), w_left - w/2)`` (``w`` the vehicle width);
* ``tv_speed(x)``: the TV's grip-limited speed reference, ``<= sqrt(tv_a_lat_max / |κ|)`` with
  braking at ``tv_a_brake`` ahead of corners (a forward/backward pass over the lap);
* ``tv_half_width(x)``: the TV's symmetric lateral limit, the narrowest half width (the smaller
  side) over the next ``_TV_WIDTH_WINDOW`` m, so that a reference it accepts now stays on the
  road while it settles;
* ``corner_ahead(x)``: the signed curvature of the sharpest point within
  ``tv_corner_lookahead`` m ahead (the ``circuit_blocker`` defends the inside of it);
* ``ev_pose_world`` / ``tv_pose_world``: poses in world coordinates, for the collision check:
  a rectangle in ``(s, d)`` is not a rectangle on a curve, so on a circuit the cars' bodies are
  compared where they really are.

Arc lengths are unwrapped in the env (``s`` grows lap after lap); every look-up wraps.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gp_overtake_env.dynamics import wrap_angle
from gp_overtake_env.frenet import ev_advance_frenet, ev_advance_tabulated, grip_speed_profile, periodic_lerp
from gp_overtake_env.geometry import rectangles_overlap, swept_rectangles_overlap
from gp_overtake_env.scalars import larger, smaller

if TYPE_CHECKING:  # the track data are loaded only for a circuit
    from gp_overtake_env.config import OvertakeConfig
    from gp_overtake_env.tracks import Track
    from gp_overtake_env.tracks.track import CurvatureTable

NEAR = 3.0
"""On a circuit the bodies are compared in world coordinates only when the cars are within
``NEAR`` car lengths of arc length (or passed each other within the step): a body at offset
``d`` in a corner of curvature ``κ`` spans ``1 / (1 - κ d)`` times its length in arc length."""
_TV_WIDTH_WINDOW = 600.0
"""Look-ahead [m] of the TV's lateral limit: the lap it covers while a lateral manoeuvre its
governor accepts settles (a full-width side change at ``|uy| <= 0.4`` takes ~10 s, at up to
~55 m/s), so that a reference accepted against the limit stays on the road."""
_TV_TOP_SPEED = 150.0
"""[m/s] The cap of the TV's speed table (above any configured TV speed)."""
_MIN_DENOMINATOR = 0.05
"""Floor of ``1 - κ d`` in :func:`bodies_collide`'s "far apart" shortcut (at most 20 x ``NEAR``)."""
_CORNER_CURVATURE = 1.0 / 150.0
"""A stretch counts as a corner for the blocker when ``|κ|`` exceeds this [1/m]."""


def _window_reduce(values: np.ndarray, window: int, fn: np.ufunc) -> np.ndarray:
    """``fn`` over ``values[i : i + window]`` for every ``i``, periodic (a lap)."""
    extended = np.resize(values, len(values) + window + 1)  # periodic, also for a window > lap
    view = np.lib.stride_tricks.sliding_window_view(extended, window + 1)[: len(values)]
    return fn.reduce(view, axis=1)


@dataclass(frozen=True)
class CircuitRoad:
    """The look-up tables of one circuit for ``step()`` (see the module doc)."""

    track: Track
    ds: float
    length: float
    veh_half_width: float
    max_kappa: float
    tv_speed_table: list[float]
    tv_half_width_table: list[float]
    corner_table: list[float]
    kappa_table: CurvatureTable | None = field(default=None, repr=False)
    """``track.kappa_table()``: the curvature look-up :meth:`ev_advance` writes out."""

    @classmethod
    def build(
        cls,
        track_name: str,
        veh_width: float,
        tv_a_lat_max: float,
        tv_a_brake: float,
        corner_lookahead: float,
    ) -> CircuitRoad:
        """The tables for a track (cached: the same arguments give the same object).

        The TV's profile is built up to ``_TV_TOP_SPEED``; each TV caps it at its own reference
        speed (so one table serves every drawn TV speed).
        """
        return _build(track_name, veh_width, tv_a_lat_max, tv_a_brake, corner_lookahead)

    def _index(self, s: float) -> tuple[int, float]:
        u = (s % self.length) / self.ds
        i = int(u)
        return i, u - i

    def kappa(self, s: float) -> float:
        """``κ(s)`` [1/m], positive turning left."""
        return self.track.kappa_at(s)

    def ev_advance(
        self,
        s: float,
        d: float,
        phi: float,
        v: float,
        a: float,
        delta: float,
        dt: float,
        substeps: int,
        l_f: float,
        l_r: float,
    ) -> tuple[float, float, float, float]:
        """The EV's ``(s, d, phi, v)`` after ``dt``: :func:`~gp_overtake_env.frenet.ev_advance_frenet`
        with ``kappa = self.kappa``, through the faster, bit-identical ``ev_advance_tabulated``."""
        table = self.kappa_table
        if table is None:
            return ev_advance_frenet(s, d, phi, v, a, delta, dt, substeps, l_f, l_r, self.track.kappa_at)
        return ev_advance_tabulated(s, d, phi, v, a, delta, dt, substeps, l_f, l_r, table)

    def ev_limits(self, s: float) -> tuple[float, float]:
        """``(d_lo, d_hi)``: the offsets a vehicle centre may take at ``s`` and stay on the road."""
        w_left, w_right = self.track.widths_at(s)
        half = self.veh_half_width
        return -(w_right - half), w_left - half

    def tv_speed(self, x: float) -> float:
        """The TV's grip-limited speed reference at ``x`` [m/s]."""
        return periodic_lerp(self.tv_speed_table, self.ds, self.length, x)

    def tv_half_width(self, x: float) -> float:
        """The TV's symmetric lateral limit at ``x``: narrowest smaller side over the window ahead."""
        i, _ = self._index(x)
        return self.tv_half_width_table[i % len(self.tv_half_width_table)]

    def tv_limits(self, x: float) -> tuple[float, float]:
        """``(tv_speed(x), tv_half_width(x))``, bit for bit, sharing the look-up's index (the TV's
        behaviour asks for both every step)."""
        u = (x % self.length) / self.ds  # as _index and periodic_lerp compute it
        i = int(u)
        speeds, half_widths = self.tv_speed_table, self.tv_half_width_table
        n = len(speeds)
        low = speeds[i % n]
        return low + (u - i) * (speeds[(i + 1) % n] - low), half_widths[i % len(half_widths)]

    def corner_ahead(self, x: float) -> float:
        """Signed ``κ`` of the sharpest corner within the look-ahead (0 if none is sharp enough)."""
        corners = self.corner_table
        return corners[int((x % self.length) / self.ds) % len(corners)]  # _index(x)'s i, written out

    def ev_pose_world(self, s: float, d: float, phi: float) -> tuple[float, float, float]:
        """World ``(X, Y, ψ)`` of an EV pose."""
        x_w, y_w, psi = self.track.to_world(s, d, phi)
        return float(x_w), float(y_w), float(psi)

    def tv_pose_world(self, tv_state: tuple[float, float, float, float]) -> tuple[float, float, float]:
        """World ``(X, Y, ψ)`` of the TV; its heading is that of its velocity (as on the straight road),
        ``vx`` being its speed along the centre line, so ``(1 - κ y) vx`` along its own path."""
        x, vx, y, vy = tv_state
        along = vx * (1.0 - self.kappa(x) * y)
        phi = math.atan2(vy, along) if (along != 0.0 or vy != 0.0) else 0.0
        return self.ev_pose_world(x, y, phi)

    def bodies_overlap(
        self, ev_pose: tuple[float, ...], tv_state: tuple[float, ...], length: float, width: float
    ) -> bool:
        """Do the bodies of an EV pose ``(s, d, φ)`` and a TV state ``(x, vx, y, vy)`` overlap
        in world coordinates?"""
        ev = self.ev_pose_world(ev_pose[0], ev_pose[1], ev_pose[2])
        tv = self.tv_pose_world((tv_state[0], tv_state[1], tv_state[2], tv_state[3]))
        return rectangles_overlap(ev, tv, length, width)


@functools.lru_cache(maxsize=32)
def _build(
    track_name: str,
    veh_width: float,
    tv_a_lat_max: float,
    tv_a_brake: float,
    corner_lookahead: float,
) -> CircuitRoad:
    from gp_overtake_env.tracks import load

    track = load(track_name)
    s_grid = track.s_grid
    kappa = np.asarray(track.curvature(s_grid), dtype=float)
    speed = grip_speed_profile(
        kappa, track.ds, tv_a_lat_max, tv_a_brake, 2.0 * tv_a_brake, _TV_TOP_SPEED, closed=True
    )
    w_left = np.asarray(track.width_left(s_grid), dtype=float)
    w_right = np.asarray(track.width_right(s_grid), dtype=float)
    half = np.minimum(w_left, w_right) - veh_width / 2.0
    half_window = _window_reduce(half, max(int(_TV_WIDTH_WINDOW / track.ds), 1), np.minimum)
    # The sharpest corner ahead: the signed κ where |κ| peaks over the look-ahead window.
    window = max(int(corner_lookahead / track.ds), 1)
    extended = np.resize(kappa, len(kappa) + window + 1)
    view = np.lib.stride_tricks.sliding_window_view(extended, window + 1)[: len(kappa)]
    peak = view[np.arange(len(kappa)), np.argmax(np.abs(view), axis=1)]
    corner = np.where(np.abs(peak) >= _CORNER_CURVATURE, peak, 0.0)
    return CircuitRoad(
        track=track,
        ds=track.ds,
        length=track.length,
        veh_half_width=veh_width / 2.0,
        max_kappa=track.max_curvature,
        tv_speed_table=speed.tolist(),
        tv_half_width_table=np.maximum(half_window, 0.0).tolist(),
        corner_table=corner.tolist(),
        kappa_table=track.kappa_table(),
    )


@functools.lru_cache(maxsize=64)
def car_speed_profile(
    track_name: str, a_lat_max: float, a_brake: float, a_accel: float, v_max: float
) -> tuple[Track, np.ndarray]:
    """The track (loaded once per name or path) and the grip-limited speed profile at its grid
    points of a car with this grip, braking, acceleration and top speed
    (:func:`~gp_overtake_env.frenet.grip_speed_profile` on the closed lap; ``a_lat_max = inf``:
    no grip limit). Shared by the RL road features and the lap-time reference."""
    from gp_overtake_env.tracks import load

    track = load(track_name)
    kappa = np.asarray(track.curvature(track.s_grid), dtype=float)
    return track, grip_speed_profile(kappa, track.ds, a_lat_max, a_brake, a_accel, v_max, closed=True)


def circuit_road(config: OvertakeConfig) -> CircuitRoad | None:
    """The :class:`CircuitRoad` of a config on a circuit; ``None`` on the straight road."""
    if not config.on_circuit:
        return None
    return CircuitRoad.build(
        config.track, config.veh_width, config.tv_a_lat_max, config.tv_a_brake, config.tv_corner_lookahead
    )


State = tuple[float, float, float, float]


def bodies_collide(
    road: CircuitRoad, ev_before: State, ev: State, tv_before: State, tv: State, length: float, width: float
) -> bool:
    """Do the bodies overlap at the end of the step, or swept within it, in world coordinates?"""
    gap_before, gap = ev_before[0] - tv_before[0], ev[0] - tv[0]
    # At offset d an arc length Δs spans (1 - κ d) Δs of road: near the centre of curvature
    # (inside a tight corner) the bodies may touch further apart than NEAR lengths in s.
    widest = larger(larger(larger(abs(ev[1]), abs(tv[2])), abs(ev_before[1])), abs(tv_before[2]))
    near = NEAR * length / larger(1.0 - road.max_kappa * widest, _MIN_DENOMINATOR)
    if smaller(abs(gap_before), abs(gap)) > near and (gap_before > 0.0) == (gap > 0.0):
        return False  # far apart along the lap all step long
    ev_now, tv_now = road.ev_pose_world(*ev[:3]), road.tv_pose_world(tv)
    if rectangles_overlap(ev_now, tv_now, length, width):
        return True
    ev_then, tv_then = road.ev_pose_world(*ev_before[:3]), road.tv_pose_world(tv_before)
    return swept_rectangles_overlap(
        ev_then, _near_heading(ev_then, ev_now), tv_then, _near_heading(tv_then, tv_now), length, width
    )


def _near_heading(
    before: tuple[float, float, float], after: tuple[float, float, float]
) -> tuple[float, float, float]:
    """``after`` with its heading within π of ``before``'s: the world heading is unwrapped along the
    lap and jumps by 2π at the start line, which the swept check would take for a spin."""
    return after[0], after[1], before[2] + wrap_angle(after[2] - before[2])
