"""Procedural circuits: deterministic, closed exactly, bounded curvature, made of straights and arcs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gp_overtake_env import tracks
from gp_overtake_env.errors import ConfigError

SEEDS = range(8)


def test_same_seed_same_track_other_seed_other_track():
    a, b, c = tracks.procedural(3), tracks.procedural(3), tracks.procedural(4)
    assert a is not b
    assert a.length == b.length and a.name == "procedural-3"
    s = a.s_grid
    assert np.array_equal(a.curvature(s), b.curvature(s))
    assert np.array_equal(a.position(s), b.position(s))
    assert a.length != c.length
    assert tracks.procedural(3, name="mine").name == "mine"


@pytest.mark.parametrize("seed", SEEDS)
def test_closed_smooth_and_bounded(seed):
    track = tracks.procedural(seed)
    assert track.closed
    s = track.s_grid
    h = track.ds
    # closure of the underlying curve: Simpson chords of the heading table sum to zero and
    # match the node positions (the closure was not forced by a visible correction)
    z = lambda v: np.exp(1j * np.asarray(track.heading(v)))  # noqa: E731
    chords = h / 6.0 * (z(s) + 4.0 * z(s + 0.5 * h) + z(s + h - 1e-12))
    p = track.position(s)
    nodes = p[:, 0] + 1j * p[:, 1]
    assert np.abs(np.roll(nodes, -1) - nodes - chords).max() < 1e-6
    assert abs(chords.sum()) < 1e-3
    # end position == start, heading continuous across the seam (modulo 2π)
    end = track.position(track.length - 1e-9)
    assert np.hypot(*(end - track.position(0.0))) < 1e-6
    assert track.heading(track.length - 1e-9) - 2 * math.pi == pytest.approx(track.heading(0.0), abs=1e-6)
    assert track.total_turn == pytest.approx(2 * math.pi, abs=1e-12)
    k = track.curvature(s)
    assert np.sum(k) * h == pytest.approx(2 * math.pi, abs=1e-3)
    # curvature continuous (clothoid ramps) and bounded by 1 / r_min
    assert track.max_curvature <= 1.0 / 15.0 + 1e-12
    assert np.abs(np.diff(k)).max() < 1.0 / 15.0 / 5.0 * h + 1e-12
    # both straights and corners, both directions
    assert np.mean(k == 0.0) > 0.2
    assert k.max() > 0.02
    assert track.width_left(0.0) == track.width_right(0.0) == 6.0


@pytest.mark.parametrize("seed", SEEDS)
def test_does_not_touch_itself(seed):
    track = tracks.procedural(seed)
    p = track.position(np.arange(0.0, track.length, 1.0))
    clearance = 13.0
    pairs = cKDTree(p).query_pairs(clearance, output_type="ndarray")
    gap = np.abs(pairs[:, 0] - pairs[:, 1]).astype(float)
    gap = np.minimum(gap, len(p) - gap)
    assert np.all(gap < 4 * 14.0 + 2.0)


def test_options():
    wide = tracks.procedural(1, r_min=25.0, width=16.0, corners=(4, 5), ds=1.0)
    assert wide.max_curvature <= 1.0 / 25.0 + 1e-12
    assert wide.min_width == pytest.approx(16.0)
    assert wide.ds == pytest.approx(1.0, rel=0.01)
    rng = np.random.default_rng(0)
    s = rng.uniform(0, wide.length, 200)
    d = rng.uniform(-6, 6, 200)
    X, Y, _ = wide.to_world(s, d)
    s2, d2 = wide.to_frenet(X, Y, s_hint=s)
    assert np.abs((s2 - s + wide.length / 2) % wide.length - wide.length / 2).max() < 1e-6
    assert np.abs(d2 - d).max() < 1e-6


@pytest.mark.parametrize(
    "options",
    [
        {"r_min": 0.0},
        {"r_min": 50.0, "r_max": 20.0},
        {"width": -1.0},
        {"corners": (2, 5)},
        {"chicane_prob": 2.0},
    ],
)
def test_bad_options(options):
    with pytest.raises(ConfigError, match="procedural"):
        tracks.procedural(0, **options)
