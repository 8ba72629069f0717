"""Oriented rectangles in the road frame: corners, overlap and clearance.

A vehicle is a ``length x width`` rectangle centred on its position ``(s, d)`` and rotated by
its heading (positive to the left). Overlap uses the separating-axis theorem, exact for two
convex polygons; the tests check it against highway-env's own polygon-intersection helper.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gp_overtake_env.scalars import clip, smaller


def ev_pose(ev_state: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """The EV's pose ``(s, d, phi)`` from its state ``[s, d, phi, v]``."""
    return (float(ev_state[0]), float(ev_state[1]), float(ev_state[2]))


def tv_pose(tv_state: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """The TV's pose ``(x, y, heading)`` from its state ``[x, vx, y, vy]``.

    The double integrator has no heading of its own: the body points along its velocity,
    ``atan2(vy, vx)`` (0 when it barely moves, where the direction is noise).
    """
    x, vx, y, vy = (float(z) for z in tv_state)
    return (x, y, math.atan2(vy, vx) if abs(vx) > 1e-3 else 0.0)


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


SWEPT_SAMPLES_MAX = 10_000
"""Most poses :func:`swept_rectangles_overlap` tests in one call (a realistic step takes a few)."""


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
    ``2 * length`` (in line). The relative motion is therefore sampled on the grid ``i / n`` so
    that consecutive samples are at most ``width`` apart (the corners' turning counted in, at
    most one full turn per car); unless the centres come within two half-diagonals of each
    other no sample is taken. The end poses are the caller's to check.

    The work is bounded whatever the motion: only the grid points whose centres come within
    reach are tested (the others cannot overlap, so the answer is that of the whole grid), and
    at most :data:`SWEPT_SAMPLES_MAX` of them, evenly spread (reached only by a car thousands of
    times longer than wide).
    """
    p_s, p_d = a0[0] - b0[0], a0[1] - b0[1]  # relative position at the start ...
    rel_s, rel_d = (a1[0] - b1[0]) - p_s, (a1[1] - b1[1]) - p_d  # ... and its change
    half_diagonal = 0.5 * math.hypot(length, width)
    moved2 = rel_s * rel_s + rel_d * rel_d
    # Cheap rejection: the centres never come within twice the half-diagonal during the step.
    t_close = -(p_s * rel_s + p_d * rel_d) / moved2 if moved2 > 0.0 else 0.0
    t = clip(t_close, 0.0, 1.0)
    if (p_s + t * rel_s) ** 2 + (p_d + t * rel_d) ** 2 >= 4.0 * half_diagonal * half_diagonal:
        return False
    full_turn = 2.0 * math.pi
    turn = (smaller(abs(a1[2] - a0[2]), full_turn) + smaller(abs(b1[2] - b0[2]), full_turn)) * half_diagonal
    n = math.ceil((math.sqrt(moved2) + turn) / width)
    first, last = 1, n - 1
    if moved2 > 0.0:
        # The grid points within reach: centres closer than two half-diagonals, plus a width of
        # slack for rounding, lie within ``half`` of the closest approach ``t_close``.
        reach = 2.0 * half_diagonal + width
        miss2 = (p_s + t_close * rel_s) ** 2 + (p_d + t_close * rel_d) ** 2
        half = math.sqrt(max(reach * reach - miss2, 0.0) / moved2)
        first = max(first, math.floor((t_close - half) * n))
        last = min(last, math.ceil((t_close + half) * n))
    stride = max(1, -(-(last - first + 1) // SWEPT_SAMPLES_MAX))
    for i in range(first, last + 1, stride):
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
