"""The geometry behind :mod:`.circuit_scene`: the camera surface, the track's lane pieces, the
Frenet-to-world tables, and the subdivision of overlay lines on a curve.

* :class:`CameraSurface` — a highway-env ``WorldSurface`` with a rotating camera.
* :class:`TrackGeometry` — a track's edges, sampled densely where they bend, cut into
  ``PolyLane`` pieces (:class:`TrackPiece`) with bounding boxes for view culling.
* :class:`FrenetMap` — fast ``(s, d, φ) -> (X, Y, ψ)`` by table interpolation.
* :func:`densify` — points inserted along polylines so that they bend with the road when mapped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pygame
from highway_env.road.graphics import WorldSurface
from highway_env.road.lane import LineType, PolyLane
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from gp_overtake_env.tracks import Track

MAP_STEP = 0.5
"""Table spacing [m] of :class:`FrenetMap`."""
PIECE_LENGTH = 150.0
"""Centre-line length of one lane piece [m] (the unit of building and of view culling)."""
EDGE_ERROR = 0.05
"""Largest gap [m] between a sampled edge's chords and the edge: samples are ``sqrt(8 e / κ_edge)``
apart, within [:data:`EDGE_STEP_MIN`, :data:`EDGE_STEP_MAX`] (1.3 m in a 10 m hairpin)."""
EDGE_STEP_MIN = 1.0
EDGE_STEP_MAX = 10.0
CURVE_STEP = 5.0
"""Longest straight piece [m, in ``(s, d)``] of a line drawn on a curved road (its chord
misses the curve by ``CURVE_STEP² κ / 8``: 0.2 m in a 15 m hairpin, under a pixel at 4 px/m)."""
_MAX_PIECES = 256
"""Most pieces one segment is cut into (a huge segment is mostly off-screen anyway)."""


def densify(pts: np.ndarray, max_step: float) -> np.ndarray:
    """Polylines ``(..., K, 2)`` with points inserted so that no finite segment is longer than
    ``max_step`` (at most :data:`_MAX_PIECES` pieces per segment; segment ``j`` is cut alike in
    every polyline of a batch). The original points are kept; a non-finite point stays one
    point (so a polyline still breaks there)."""
    pts = np.asarray(pts, dtype=np.float64)
    k = pts.shape[-2]
    if k < 2:
        return pts
    seg = np.diff(pts, axis=-2)
    with np.errstate(invalid="ignore", over="ignore"):
        length = np.hypot(seg[..., 0], seg[..., 1]).reshape(-1, k - 1)
        count = np.where(np.isfinite(length), np.clip(np.ceil(length / max_step), 1, _MAX_PIECES), 1)
    n = count.max(axis=0).astype(np.intp)
    idx = np.repeat(np.arange(k - 1), n)
    t = ((np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)) / n[idx])[:, None]
    base = pts[..., idx, :]
    with np.errstate(invalid="ignore"):
        inner = base + t * seg[..., idx, :]
    out = np.where(t == 0.0, base, inner)
    return np.concatenate([out, pts[..., -1:, :]], axis=-2)


class CameraSurface(WorldSurface):
    """A ``WorldSurface`` whose ``pos2pix`` is a rotating camera (see the module docstring).

    ``center`` is the world point drawn at pixel ``anchor``; ``angle`` the world direction that
    points right on screen. highway-env's drawing code only calls ``pos2pix``/``vec2pix``/``pix``,
    so its lanes and vehicles follow the camera unchanged (sprite rotations are set per car).
    """

    def __init__(self, size: tuple[int, int]) -> None:
        super().__init__(size, 0, pygame.Surface(size))
        self.center = np.zeros(2)
        self._cx = self._cy = 0.0
        self.anchor = (0.0, 0.0)
        self.angle = 0.0
        self._cos, self._sin = 1.0, 0.0

    def set_camera(
        self, center: Sequence[float], anchor: tuple[float, float], angle: float, scaling: float
    ) -> None:
        """Place the camera: world ``center`` at pixel ``anchor``, world direction ``angle`` to the right."""
        self.center = np.array([float(center[0]), float(center[1])])
        self._cx, self._cy = float(center[0]), float(center[1])
        self.anchor = (float(anchor[0]), float(anchor[1]))
        self.angle = float(angle)
        self._cos, self._sin = math.cos(self.angle), math.sin(self.angle)
        self.scaling = float(scaling)
        self.origin = self.center  # not used by the pieces of highway-env called here

    def pos2pix(self, x: float, y: float) -> tuple[int, int]:
        """World ``(X, Y)`` [m] to integer pixel ``(col, row)``."""
        col, row = self.to_px_scalar(x, y)
        return int(col), int(row)

    def vec2pix(self, vec: Sequence[float]) -> tuple[int, int]:
        """World point ``vec`` to integer pixel ``(col, row)`` (``pos2pix`` inlined: lanes call it per point)."""
        dx, dy = vec[0] - self._cx, vec[1] - self._cy
        c, s, k = self._cos, self._sin, self.scaling
        return int(self.anchor[0] + k * (c * dx + s * dy)), int(self.anchor[1] + k * (s * dx - c * dy))

    def to_px_scalar(self, x: float, y: float) -> tuple[float, float]:
        """World ``(X, Y)`` to float pixel ``(col, row)``."""
        dx, dy = x - self.center[0], y - self.center[1]
        c, s, k = self._cos, self._sin, self.scaling
        return self.anchor[0] + k * (c * dx + s * dy), self.anchor[1] + k * (s * dx - c * dy)

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` to float pixels ``(..., 2)`` ``(col, row)`` (vectorised ``pos2pix``)."""
        xy = np.asarray(xy, dtype=np.float64)
        dx, dy = xy[..., 0] - self.center[0], xy[..., 1] - self.center[1]
        c, s, k = self._cos, self._sin, self.scaling
        out = np.empty(xy.shape, dtype=np.float64)
        out[..., 0] = self.anchor[0] + k * (c * dx + s * dy)
        out[..., 1] = self.anchor[1] + k * (s * dx - c * dy)
        return out

    def to_world(self, px: np.ndarray) -> np.ndarray:
        """Float pixels ``(..., 2)`` back to world ``(..., 2)`` (the inverse of :meth:`to_px`)."""
        px = np.asarray(px, dtype=np.float64)
        u = (px[..., 0] - self.anchor[0]) / self.scaling
        w = (px[..., 1] - self.anchor[1]) / self.scaling
        c, s = self._cos, self._sin
        return np.stack([self.center[0] + c * u + s * w, self.center[1] + s * u - c * w], axis=-1)


class TrackPiece(PolyLane):
    """A ``PolyLane`` over one piece of the lap; its width samples come from the track's widths
    (``PolyLane`` would search both boundaries for every metre, which costs ~50x more)."""

    def __init__(
        self, center: np.ndarray, left: np.ndarray, right: np.ndarray, total_width: np.ndarray
    ) -> None:
        self._total_width = total_width  # read by _init_width, called from PolyLane.__init__
        super().__init__(
            list(center), list(left), list(right), line_types=(LineType.CONTINUOUS, LineType.CONTINUOUS)
        )

    def _init_width(self) -> None:
        metres = np.linspace(0.0, 1.0, num=int(np.ceil(self.curve.length)) + 1)
        grid = np.linspace(0.0, 1.0, num=len(self._total_width))
        self.width_samples = np.interp(metres, grid, self._total_width).tolist()


class FrenetMap:
    """Frenet ``(s, d, φ)`` to world ``(X, Y, ψ)`` by linear interpolation in tables of the track's
    centre line, unit left normal and heading every ~:data:`MAP_STEP` m.

    Agrees with ``track.to_world`` to ``MAP_STEP² κ / 8`` (3 mm at κ = 0.1 1/m) and costs a
    tenth of it on the few-dozen-point arrays a frame converts. ``s`` wraps (unwrapped ``s``
    from later laps is fine).
    """

    def __init__(self, track: Track) -> None:
        self.length = float(track.length)
        n = max(int(math.ceil(self.length / MAP_STEP)), 8)
        self._n, self._inv_ds = n, n / self.length
        s = np.linspace(0.0, self.length, n + 1)
        pos = np.asarray(track.position(s), dtype=np.float64)
        psi = np.unwrap(np.asarray(track.heading(s), dtype=np.float64))
        self._x, self._y, self._psi = pos[:, 0].copy(), pos[:, 1].copy(), psi
        self._nx, self._ny = -np.sin(psi), np.cos(psi)

    def __call__(self, s: ArrayLike, d: ArrayLike, phi: ArrayLike = 0.0) -> tuple[np.ndarray, ...]:
        """World ``(X, Y, ψ)`` arrays of Frenet arrays (broadcast; ``s``, ``d`` finite)."""
        u = np.mod(np.asarray(s, dtype=np.float64), self.length) * self._inv_ds
        i = np.minimum(u.astype(np.intp), self._n - 1)
        t = u - i
        j = i + 1

        def lerp(table: np.ndarray) -> np.ndarray:
            a = table[i]
            return a + t * (table[j] - a)

        nx, ny = lerp(self._nx), lerp(self._ny)
        norm = np.hypot(nx, ny)
        d_arr = np.asarray(d, dtype=np.float64)
        return (
            lerp(self._x) + d_arr * nx / norm,
            lerp(self._y) + d_arr * ny / norm,
            lerp(self._psi) + np.asarray(phi),
        )


class TrackGeometry:
    """A track's edges sampled every ~:data:`EDGE_STEP` m, cut into pieces, with their bounding boxes.

    ``pieces[k]`` covers samples ``bounds[k] .. bounds[k + 1]`` (inclusive, so pieces join);
    the ``PolyLane`` of a piece is built on first use (:meth:`lane`).
    """

    def __init__(self, track: Track) -> None:
        self.track = track
        s = self._samples(track)
        n = len(s) - 1
        w_left = np.asarray(track.width_left(s), dtype=np.float64)
        w_right = np.asarray(track.width_right(s), dtype=np.float64)
        self.center = np.asarray(track.position(s), dtype=np.float64)
        self.left = np.column_stack(track.to_world(s, w_left)[:2])
        self.right = np.column_stack(track.to_world(s, -w_right)[:2])
        self.total_width = w_left + w_right
        starts = np.arange(0.0, track.length, PIECE_LENGTH)
        if len(starts) > 1 and track.length - starts[-1] < 0.5 * PIECE_LENGTH:
            # The lap's last few metres join the piece before: highway-env's spline refuses a lane
            # shorter than a metre (BrandsHatch's last 0.5 m raised when the camera came there).
            starts = starts[:-1]
        cuts = np.searchsorted(s, starts)
        self.bounds = sorted({*np.minimum(cuts, n - 1).tolist(), n})
        pts = np.concatenate([self.left, self.right], axis=0)
        half = n + 1
        self.boxes = np.array(
            [
                np.concatenate(
                    [
                        np.minimum(pts[a : b + 1].min(axis=0), pts[half + a : half + b + 1].min(axis=0)),
                        np.maximum(pts[a : b + 1].max(axis=0), pts[half + a : half + b + 1].max(axis=0)),
                    ]
                )
                for a, b in zip(self.bounds[:-1], self.bounds[1:], strict=True)
            ]
        )
        self._lanes: dict[int, TrackPiece] = {}
        self.map = FrenetMap(track)
        # The start/finish line: right edge to left edge at s = 0.
        self.start_line = np.array([self.right[0], self.left[0]])

    @staticmethod
    def _samples(track: Track) -> np.ndarray:
        """Arc lengths of the edge samples over ``[0, length]``, denser where an edge bends."""
        fine = np.linspace(0.0, track.length, max(int(math.ceil(track.length / 0.5)), 16) + 1)
        kappa = np.abs(np.asarray(track.curvature(fine), dtype=np.float64))
        reach = np.maximum(track.width_left(fine), track.width_right(fine))
        # The inner edge bends by κ / (1 - κ w): the tighter of the two.
        bend = kappa / np.maximum(1.0 - kappa * reach, 0.2)
        with np.errstate(divide="ignore"):
            step = np.clip(np.sqrt(8.0 * EDGE_ERROR / bend), EDGE_STEP_MIN, EDGE_STEP_MAX)
        budget = np.concatenate([[0.0], np.cumsum(np.diff(fine) / step[:-1])])
        keep = np.flatnonzero(np.diff(np.floor(budget)) > 0) + 1
        s = np.unique(np.concatenate([[0.0], fine[keep], [track.length]]))
        return s

    def visible(self, center: np.ndarray, radius: float) -> list[int]:
        """Pieces whose bounding box comes within ``radius`` of world point ``center``."""
        lo, hi = self.boxes[:, :2], self.boxes[:, 2:]
        gap = np.maximum(np.maximum(lo - center, center - hi), 0.0)
        return np.flatnonzero(np.hypot(gap[:, 0], gap[:, 1]) <= radius).tolist()

    def piece(self, k: int) -> slice:
        """Sample indices of piece ``k``."""
        return slice(self.bounds[k], self.bounds[k + 1] + 1)

    def lane(self, k: int) -> TrackPiece:
        """The ``PolyLane`` of piece ``k`` (built once)."""
        lane = self._lanes.get(k)
        if lane is None:
            sl = self.piece(k)
            lane = self._lanes[k] = TrackPiece(
                self.center[sl], self.left[sl], self.right[sl], self.total_width[sl]
            )
        return lane
