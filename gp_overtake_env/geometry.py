"""Oriented rectangles in the road frame: corners, overlap and clearance.

A vehicle is a ``length x width`` rectangle centred on its position ``(s, d)`` and rotated by
its heading (positive to the left). Overlap uses the separating-axis theorem, exact for two
convex polygons; the tests check it against highway-env's own polygon-intersection helper.
"""

from __future__ import annotations

import math

import numpy as np


def rectangle_corners(
    center_s: float, center_d: float, heading: float, length: float, width: float
) -> np.ndarray:
    """The four corners (4x2, counter-clockwise from rear right) of an oriented rectangle."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    local = ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))
    return np.array([(center_s + c * u - s * w, center_d + s * u + c * w) for u, w in local])


def _axes(heading: float) -> tuple[tuple[float, float], tuple[float, float]]:
    c, s = math.cos(heading), math.sin(heading)
    return (c, s), (-s, c)


def rectangles_overlap(
    a: tuple[float, float, float], b: tuple[float, float, float], length: float, width: float
) -> bool:
    """Do two ``length x width`` rectangles at poses ``(s, d, heading)`` overlap (touching excluded)?"""
    ds, dd = b[0] - a[0], b[1] - a[1]
    hl, hw = 0.5 * length, 0.5 * width
    # Cheap rejection: centres further apart than twice the half-diagonal.
    if ds * ds + dd * dd >= 4.0 * (hl * hl + hw * hw):
        return False
    axes_a, axes_b = _axes(a[2]), _axes(b[2])
    for axis in (*axes_a, *axes_b):
        # Half-extent of each rectangle projected on the axis, and of the centre offset.
        ra = hl * abs(axes_a[0][0] * axis[0] + axes_a[0][1] * axis[1]) + hw * abs(
            axes_a[1][0] * axis[0] + axes_a[1][1] * axis[1]
        )
        rb = hl * abs(axes_b[0][0] * axis[0] + axes_b[0][1] * axis[1]) + hw * abs(
            axes_b[1][0] * axis[0] + axes_b[1][1] * axis[1]
        )
        if abs(ds * axis[0] + dd * axis[1]) >= ra + rb:
            return False
    return True


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def rectangle_clearance(
    a: tuple[float, float, float], b: tuple[float, float, float], length: float, width: float
) -> float:
    """Euclidean distance between two rectangles' bodies (0 when they overlap)."""
    if rectangles_overlap(a, b, length, width):
        return 0.0
    pa = rectangle_corners(a[0], a[1], a[2], length, width)
    pb = rectangle_corners(b[0], b[1], b[2], length, width)
    best = math.inf
    for poly_p, poly_e in ((pa, pb), (pb, pa)):
        for p in poly_p:
            for i in range(4):
                best = min(best, _point_segment_distance(p, poly_e[i], poly_e[(i + 1) % 4]))
    return best
