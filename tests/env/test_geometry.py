"""Oriented-rectangle overlap (against highway-env's own SAT test), clearance and the swept check."""

import math

import numpy as np
import pytest

from gp_overtake_env.geometry import (
    rectangle_clearance,
    rectangle_corners,
    rectangles_overlap,
    swept_rectangles_overlap,
)

L, W = 5.0, 2.0


def _closed(corners):
    return np.vstack([corners, corners[:1]])


def test_overlap_agrees_with_highway_env_on_random_poses():
    are_polygons_intersecting = pytest.importorskip("highway_env.utils").are_polygons_intersecting
    rng = np.random.default_rng(0)
    agree = overlaps = 0
    n = 4000
    for _ in range(n):
        a = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        b = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        length, width = rng.uniform(1, 6), rng.uniform(0.5, 3)
        ours = rectangles_overlap(a, b, length, width)
        pa, pb = (_closed(rectangle_corners(*p, length, width)) for p in (a, b))
        theirs, _, _ = are_polygons_intersecting(pa, pb, np.zeros(2), np.zeros(2))
        agree += ours == theirs
        overlaps += ours
    assert agree == n
    assert 0.3 * n < overlaps < 0.9 * n  # both outcomes well represented


def test_overlap_agrees_with_highway_env_for_road_aligned_cars():
    """The env's typical case: small headings, cars near each other on the road."""
    are_polygons_intersecting = pytest.importorskip("highway_env.utils").are_polygons_intersecting
    rng = np.random.default_rng(1)
    for _ in range(3000):
        a = (rng.uniform(-8, 8), rng.uniform(-4, 4), rng.uniform(-0.3, 0.3))
        b = (0.0, rng.uniform(-4, 4), rng.uniform(-0.05, 0.05))
        pa, pb = (_closed(rectangle_corners(*p, L, W)) for p in (a, b))
        theirs, _, _ = are_polygons_intersecting(pa, pb, np.zeros(2), np.zeros(2))
        assert rectangles_overlap(a, b, L, W) == theirs


def test_corners():
    c = rectangle_corners(10.0, 1.0, 0.0, L, W)
    np.testing.assert_allclose(c, [[7.5, 0.0], [12.5, 0.0], [12.5, 2.0], [7.5, 2.0]])
    r = rectangle_corners(0.0, 0.0, math.pi / 2, L, W)
    np.testing.assert_allclose(r, [[1.0, -2.5], [1.0, 2.5], [-1.0, 2.5], [-1.0, -2.5]], atol=1e-12)


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ((0.0, 0.0, 0.0), (7.0, 0.0, 0.0), 2.0),  # in line, 2 m bumper to bumper
        ((0.0, 0.0, 0.0), (0.0, 3.0, 0.0), 1.0),  # side by side, 1 m apart
        ((0.0, 0.0, 0.0), (7.0, 3.0, 0.0), math.hypot(2.0, 1.0)),  # corner to corner
        ((0.0, 0.0, 0.0), (6.0, 0.0, math.pi / 2), 2.5),  # b crosswise: its half-length along s is 1
        ((0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 0.0),  # overlap
        ((0.0, 0.0, 0.3), (1.0, 1.0, -0.2), 0.0),  # overlap, rotated
    ],
)
def test_clearance_hand_cases(a, b, expected):
    assert rectangle_clearance(a, b, L, W) == pytest.approx(expected, abs=1e-12)
    assert rectangle_clearance(b, a, L, W) == pytest.approx(expected, abs=1e-12)


def test_clearance_zero_exactly_on_overlap_and_positive_otherwise():
    rng = np.random.default_rng(2)
    for _ in range(800):
        a = (rng.uniform(-6, 6), rng.uniform(-4, 4), rng.uniform(-1, 1))
        b = (0.0, 0.0, rng.uniform(-1, 1))
        c = rectangle_clearance(a, b, L, W)
        if rectangles_overlap(a, b, L, W):
            assert c == 0.0
        else:
            assert c >= 0.0
            # Brute force: distance between densely sampled boundaries is never below it.
            assert _sampled_distance(a, b) >= c - 1e-9
            assert _sampled_distance(a, b) <= c + 0.05


def _sampled_distance(a, b, n=40):
    def boundary(p):
        corners = rectangle_corners(*p, L, W)
        t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        return np.vstack([corners[i] + t * (corners[(i + 1) % 4] - corners[i]) for i in range(4)])

    pa, pb = boundary(a), boundary(b)
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=-1)))


def test_touching_is_not_overlap():
    assert not rectangles_overlap((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), L, W)
    assert rectangles_overlap((0.0, 0.0, 0.0), (5.0 - 1e-9, 0.0, 0.0), L, W)


def test_swept_check_catches_a_drive_through():
    ev0, ev1 = (0.0, 0.0, 0.0), (30.0, 0.0, 0.0)  # 30 m in one step
    tv0, tv1 = (15.0, 0.5, 0.0), (17.0, 0.5, 0.0)
    assert not rectangles_overlap(ev0, tv0, L, W) and not rectangles_overlap(ev1, tv1, L, W)
    assert swept_rectangles_overlap(ev0, ev1, tv0, tv1, L, W)
    # Beside it, with a lateral gap: no collision.
    assert not swept_rectangles_overlap(ev0, ev1, (15.0, 2.5, 0.0), (17.0, 2.5, 0.0), L, W)
    # Moving together: no relative motion, nothing to sample.
    assert not swept_rectangles_overlap(ev0, (10.0, 0.0, 0.0), (6.0, 0.0, 0.0), (16.0, 0.0, 0.0), L, W)
