"""The straight road as a :class:`Track`: ``κ ≡ 0``, constant widths, world = Frenet exactly.

Matches the env's current road (``OvertakeConfig.road_width = 12`` m, centre line ``d = 0``,
edges at ``±6`` m). The road is open (``closed = False``) and unbounded: every method accepts
any ``s``; ``length`` is only a nominal extent for the lookup grid (:meth:`grip_speed_limit`,
:attr:`s_grid`). ``to_world(s, d, φ) == (s, d, φ)`` and ``to_frenet(X, Y) == (X, Y)`` bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gp_overtake_env.tracks.track import FloatArray, Track, _out


class StraightTrack(Track):
    """A straight, open road along the world X axis (see the module docstring)."""

    closed = False

    def __init__(
        self,
        width_left: float = 6.0,
        width_right: float = 6.0,
        length: float = 1.0e4,
        ds: float = 0.5,
        name: str = "straight",
    ) -> None:
        if not (width_left > 0 and width_right > 0 and length > 0 and ds > 0):
            raise ValueError("straight track: widths, length and ds must be > 0")
        self.name = name
        self.length = float(length)
        self.ds = float(ds)
        self._w_left = float(width_left)
        self._w_right = float(width_right)
        self._n = int(round(self.length / self.ds)) + 1

    @property
    def s_grid(self) -> FloatArray:
        """Nominal grid ``0, ds, …, length`` [m]."""
        return np.arange(self._n, dtype=np.float64) * self.ds

    @property
    def max_curvature(self) -> float:
        return 0.0

    @property
    def min_width(self) -> float:
        return self._w_left + self._w_right

    @property
    def total_turn(self) -> float:
        return 0.0

    def wrap(self, s: float) -> float:
        """The identity: the straight road is open."""
        return s

    def _const(self, value: float, s: Any) -> Any:
        return _out(np.full(np.shape(s), value), s)

    def curvature(self, s: float | ArrayLike) -> Any:
        return self._const(0.0, s)

    def width_left(self, s: float | ArrayLike) -> Any:
        return self._const(self._w_left, s)

    def width_right(self, s: float | ArrayLike) -> Any:
        return self._const(self._w_right, s)

    def kappa_at(self, s: float) -> float:
        return 0.0

    def kappa_table(self) -> None:
        return None  # kappa_at is the closed form 0.0, no look-up

    def widths_at(self, s: float) -> tuple[float, float]:
        return self._w_left, self._w_right

    def curvature_preview(self, s: float, count: int, spacing: float) -> FloatArray:
        return np.zeros(count)

    def grip_speed_limit(self, a_lat_max: float, v_max: float) -> FloatArray:
        return np.full(self._n, float(v_max))

    def heading(self, s: float | ArrayLike) -> Any:
        return self._const(0.0, s)

    def position(self, s: float | ArrayLike) -> FloatArray:
        s_arr = np.asarray(s, dtype=np.float64)
        return np.stack([s_arr, np.zeros_like(s_arr)], axis=-1)

    def to_world(
        self, s: float | ArrayLike, d: float | ArrayLike, phi: float | ArrayLike = 0.0
    ) -> tuple[Any, Any, Any]:
        """``(s, d, φ)`` unchanged (scalars stay scalars, arrays are broadcast copies)."""
        if np.ndim(s) == 0 and np.ndim(d) == 0 and np.ndim(phi) == 0:
            return s, d, phi
        a, b, c = np.broadcast_arrays(np.asarray(s), np.asarray(d), np.asarray(phi))
        return a.copy(), b.copy(), c.copy()

    def to_frenet(
        self,
        X: float | ArrayLike,
        Y: float | ArrayLike,
        s_hint: float | ArrayLike | None = None,
        window: float = 30.0,
    ) -> tuple[Any, Any]:
        """``(X, Y)`` unchanged: world and Frenet frames coincide."""
        if np.ndim(X) == 0 and np.ndim(Y) == 0:
            return X, Y
        a, b = np.broadcast_arrays(np.asarray(X), np.asarray(Y))
        return a.copy(), b.copy()
