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


def swept_rectangles_overlap(
    a0: tuple[float, float, float],
    a1: tuple[float, float, float],
    b0: tuple[float, float, float],
    b1: tuple[float, float, float],
    length: float,
    width: float,
) -> bool:
    """Do the rectangles overlap at a pose strictly between ``0`` and ``1`` (both moving linearly)?

    A check at the end of a step misses a car that drives *through* the other one within the
    step, which takes a relative displacement of more than ``2 * width`` (sideways) or
    ``2 * length`` (in line). The relative motion is therefore sampled so that consecutive
    samples are at most ``width`` apart; unless the centres come within two half-diagonals of
    each other no sample is taken. The end poses are the caller's to check.
    """
    p_s, p_d = a0[0] - b0[0], a0[1] - b0[1]  # relative position at the start ...
    rel_s, rel_d = (a1[0] - b1[0]) - p_s, (a1[1] - b1[1]) - p_d  # ... and its change
    half_diagonal = 0.5 * math.hypot(length, width)
    moved2 = rel_s * rel_s + rel_d * rel_d
    # Cheap rejection: the centres never come within twice the half-diagonal during the step.
    t = min(max(-(p_s * rel_s + p_d * rel_d) / moved2, 0.0), 1.0) if moved2 > 0.0 else 0.0
    if (p_s + t * rel_s) ** 2 + (p_d + t * rel_d) ** 2 >= 4.0 * half_diagonal * half_diagonal:
        return False
    turn = (abs(a1[2] - a0[2]) + abs(b1[2] - b0[2])) * half_diagonal
    n = math.ceil((math.sqrt(moved2) + turn) / width)
    for i in range(1, n):
        f = i / n
        a = (a0[0] + f * (a1[0] - a0[0]), a0[1] + f * (a1[1] - a0[1]), a0[2] + f * (a1[2] - a0[2]))
        b = (b0[0] + f * (b1[0] - b0[0]), b0[1] + f * (b1[1] - b0[1]), b0[2] + f * (b1[2] - b0[2]))
        if rectangles_overlap(a, b, length, width):
            return True
    return False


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
