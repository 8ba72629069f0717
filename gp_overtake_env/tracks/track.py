"""A race track: a centre line parameterised by arc length, its curvature and its widths.

Conventions (SPEC §9): Frenet coordinates ``(s, d, φ)`` with ``s`` the arc length along the
centre line [m], ``d`` the lateral offset, positive to the LEFT [m], ``φ`` the heading relative
to the tangent [rad]; curvature ``κ > 0`` turns left; ``w_left(s), w_right(s) ≥ 0`` are the
distances from the centre line to the left and right edges.

A :class:`Track` holds uniform lookup tables with ``N`` nodes ``s_i = i·ds`` (``ds = length/N``)
of a closed lap: position, heading (unwrapped), curvature and widths. Between nodes

* the centre line is the cubic Hermite curve through the node positions with the node unit
  tangents (C¹; its speed is 1 up to ~1e-5, so ``s`` is the arc length to that accuracy), and
  :meth:`heading`, :meth:`to_world` and :meth:`to_frenet` all use that same curve, so the
  Frenet map and its inverse agree to round-off;
* curvature and widths are linearly interpolated, by :meth:`curvature` (numpy) and by the
  fast scalar :meth:`kappa_at` / :meth:`widths_at` (pure Python) with the same arithmetic.

Tracks are immutable: the tables are read-only arrays. The straight road is
:class:`gp_overtake_env.tracks.straight.StraightTrack`, a subclass with exact closed forms.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
_floor = math.floor


class CurvatureTable(NamedTuple):
    """What :meth:`Track.kappa_at` interpolates, for hot loops that write the look-up out:
    ``κ(s) = nodes[i] + (u - i) * slopes[i]`` with ``u = (s % length) * inv_ds`` and ``i = floor(u)``."""

    nodes: list[float]
    """``κ`` at the nodes, extended periodically by two nodes."""
    slopes: list[float]
    """``nodes[i + 1] - nodes[i]``: the very differences ``kappa_at`` takes (the same bits)."""
    inv_ds: float
    length: float


def _out(value: FloatArray, like: Any) -> Any:
    """Return a Python ``float`` for a scalar input, the array otherwise."""
    return float(value) if np.ndim(like) == 0 else value


def _frozen(a: ArrayLike) -> FloatArray:
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


class Track:
    """A closed race track built from uniform lookup tables (see the module docstring).

    Args:
        name: display name.
        length: lap length ``L`` [m]; the node spacing is ``ds = L / N``.
        x, y: centre-line positions of the ``N`` nodes (the lap closes from node ``N-1`` back
            to node 0 over one more ``ds``).
        psi: tangent angle at the nodes [rad], unwrapped (continuous along the lap).
        kappa: curvature at the nodes [1/m].
        w_left, w_right: widths at the nodes [m], ``> 0``.

    Use :func:`gp_overtake_env.tracks.load` / ``procedural`` / ``straight`` rather than this
    constructor; it checks shapes and finiteness, not geometric consistency.
    """

    closed: bool = True

    def __init__(
        self,
        name: str,
        length: float,
        x: ArrayLike,
        y: ArrayLike,
        psi: ArrayLike,
        kappa: ArrayLike,
        w_left: ArrayLike,
        w_right: ArrayLike,
    ) -> None:
        tables = [_frozen(a) for a in (x, y, psi, kappa, w_left, w_right)]
        n = tables[0].size
        if any(t.ndim != 1 or t.size != n for t in tables) or n < 4:
            raise ValueError("Track tables must be 1-D arrays of one length >= 4")
        if not all(np.isfinite(t).all() for t in tables) or not (math.isfinite(length) and length > 0):
            raise ValueError("Track tables and length must be finite (length > 0)")
        self.name = name
        self.length = float(length)
        self.ds = self.length / n
        self._inv_ds = 1.0 / self.ds
        self._n = n
        self._x, self._y, self._psi, self._kappa, self._wl, self._wr = tables
        # Total heading change over the lap: the last node's heading plus the last segment's
        # turn, rounded to the nearest multiple of 2π (a closed curve turns by 2πk).
        last_turn = 0.5 * (self._kappa[-1] + self._kappa[0]) * self.ds
        self._turn = 2.0 * math.pi * round((self._psi[-1] + last_turn - self._psi[0]) / (2.0 * math.pi))
        # Periodic extensions (node N = node 0) for the Hermite curve and the interpolation.
        tx, ty = np.cos(self._psi), np.sin(self._psi)
        self._px = np.append(self._x, self._x[0])
        self._py = np.append(self._y, self._y[0])
        self._tx = np.append(tx, tx[0])
        self._ty = np.append(ty, ty[0])
        self._psi_ext = np.append(self._psi, self._psi[0] + self._turn)
        self._k_ext = np.append(self._kappa, self._kappa[:2])
        self._wl_ext = np.append(self._wl, self._wl[:2])
        self._wr_ext = np.append(self._wr, self._wr[:2])
        # Plain lists for the pure-Python scalar paths (kappa_at, widths_at, to_world of one point).
        self._k_list: list[float] = self._k_ext.tolist()
        slopes = [b - a for a, b in zip(self._k_list, self._k_list[1:], strict=False)]
        self._kappa_table = CurvatureTable(self._k_list, slopes, self._inv_ds, self.length)
        self._wl_list: list[float] = self._wl_ext.tolist()
        self._wr_list: list[float] = self._wr_ext.tolist()
        self._px_list: list[float] = self._px.tolist()
        self._py_list: list[float] = self._py.tolist()
        self._tx_list: list[float] = self._tx.tolist()
        self._ty_list: list[float] = self._ty.tolist()
        self._psi_list: list[float] = self._psi_ext.tolist()
        self._tree: Any = None

    def __repr__(self) -> str:
        kind = "closed" if self.closed else "open"
        return f"Track({self.name!r}, {kind}, length={self.length:.1f} m, ds={self.ds:.3f} m)"

    # --- grid ---------------------------------------------------------------------------
    @property
    def s_grid(self) -> FloatArray:
        """Arc length of the lookup-table nodes, ``i·ds`` for ``i = 0..N-1`` [m]."""
        return np.arange(self._n, dtype=np.float64) * self.ds

    @property
    def max_curvature(self) -> float:
        """``max |κ|`` over the nodes [1/m]."""
        return float(np.max(np.abs(self._kappa)))

    @property
    def min_width(self) -> float:
        """Smallest total width ``min(w_left + w_right)`` over the nodes [m]."""
        return float(np.min(self._wl + self._wr))

    @property
    def total_turn(self) -> float:
        """Heading change over one lap [rad]: ``±2π`` for a simple closed circuit."""
        return self._turn

    def wrap(self, s: float) -> float:
        """``s mod length`` for a closed track (in ``[0, length)``), ``s`` for an open one."""
        w = s % self.length
        return w if w < self.length else 0.0  # (-1e-20) % L rounds to L

    def _locate(self, s: ArrayLike) -> tuple[NDArray[np.intp], FloatArray]:
        """Segment index ``i`` in ``[0, N)`` and fraction ``t`` in ``[0, 1]`` of each ``s``."""
        u = np.mod(np.asarray(s, dtype=np.float64), self.length) * self._inv_ds
        i = np.minimum(np.floor(u).astype(np.intp), self._n - 1)
        return i, u - i

    def _lerp(self, table: FloatArray, s: ArrayLike) -> Any:
        i, t = self._locate(s)
        a = table[i]
        return _out(a + t * (table[i + 1] - a), s)

    # --- lookups ------------------------------------------------------------------------
    def curvature(self, s: float | ArrayLike) -> Any:
        """``κ(s)`` [1/m], +ve turning left; linear between nodes; vectorised, periodic."""
        return self._lerp(self._k_ext, s)

    def width_left(self, s: float | ArrayLike) -> Any:
        """Distance from the centre line to the left edge at ``s`` [m]; vectorised."""
        return self._lerp(self._wl_ext, s)

    def width_right(self, s: float | ArrayLike) -> Any:
        """Distance from the centre line to the right edge at ``s`` [m]; vectorised."""
        return self._lerp(self._wr_ext, s)

    def kappa_at(self, s: float) -> float:
        """Fast scalar ``κ(s)``: pure-Python linear interpolation, equal to :meth:`curvature`."""
        u = (s % self.length) * self._inv_ds
        i = _floor(u)  # math.floor: ~3x faster than int() here, same for u >= 0
        k = self._k_list
        a = k[i]
        return a + (u - i) * (k[i + 1] - a)

    def kappa_table(self) -> CurvatureTable | None:
        """The tables :meth:`kappa_at` interpolates, so that a hot loop can write the look-up out
        with the same arithmetic (:func:`gp_overtake_env.frenet.ev_advance_tabulated`); ``None``
        where :meth:`kappa_at` is no such look-up (the straight road's closed form)."""
        return self._kappa_table

    def widths_at(self, s: float) -> tuple[float, float]:
        """Fast scalar ``(w_left(s), w_right(s))``: pure Python, equal to the vectorised ones."""
        u = (s % self.length) * self._inv_ds
        i = _floor(u)  # math.floor: ~3x faster than int() here, same for u >= 0
        t = u - i
        wl, wr = self._wl_list, self._wr_list
        a, b = wl[i], wr[i]
        return a + t * (wl[i + 1] - a), b + t * (wr[i + 1] - b)

    def curvature_preview(self, s: float, count: int, spacing: float) -> FloatArray:
        """``κ`` at ``s + spacing·k`` for ``k = 1..count`` (shape ``(count,)``); pure Python
        for short previews (faster than numpy below ~100 points), same values as :meth:`curvature`."""
        if count <= 64:
            k = self.kappa_at
            return np.array([k(s + spacing * j) for j in range(1, count + 1)], dtype=np.float64)
        return np.asarray(self.curvature(s + spacing * np.arange(1, count + 1)), dtype=np.float64)

    def grip_speed_limit(self, a_lat_max: float, v_max: float) -> FloatArray:
        """Per node ``min(sqrt(a_lat_max / |κ|), v_max)`` [m/s] (no braking pass)."""
        with np.errstate(divide="ignore"):
            v = np.sqrt(a_lat_max / np.abs(self._kappa))
        return np.minimum(v, v_max)

    # --- geometry -----------------------------------------------------------------------
    def _hermite(self, s: ArrayLike, order: int) -> tuple[FloatArray, ...]:
        """Centre line and its ``s``-derivatives up to ``order`` (0–2) as ``x, y, x', y', …``."""
        i, t = self._locate(s)
        h = self.ds
        x0, x1, y0, y1 = self._px[i], self._px[i + 1], self._py[i], self._py[i + 1]
        mx0, mx1 = h * self._tx[i], h * self._tx[i + 1]
        my0, my1 = h * self._ty[i], h * self._ty[i + 1]
        t2 = t * t
        t3 = t2 * t
        basis = [(2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2)]
        if order >= 1:
            basis.append(
                ((6 * t2 - 6 * t) / h, (3 * t2 - 4 * t + 1) / h, (6 * t - 6 * t2) / h, (3 * t2 - 2 * t) / h)
            )
        if order >= 2:
            hh = h * h
            basis.append(((12 * t - 6) / hh, (6 * t - 4) / hh, (6 - 12 * t) / hh, (6 * t - 2) / hh))
        out: list[FloatArray] = []
        for a, b, c, d in basis:
            out.append(a * x0 + b * mx0 + c * x1 + d * mx1)
            out.append(a * y0 + b * my0 + c * y1 + d * my1)
        return tuple(out)

    def position(self, s: float | ArrayLike) -> FloatArray:
        """Centre-line world position ``(X, Y)`` at ``s``, shape ``(..., 2)``."""
        x, y = self._hermite(s, 0)
        return np.stack([x, y], axis=-1)

    def heading(self, s: float | ArrayLike) -> Any:
        """Tangent angle ``ψ(s)`` [rad] of the centre line; continuous within a lap, it
        equals the node headings at the nodes (so it may exceed ``±π``)."""
        _, _, dx, dy = self._hermite(s, 1)
        base = self._lerp(self._psi_ext, s)
        delta = np.arctan2(dy, dx) - base
        return _out(base + (delta + np.pi) % (2 * np.pi) - np.pi, s)

    def to_world(
        self, s: float | ArrayLike, d: float | ArrayLike, phi: float | ArrayLike = 0.0
    ) -> tuple[Any, Any, Any]:
        """Frenet ``(s, d, φ)`` to world ``(X, Y, ψ)``: ``X, Y = c(s) + d·n(s)`` with ``n`` the
        left unit normal, ``ψ = heading(s) + φ``; broadcasts its arguments.

        Python-float arguments take a pure-Python path (the env's collision check: ~50× faster
        than numpy on one point); it follows the same arithmetic, but ``math.atan2`` and
        ``math.hypot`` may differ from numpy's in the last bit (tested to 1e-10)."""
        if type(s) is float and type(d) is float and type(phi) is float:
            return self._to_world_scalar(s, d, phi)
        x, y, dx, dy = self._hermite(s, 1)
        speed = np.hypot(dx, dy)
        d_arr = np.asarray(d, dtype=np.float64)
        X = x - d_arr * dy / speed
        Y = y + d_arr * dx / speed
        psi = np.asarray(self.heading(s)) + np.asarray(phi, dtype=np.float64)
        like = np.broadcast(np.asarray(s), d_arr, np.asarray(phi))
        if like.ndim == 0:
            return float(X), float(Y), float(psi)
        shape = like.shape
        return (
            np.broadcast_to(X, shape).copy(),
            np.broadcast_to(Y, shape).copy(),
            np.broadcast_to(psi, shape).copy(),
        )

    def _to_world_scalar(self, s: float, d: float, phi: float) -> tuple[float, float, float]:
        """:meth:`to_world` of one point on Python floats (the arithmetic of :meth:`_hermite`)."""
        u = (s % self.length) * self._inv_ds
        i = min(_floor(u), self._n - 1)
        t = u - i
        h = self.ds
        px, py, tx, ty = self._px_list, self._py_list, self._tx_list, self._ty_list
        x0, x1, y0, y1 = px[i], px[i + 1], py[i], py[i + 1]
        mx0, mx1, my0, my1 = h * tx[i], h * tx[i + 1], h * ty[i], h * ty[i + 1]
        t2 = t * t
        t3 = t2 * t
        a, b, c, e = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2
        x = a * x0 + b * mx0 + c * x1 + e * mx1
        y = a * y0 + b * my0 + c * y1 + e * my1
        a, b, c, e = (
            (6 * t2 - 6 * t) / h,
            (3 * t2 - 4 * t + 1) / h,
            (6 * t - 6 * t2) / h,
            (3 * t2 - 2 * t) / h,
        )
        dx = a * x0 + b * mx0 + c * x1 + e * mx1
        dy = a * y0 + b * my0 + c * y1 + e * my1
        speed = math.hypot(dx, dy)
        psi_table = self._psi_list
        base = psi_table[i] + t * (psi_table[i + 1] - psi_table[i])
        turn = math.atan2(dy, dx) - base
        psi = base + (turn + math.pi) % (2 * math.pi) - math.pi
        return x - d * dy / speed, y + d * dx / speed, psi + phi

    def _nearest_node(
        self, X: FloatArray, Y: FloatArray, s_hint: FloatArray | None, window: float
    ) -> FloatArray:
        """Arc length of the node nearest each point (globally, or within ``±window`` of the hint)."""
        if s_hint is None:
            if self._tree is None:
                from scipy.spatial import cKDTree

                self._tree = cKDTree(np.column_stack([self._x, self._y]))
            _, idx = self._tree.query(np.column_stack([X.ravel(), Y.ravel()]))
            return np.asarray(idx, dtype=np.float64).reshape(X.shape) * self.ds
        m = max(1, math.ceil(window * self._inv_ds))
        offsets = np.arange(-m, m + 1)
        base = np.rint(np.asarray(s_hint) * self._inv_ds).astype(np.intp)
        idx = np.mod(base[..., None] + offsets, self._n)
        d2 = (self._x[idx] - X[..., None]) ** 2 + (self._y[idx] - Y[..., None]) ** 2
        best = np.take_along_axis(idx, np.argmin(d2, axis=-1)[..., None], axis=-1)[..., 0]
        return best.astype(np.float64) * self.ds

    def to_frenet(
        self,
        X: float | ArrayLike,
        Y: float | ArrayLike,
        s_hint: float | ArrayLike | None = None,
        window: float = 30.0,
    ) -> tuple[Any, Any]:
        """World ``(X, Y)`` to Frenet ``(s, d)``: the foot of the perpendicular on the centre line.

        With ``s_hint`` the foot is searched within ``±window`` metres of the hint (use it
        where the lap passes near itself); without, the nearest node globally seeds it. Then
        Newton's method on ``(P - c(s))·c'(s) = 0``. ``s`` is wrapped into ``[0, length)``;
        ``d`` is positive left. Exact inverse of :meth:`to_world` for ``|d·κ| < 1``.
        """
        Xa, Ya = np.broadcast_arrays(np.asarray(X, dtype=np.float64), np.asarray(Y, dtype=np.float64))
        hint = None if s_hint is None else np.broadcast_to(np.asarray(s_hint, dtype=np.float64), Xa.shape)
        s = self._nearest_node(Xa, Ya, hint, window)
        for _ in range(12):
            x, y, dx, dy, ddx, ddy = self._hermite(s, 2)
            ex, ey = Xa - x, Ya - y
            g = ex * dx + ey * dy
            dg = -(dx * dx + dy * dy) + ex * ddx + ey * ddy
            step = np.clip(-g / np.minimum(dg, -0.1), -2.0 * self.ds, 2.0 * self.ds)
            s = s + step
            if np.all(np.abs(step) < 1e-9):
                break
        s = np.mod(s, self.length)
        s = np.where(s < self.length, s, 0.0)
        x, y, dx, dy = self._hermite(s, 1)
        d = ((Ya - y) * dx - (Xa - x) * dy) / np.hypot(dx, dy)
        return _out(s, Xa), _out(d, Xa)
