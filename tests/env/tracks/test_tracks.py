"""The shipped circuits and ``tracks.load``: every circuit loads, is faithful to its raw points,
is geometrically consistent (Frenet round trip, ∫κ, dψ/ds = κ) and periodic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gp_overtake_env import tracks
from gp_overtake_env.errors import ConfigError

SHIPPED = tracks.available()[:-1]
FIGURE_EIGHT = {"Suzuka"}  # the lap crosses itself (bridge): total turn 0


def _raw(name: str) -> np.ndarray:
    return np.loadtxt(tracks.data_dir() / f"{name}.csv", delimiter=",", comments="#")


def _raw_curvature(p: np.ndarray) -> np.ndarray:
    """Circumcircle curvature of consecutive raw points (closed)."""
    a, c = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
    cross = (p - a)[:, 0] * (c - p)[:, 1] - (p - a)[:, 1] * (c - p)[:, 0]
    norms = np.linalg.norm(p - a, axis=1) * np.linalg.norm(c - p, axis=1) * np.linalg.norm(c - a, axis=1)
    return 2.0 * cross / norms


def test_available_lists_the_25_circuits_sorted_then_straight():
    names = tracks.available()
    assert names[-1] == "straight"
    assert list(SHIPPED) == sorted(SHIPPED)
    assert len(SHIPPED) == 25
    assert {"Monza", "Spa", "Suzuka", "IMS", "Norisring"} <= set(SHIPPED)
    assert (tracks.data_dir() / "LICENSE").is_file()


def test_load_is_case_insensitive_and_cached():
    monza = tracks.load("Monza")
    assert tracks.load("monza") is monza
    assert tracks.load(" MONZA ") is monza
    assert monza.name == "Monza" and monza.closed


def test_unknown_name_lists_the_available_tracks():
    with pytest.raises(ConfigError, match="unknown track 'Monaco'") as info:
        tracks.load("Monaco")
    assert "Monza" in str(info.value) and "straight" in str(info.value)


def test_tables_are_read_only():
    spa = tracks.load("Spa")
    with pytest.raises(ValueError):
        spa._kappa[0] = 1.0


@pytest.mark.parametrize("name", SHIPPED)
def test_circuit(name):
    """All per-circuit checks in one test, so that each worker builds a circuit at most once."""
    track = tracks.load(name)
    _check_faithful_to_raw_points(track, name)
    _check_geometry_consistent(track, name)
    _check_frenet_round_trip(track)


def _check_faithful_to_raw_points(track, name):
    raw = _raw(name)
    p = raw[:, :2]
    raw_length = np.hypot(*(np.roll(p, -1, axis=0) - p).T).sum()
    assert track.length == pytest.approx(raw_length, rel=0.01)
    # the smoothed line stays within 0.5 m of every raw point (dense sample, independent of to_frenet)
    dense = track.position(np.linspace(0.0, track.length, int(track.length / 0.1), endpoint=False))
    deviation, _ = cKDTree(dense).query(p)
    assert deviation.max() < 0.5
    # curvature plausible: no radius under 5 m, tightest corner not smoothed away
    k_raw = np.abs(_raw_curvature(p)).max()
    assert track.max_curvature < 0.2
    assert 0.8 * k_raw <= track.max_curvature <= 1.25 * k_raw
    # no spikes: the curvature's slope stays within twice the raw data's (5 m differences)
    k = track.curvature(track.s_grid)
    assert np.abs(np.diff(k)).max() / track.ds < 2.0 * np.abs(np.diff(_raw_curvature(p))).max() / 5.0 + 0.005
    # widths: positive, close to the data's total width
    total = track.width_left(track.s_grid) + track.width_right(track.s_grid)
    assert track.min_width > 5.0
    assert total.mean() == pytest.approx((raw[:, 2] + raw[:, 3]).mean(), rel=0.02)


def _check_geometry_consistent(track, name):
    s = track.s_grid
    k = track.curvature(s)
    turn = np.sum(k) * track.ds  # periodic trapezoid rule
    expected = 0.0 if name in FIGURE_EIGHT else math.copysign(2 * math.pi, turn)
    assert turn == pytest.approx(expected, abs=2e-3)
    assert track.total_turn == pytest.approx(expected, abs=1e-12)
    # the curvature table is the derivative of the geometric heading
    psi = np.unwrap(track.heading(s))
    assert np.abs(np.gradient(psi, track.ds) - k)[3:-3].max() < 2e-3
    # the heading is the direction of motion of position()
    mid = s[:-1] + 0.5 * track.ds
    step = track.position(s[1:]) - track.position(s[:-1])
    direction_error = (np.arctan2(step[:, 1], step[:, 0]) - track.heading(mid) + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(direction_error).max() < 1e-3
    # node spacing: the chord of an arc of length ds, ds·(1 - κ²ds²/24)
    k_mid = 0.5 * (k[1:] + k[:-1])
    chord = track.ds * (1 - k_mid**2 * track.ds**2 / 24)
    assert np.abs(np.hypot(*step.T) / chord - 1).max() < 1e-5


def _check_frenet_round_trip(track):
    rng = np.random.default_rng(1)
    s = rng.uniform(0.0, track.length, 400)
    left = rng.random(400) < 0.5
    d = rng.uniform(0.0, 0.8, 400) * np.where(left, track.width_left(s), -track.width_right(s))
    phi = rng.uniform(-0.5, 0.5, 400)
    X, Y, psi = track.to_world(s, d, phi)
    assert psi == pytest.approx(track.heading(s) + phi, abs=1e-12)
    s2, d2 = track.to_frenet(X, Y, s_hint=s + rng.uniform(-10.0, 10.0, 400))
    ds = (s2 - s + 0.5 * track.length) % track.length - 0.5 * track.length
    assert np.abs(ds).max() < 1e-6 and np.abs(d2 - d).max() < 1e-6
    assert np.all((s2 >= 0) & (s2 < track.length))


@pytest.mark.parametrize("name", ["Spa", "Monza", "Shanghai"])
def test_global_projection_finds_the_foot_point(name):
    track = tracks.load(name)
    rng = np.random.default_rng(2)
    s = rng.uniform(0.0, track.length, 300)
    d = rng.uniform(-0.5, 0.5, 300) * track.min_width
    X, Y, _ = track.to_world(s, d)
    s2, d2 = track.to_frenet(X, Y)
    ds = (s2 - s + 0.5 * track.length) % track.length - 0.5 * track.length
    assert np.abs(ds).max() < 1e-6 and np.abs(d2 - d).max() < 1e-6
    # scalar in, floats out
    s1, d1 = track.to_frenet(float(X[0]), float(Y[0]))
    assert isinstance(s1, float) and isinstance(d1, float)
    assert s1 == pytest.approx(s[0], abs=1e-6)


def test_left_is_positive_d_and_kappa():
    # a left-handed (anticlockwise) circuit: the left normal points into the corner
    track = tracks.load("IMS")  # an anticlockwise oval
    assert track.total_turn > 0
    s = track.s_grid[np.argmax(track.curvature(track.s_grid))]
    x0, y0, _ = track.to_world(s, 0.0)
    xl, yl, _ = track.to_world(s, 1.0)
    xf, yf, _ = track.to_world(s + 1.0, 0.0)
    # (forward) x (left) has a positive z-component
    assert (xf - x0) * (yl - y0) - (yf - y0) * (xl - x0) > 0


@pytest.mark.parametrize("name", ["Spa", "Norisring", "Suzuka"])
def test_periodicity_and_fast_paths(name):
    track = tracks.load(name)
    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, track.length, 200)
    for shift in (track.length, -track.length, 3 * track.length):
        assert track.curvature(s + shift) == pytest.approx(track.curvature(s), abs=1e-9)
        assert track.width_left(s + shift) == pytest.approx(track.width_left(s), abs=1e-9)
        assert track.position(s + shift) == pytest.approx(track.position(s), abs=1e-6)
        assert track.wrap(float(s[0] + shift)) == pytest.approx(float(s[0]), abs=1e-9)
    assert track.wrap(-1e-20) == 0.0 and 0.0 <= track.wrap(-1e-9) < track.length
    fast = np.array([track.kappa_at(float(v)) for v in s])
    assert fast == pytest.approx(track.curvature(s), abs=1e-12)
    assert isinstance(track.kappa_at(12.3), float)
    widths = np.array([track.widths_at(float(v)) for v in s])
    assert widths[:, 0] == pytest.approx(track.width_left(s), abs=1e-12)
    assert widths[:, 1] == pytest.approx(track.width_right(s), abs=1e-12)
    # seam: continuous position, heading continuous modulo the lap's turn
    eps = 1e-7
    assert track.position(track.length - eps) == pytest.approx(track.position(0.0), abs=1e-5)
    assert track.heading(track.length - eps) - track.total_turn == pytest.approx(track.heading(0.0), abs=1e-5)
    assert track.kappa_at(track.length - eps) == pytest.approx(track.kappa_at(0.0), abs=1e-6)


def test_curvature_preview_and_grip_limit():
    track = tracks.load("Monza")
    for count in (10, 100):
        preview = track.curvature_preview(1000.0, count, 2.5)
        assert preview.shape == (count,)
        assert preview == pytest.approx(track.curvature(1000.0 + 2.5 * np.arange(1, count + 1)), abs=1e-12)
    v = track.grip_speed_limit(a_lat_max=10.0, v_max=80.0)
    k = np.abs(track.curvature(track.s_grid))
    assert v.shape == track.s_grid.shape and v.max() <= 80.0
    tight = k > 10.0 / 80.0**2
    assert v[tight] == pytest.approx(np.sqrt(10.0 / k[tight]))
    assert np.all(v[~tight] == 80.0)
    assert v.min() == pytest.approx(math.sqrt(10.0 / track.max_curvature))


def test_scalar_inputs_give_floats():
    track = tracks.load("Spa")
    for value in (track.curvature(5.0), track.width_left(5.0), track.width_right(5.0), track.heading(5.0)):
        assert isinstance(value, float)
    assert track.position(5.0).shape == (2,)
    assert track.position(np.zeros((3, 4))).shape == (3, 4, 2)
    X, Y, psi = track.to_world(5.0, 1.0, 0.1)
    assert all(isinstance(v, float) for v in (X, Y, psi))
    X, Y, psi = track.to_world(np.array([5.0, 6.0]), 1.0)
    assert X.shape == Y.shape == psi.shape == (2,)


@pytest.mark.parametrize("name", ["Monza", "Spa", "Suzuka"])
def test_one_point_to_world_matches_the_vectorised_one(name):
    """The env's collision check converts single points on a pure-Python path; it must agree with
    the numpy one (including before the start line and after a lap, and at the nodes)."""
    track = tracks.load(name)
    rng = np.random.default_rng(3)
    s = np.concatenate([rng.uniform(-20.0, 2.5 * track.length, 300), track.s_grid[:50], [track.length]])
    d, phi = rng.uniform(-8.0, 8.0, s.size), rng.uniform(-3.0, 3.0, s.size)
    X, Y, psi = track.to_world(s, d, phi)
    one = np.array(
        [track.to_world(a, b, c) for a, b, c in zip(s.tolist(), d.tolist(), phi.tolist(), strict=True)]
    )
    np.testing.assert_allclose(one, np.column_stack([X, Y, psi]), rtol=0, atol=1e-10)
