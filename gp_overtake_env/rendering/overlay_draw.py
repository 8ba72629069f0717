"""Drawing of an :class:`~gp_overtake_env.overlay.Overlay` onto a :class:`Scene`'s frame.

Faint marks (the 2-sigma band, TV samples, secondary constraints and rectangles) go through a
translucent layer; strong marks (the active constraint, the first safety rectangle, the TV
mean and the EV plan) are drawn straight onto the frame. Everything is clipped to the view
first, so far-away, huge or non-finite points never reach pygame.

Overlay points are Frenet ``(s, d)``. On the straight road they are the scene's world
coordinates (``to_world=None``, the identity). On a circuit the painter gets ``to_world``
(Frenet ``(..., 2)`` -> world ``(..., 2)``) and the scene's ``to_px`` takes world points; lines
are then subdivided every :data:`CURVE_STEP` m in ``(s, d)`` before mapping, so a plan, a
rectangle or a constraint line ``d = const`` bends with the road.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pygame

from gp_overtake_env.overlay import Overlay
from gp_overtake_env.rendering.circuit_road import CURVE_STEP, densify
from gp_overtake_env.rendering.scene import Scene
from gp_overtake_env.rendering.style import (
    BAND_COLOR,
    CONSTRAINT_COLOR,
    PLAN_COLOR,
    RECT_COLOR,
    TV_MEAN_COLOR,
    TV_SAMPLE_COLOR,
    VIEW_MARGIN,
    Color,
)

if TYPE_CHECKING:
    from gp_overtake_env.rendering.circuit_scene import CircuitScene

Box = tuple[tuple[float, float], tuple[float, float]]
"""``(lo, hi)`` pixel corners of the clip box."""
Segment = tuple[list[float], list[float]]
"""Pixel end points of a line segment."""
FrenetToWorld = Callable[[np.ndarray], np.ndarray]
"""Frenet ``(..., 2)`` to world ``(..., 2)`` (NaN rows for non-finite input)."""
_JOIN_REACH = 2.0
"""How far outside the clip box (in box sizes) a joined polyline may reach and still be drawn whole."""


def clip_params(x0: float, y0: float, dx: float, dy: float, box: Box) -> tuple[float, float] | None:
    """Liang-Barsky: the parameter range ``[t0, t1]`` of ``(x0, y0) + t (dx, dy)``, t in [0, 1], inside ``box``."""
    (lo_x, lo_y), (hi_x, hi_y) = box
    t0, t1 = 0.0, 1.0
    for p, d, low, high in ((x0, dx, lo_x, hi_x), (y0, dy, lo_y, hi_y)):
        if d == 0.0:
            if p < low or p > high:
                return None
            continue
        ta, tb = (low - p) / d, (high - p) / d
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return None
    return t0, t1


def _union(box: pygame.Rect | None, rect: pygame.Rect) -> pygame.Rect:
    return rect if box is None else box.union(rect)


def _dashes(
    seg_len: float, a0: float, a1: float, phase: float, dash: tuple[float, float]
) -> list[tuple[float, float]]:
    """Arc-length intervals of the dashes within ``[a0, a1]`` of a segment entered at ``phase`` of the pattern."""
    period = dash[0] + dash[1]
    # Dash j starts at arc length j*period - phase along this segment.
    first = math.floor((a0 + phase) / period) * period - phase
    starts = np.arange(first, a1, period)
    ends = np.minimum(starts + dash[0], a1)
    starts = np.maximum(starts, a0)
    return [(s, e) for s, e in zip(starts.tolist(), ends.tolist(), strict=True) if e > s]


def polyline(
    target: pygame.Surface,
    px: np.ndarray,
    color: Color,
    width: int,
    box: Box,
    dash: tuple[float, float] | None = None,
    joined: bool = False,
) -> pygame.Rect | None:
    """A (dashed) polyline through finite points, clipped to ``box``; returns the drawn box (or None).

    Clipping first keeps far-away or huge points from producing coordinates pygame cannot
    take, or millions of invisible dashes. ``joined``: a solid line whose points are all
    finite and within :data:`_JOIN_REACH` box sizes of the box is drawn with one
    ``pygame.draw.lines`` call, which clips by itself (the many short pieces of a line on a curve).
    """
    if joined and dash is None and len(px) >= 2:
        (lo_x, lo_y), (hi_x, hi_y) = box
        reach = _JOIN_REACH * ((hi_x - lo_x) + (hi_y - lo_y))
        if np.all(np.isfinite(px)) and np.all(
            (px >= (lo_x - reach, lo_y - reach)) & (px <= (hi_x + reach, hi_y + reach))
        ):
            return pygame.draw.lines(target, color, False, px.tolist(), width)
    drawn: pygame.Rect | None = None
    period = 0.0 if dash is None else dash[0] + dash[1]
    phase = 0.0  # arc length into the dash pattern, carried across segments so dashes stay even
    pts = px.tolist()
    for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
        if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(x1) and math.isfinite(y1)):
            phase = 0.0
            continue
        dx, dy = x1 - x0, y1 - y0
        seg_len = math.hypot(dx, dy)
        span = clip_params(x0, y0, dx, dy, box) if seg_len > 0.0 else None
        if span is not None:
            t0, t1 = span
            if dash is None:
                a, b = (x0 + t0 * dx, y0 + t0 * dy), (x0 + t1 * dx, y0 + t1 * dy)
                drawn = _union(drawn, pygame.draw.line(target, color, a, b, width))
            else:
                ux, uy = dx / seg_len, dy / seg_len
                for s, e in _dashes(seg_len, t0 * seg_len, t1 * seg_len, phase, dash):
                    a, b = (x0 + ux * s, y0 + uy * s), (x0 + ux * e, y0 + uy * e)
                    drawn = _union(drawn, pygame.draw.line(target, color, a, b, width))
        if period:
            phase = (phase + seg_len) % period
    return drawn


def finite_rows(arr: np.ndarray) -> np.ndarray:
    """Mask of the rows (first axis) whose values are all finite."""
    return np.all(np.isfinite(arr.reshape(arr.shape[0], -1)), axis=1)


def constraint_rows(constraints: np.ndarray | None) -> list[tuple[int, np.ndarray]]:
    """``(k, row)`` of the finite constraint rows with a drawable boundary; the first is the active one."""
    if constraints is None:
        return []
    return [
        (k, row)
        for k, row in enumerate(constraints)
        # all-zero (or q_t-only) rows constrain nothing drawable
        if np.all(np.isfinite(row)) and (row[0] != 0.0 or row[1] != 0.0)
    ]


class OverlayPainter:
    """Draws overlays onto ``scene``'s surface; owns the translucent layer of the faint marks."""

    def __init__(self, scene: Scene | CircuitScene, to_world: FrenetToWorld | None = None) -> None:
        self.scene = scene
        self.to_world = to_world
        self.box: Box = (
            (-VIEW_MARGIN, -VIEW_MARGIN),
            (scene.width + VIEW_MARGIN, scene.height + VIEW_MARGIN),
        )
        # Kept fully transparent between frames; only the dirty box is blitted and cleared.
        self.layer = pygame.Surface((scene.width, scene.height), pygame.SRCALPHA)
        self.layer.fill((0, 0, 0, 0))

    def draw(self, ov: Overlay) -> None:
        """Faint marks through the layer, then the strong ones on top."""
        rows = constraint_rows(ov.constraints)
        dirty = self._secondary_constraints(ov, rows)
        dirty.append(self._band(ov))
        if ov.tv_samples is not None:
            if self.to_world is None:
                paths = [self.scene.to_px(traj) for traj in ov.tv_samples]
            else:  # all samples in one to_world call
                dense = densify(ov.tv_samples, CURVE_STEP)
                paths = list(self._px(dense.reshape(-1, 2)).reshape(dense.shape))
            curved = self.to_world is not None
            dirty += [polyline(self.layer, px, TV_SAMPLE_COLOR, 1, self.box, joined=curved) for px in paths]
        if ov.safety_rectangles is not None:
            dirty += self._rects(self.layer, ov.safety_rectangles[1:], (*RECT_COLOR, 55), 1)
        self._flush_layer(dirty)
        self._strong_marks(ov, rows)

    # --- faint marks --------------------------------------------------------------------
    def _secondary_constraints(
        self, ov: Overlay, rows: list[tuple[int, np.ndarray]]
    ) -> list[pygame.Rect | None]:
        """The constraint rows after the active one: short pieces at the plan's points, or full lines."""
        if len(rows) <= 1 or ov.constraints is None:
            return []
        plan = ov.ev_plan
        local = plan is not None and len(plan) == len(ov.constraints)
        seen = [rows[0][1]]
        dirty: list[pygame.Rect | None] = []
        if plan is not None and local and self.to_world is not None:  # one to_world call for all pieces
            found = [e for e in (self._local_ends(row, plan, k) for k, row in rows[1:]) if e is not None]
            if found:
                for ends_px in self._px(np.concatenate(found)).reshape(-1, 2, 2):
                    seg = self._clip_segment(ends_px)
                    if seg is not None:
                        dirty.append(
                            pygame.draw.line(self.layer, (*CONSTRAINT_COLOR, 140), seg[0], seg[1], 2)
                        )
            return dirty
        for k, row in rows[1:]:
            if plan is not None and local:
                # Row k binds the plan's point k: a short piece there says more than a full line.
                seg = self._local_boundary(row, plan, k)
            else:
                if any(np.allclose(row, r) for r in seen):
                    continue
                seen.append(row)
                if self.to_world is not None:
                    dirty.append(self._boundary_curve(self.layer, row, (*CONSTRAINT_COLOR, 140), 1))
                    continue
                seg = self._halfplane_boundary(row)
            if seg is not None:
                width = 2 if local else 1
                dirty.append(pygame.draw.line(self.layer, (*CONSTRAINT_COLOR, 140), seg[0], seg[1], width))
        return dirty

    def _band(self, ov: Overlay) -> pygame.Rect | None:
        """The 2-sigma band of the TV's lateral position around its predicted mean."""
        if ov.tv_mean is None or ov.tv_sigma is None:
            return None
        ok = finite_rows(ov.tv_mean) & finite_rows(ov.tv_sigma)
        mean, sig = ov.tv_mean[ok], np.abs(ov.tv_sigma[ok])
        if len(mean) < 2:
            return None
        upper = np.column_stack([mean[:, 0], mean[:, 1] + 2.0 * sig[:, 1]])
        lower = np.column_stack([mean[:, 0], mean[:, 1] - 2.0 * sig[:, 1]])
        if self.to_world is None:
            poly_px = self.scene.to_px(np.vstack([upper, lower[::-1]]))
        else:
            up_px, low_px = self._paths_px([upper, lower])
            poly_px = np.vstack([up_px, low_px[::-1]])
        # Huge sigmas would give coordinates pygame cannot take; the band then fills the view anyway.
        reach = 10.0 * (self.scene.width + self.scene.height)
        np.clip(poly_px, -reach, reach, out=poly_px)
        return pygame.draw.polygon(self.layer, BAND_COLOR, poly_px.tolist())

    def _flush_layer(self, dirty: list[pygame.Rect | None]) -> None:
        """Blit the drawn part of the layer onto the frame and clear it again."""
        boxes = [r for r in dirty if r is not None and r.width > 0 and r.height > 0]
        if not boxes:
            return
        # Per-pixel-alpha blits are the costly part of a frame: blit and clear only what was drawn.
        box = boxes[0].unionall(boxes[1:]).clip(self.layer.get_rect())
        self.scene.surface.blit(self.layer, box.topleft, area=box)
        self.layer.fill((0, 0, 0, 0), box)

    # --- strong marks -------------------------------------------------------------------
    def _strong_marks(self, ov: Overlay, rows: list[tuple[int, np.ndarray]]) -> None:
        surf = self.scene.surface
        if ov.safety_rectangles is not None and len(ov.safety_rectangles) > 0:
            self._rects(surf, ov.safety_rectangles[:1], RECT_COLOR, 2)
        if rows and self.to_world is not None:
            self._boundary_curve(surf, rows[0][1], CONSTRAINT_COLOR, 2, hatch=True)
        elif rows:
            seg = self._halfplane_boundary(rows[0][1])
            if seg is not None:
                pygame.draw.line(surf, CONSTRAINT_COLOR, seg[0], seg[1], 2)
                self._hatch(rows[0][1], seg)
        if ov.tv_mean is not None:
            self._polyline(surf, ov.tv_mean, TV_MEAN_COLOR, 2, dash=(8.0, 5.0))
        if ov.ev_plan is not None:
            polyline(surf, self._path_px(ov.ev_plan), PLAN_COLOR, 2, self.box, dash=(8.0, 5.0))
            px = self._px(ov.ev_plan)
            (lo_x, lo_y), (hi_x, hi_y) = self.box
            for col, row in px[np.all(np.isfinite(px), axis=1)]:
                if lo_x <= col <= hi_x and lo_y <= row <= hi_y:
                    pygame.draw.circle(surf, PLAN_COLOR, (col, row), 2.5)

    def _hatch(self, row: np.ndarray, seg: Segment) -> None:
        """Short slanted ticks on the forbidden side of a constraint line (a "wall" symbol)."""
        a, b = np.asarray(seg[0]), np.asarray(seg[1])
        length = float(np.hypot(*(b - a)))
        if length < 1.0:
            return
        u = (b - a) / length
        # Gradient of q_y*d + q_x*s + q_t in pixels: col grows with s, row grows with -d.
        n = np.array([row[1], -row[0]], dtype=np.float64)
        n /= np.hypot(*n)
        tick = 6.0 * (n + 0.6 * u)
        for dist in np.arange(6.0, length, 14.0):
            p = a + u * dist
            pygame.draw.line(self.scene.surface, CONSTRAINT_COLOR, p, p + tick, 1)

    def _boundary_curve(
        self, target: pygame.Surface, row: np.ndarray, color: Color, width: int, hatch: bool = False
    ) -> pygame.Rect | None:
        """On a circuit: the line ``q_y*d + q_x*s + q_t = 0`` across the view as a curve, with the
        "wall" ticks on its forbidden side if ``hatch``."""
        ends = self._halfplane_ends(row)
        if ends is None:
            return None
        pts = densify(ends, CURVE_STEP)
        # Forbidden side per point: where a small step along the gradient (in (s, d)) lands.
        grad = np.array([row[1], row[0]], dtype=np.float64)
        both = self._px(np.concatenate([pts, pts + 0.5 * grad / np.hypot(*grad)]))
        px = both[: len(pts)]
        drawn = polyline(target, px, color, width, self.box, joined=True)
        if hatch and drawn is not None:
            off = both[len(pts) :] - px
            normal = off / np.maximum(np.hypot(off[:, 0], off[:, 1]), 1e-9)[:, None]
            seg = np.diff(px, axis=0)
            seg_len = np.hypot(seg[:, 0], seg[:, 1])
            start = np.concatenate([[0.0], np.cumsum(seg_len)])
            (lo_x, lo_y), (hi_x, hi_y) = self.box
            for dist in np.arange(6.0, start[-1], 14.0):
                j = min(int(np.searchsorted(start, dist, side="right")) - 1, len(seg) - 1)
                if not seg_len[j] > 0.0:
                    continue
                u = seg[j] / seg_len[j]
                p = px[j] + u * (dist - start[j])
                if lo_x <= p[0] <= hi_x and lo_y <= p[1] <= hi_y:
                    pygame.draw.line(target, color, p, p + 6.0 * (normal[j] + 0.6 * u), 1)
        return drawn

    # --- geometry -----------------------------------------------------------------------
    def _px(self, pts: np.ndarray) -> np.ndarray:
        """Pixels of Frenet points (no subdivision)."""
        if self.to_world is None:
            return self.scene.to_px(pts)
        return self.scene.to_px(self.to_world(pts))

    def _path_px(self, pts: np.ndarray) -> np.ndarray:
        """Pixels of a polyline through Frenet points, subdivided on a circuit so it follows the road."""
        return self._paths_px([pts])[0]

    def _paths_px(self, paths: list[np.ndarray]) -> list[np.ndarray]:
        """:meth:`_path_px` of several polylines (on a circuit, one ``to_world`` call for all)."""
        if self.to_world is None:
            return [self.scene.to_px(pts) for pts in paths]
        if not paths:
            return []
        if len({np.shape(pts) for pts in paths}) == 1:  # e.g. the rectangles: subdivided as one batch
            batch = densify(np.stack(paths), CURVE_STEP)
            flat = self.scene.to_px(self.to_world(batch.reshape(-1, 2)))
            return list(flat.reshape(batch.shape))
        dense = [densify(pts, CURVE_STEP) for pts in paths]
        px = self.scene.to_px(self.to_world(np.concatenate(dense, axis=0)))
        return np.split(px, np.cumsum([len(p) for p in dense])[:-1])

    def _polyline(
        self,
        target: pygame.Surface,
        pts: np.ndarray,
        color: Color,
        width: int,
        dash: tuple[float, float] | None = None,
    ) -> pygame.Rect | None:
        """:func:`polyline` through world points."""
        return polyline(target, self._path_px(pts), color, width, self.box, dash=dash)

    def _rects(
        self, target: pygame.Surface, rects: np.ndarray, color: Color, width: int
    ) -> list[pygame.Rect | None]:
        """Dashed outlines of axis-aligned world rectangles ``(center_x, center_y, length, width)``
        (on a circuit, rectangles in ``(s, d)``: they bend with the road)."""
        corners = [c for c in (self._rect_corners(r) for r in rects) if c is not None]
        return [
            polyline(target, px, color, width, self.box, dash=(6.0, 4.0)) for px in self._paths_px(corners)
        ]

    @staticmethod
    def _rect_corners(rect: np.ndarray) -> np.ndarray | None:
        """The closed outline ``(5, 2)`` of a rectangle row, or None if it is not finite."""
        if not np.all(np.isfinite(rect)):
            return None
        cx, cy, length, wid = (float(z) for z in rect)
        hl, hw = abs(length) / 2.0, abs(wid) / 2.0
        corners = np.array(
            [
                [cx - hl, cy + hw],
                [cx + hl, cy + hw],
                [cx + hl, cy - hw],
                [cx - hl, cy - hw],
                [cx - hl, cy + hw],
            ]
        )
        return corners

    def _local_boundary(self, row: np.ndarray, plan: np.ndarray, k: int) -> Segment | None:
        """Pixel end points of row k's boundary near the plan's point k (about one step long)."""
        ends = self._local_ends(row, plan, k)
        return None if ends is None else self._clip_segment(self._px(ends))

    @staticmethod
    def _local_ends(row: np.ndarray, plan: np.ndarray, k: int) -> np.ndarray | None:
        """``(s, d)`` end points ``(2, 2)`` of row k's boundary near the plan's point k."""
        s_k, d_k = plan[k]
        if not (math.isfinite(s_k) and math.isfinite(d_k)):
            return None
        half = 4.0
        if k > 0 and np.all(np.isfinite(plan[k - 1])):
            half = max(abs(s_k - plan[k - 1][0]) / 2.0, 1.0)
        q_y, q_x, q_t = row
        if abs(q_y) * half >= abs(q_x) * 0.05:  # not (nearly) vertical: d as a function of s
            ends = np.array([[s, -(q_x * s + q_t) / q_y] for s in (s_k - half, s_k + half)])
        else:
            s_b = -q_t / q_x
            ends = np.array([[s_b, d_k - 2.0], [s_b, d_k + 2.0]])
        return ends

    def _clip_segment(self, ends_px: np.ndarray) -> Segment | None:
        """A pixel segment ``(2, 2)`` clipped to the view box (None if outside or not finite)."""
        (x0, y0), (x1, y1) = ends_px.tolist()
        if not all(math.isfinite(z) for z in (x0, y0, x1, y1)):
            return None
        span = clip_params(x0, y0, x1 - x0, y1 - y0, self.box)
        if span is None:
            return None
        t0, t1 = span
        return [x0 + t0 * (x1 - x0), y0 + t0 * (y1 - y0)], [x0 + t1 * (x1 - x0), y0 + t1 * (y1 - y0)]

    def _halfplane_boundary(self, row: np.ndarray) -> Segment | None:
        """Pixel end points of the line ``q_y*d + q_x*s + q_t = 0`` across the view."""
        ends = self._halfplane_ends(row)
        if ends is None:
            return None
        px = self.scene.to_px(ends)
        return px[0].tolist(), px[1].tolist()

    def _halfplane_ends(self, row: np.ndarray) -> np.ndarray | None:
        """``(s, d)`` end points ``(2, 2)`` of the line ``q_y*d + q_x*s + q_t = 0`` across the view box."""
        q_y, q_x, q_t = row
        corners = self.scene.view_corners()
        f = q_y * corners[:, 1] + q_x * corners[:, 0] + q_t
        pts = []
        for i in range(4):
            j = (i + 1) % 4
            if (f[i] > 0) != (f[j] > 0):
                t = f[i] / (f[i] - f[j])
                pts.append(corners[i] + t * (corners[j] - corners[i]))
        if len(pts) < 2:
            return None
        return np.array(pts[:2])
