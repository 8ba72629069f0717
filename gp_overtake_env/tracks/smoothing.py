"""Building a :class:`Track` from raw centre-line points: reading, checking, smoothing.

The CSV format (TUMFTM racetrack-database): comment lines start with ``#``; each data line is
``x_m, y_m, w_tr_right_m, w_tr_left_m`` (the RIGHT width first), one point every few metres
of a closed lap; the last point should not repeat the first (a repeat is dropped).

Smoothing: the centre line is a periodic quintic smoothing spline (FITPACK ``splprep``,
``per=1``, ``k=5``, parameterised by chord length) with smoothing factor ``s = n·σ²``, i.e. an
RMS residual of about ``σ`` [m] (``smoothing=σ``, default :data:`DEFAULT_SMOOTHING`). The
shipped data are already smooth at the metre scale but their curvature (second differences of
5 m samples) has spikes in hairpins; an interpolating spline (``σ = 0``) shows kinks at every
point, ``σ = 0.05 m`` removes them while keeping the tightest corners at their measured radius
(8–25 m) and the smoothed line within ~0.35 m of every raw point; ``σ ≥ 0.2 m`` moves it by
up to 1.7 m and starts to round hairpins off. The spline is resampled uniformly in arc length
(its exact arc length, by Gauss–Legendre quadrature) at ``ds ≈`` :data:`DEFAULT_DS`.

Widths: the edges are kept where the data put them (``raw point ± w·n``): each raw width is
shifted by the raw point's lateral offset from the smoothed line, interpolated onto the grid
and smoothed by a periodic Gaussian of standard deviation ``width_smoothing`` [m].
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import splev, splprep
from scipy.ndimage import gaussian_filter1d

from gp_overtake_env.errors import ConfigError
from gp_overtake_env.tracks.track import FloatArray, Track

DEFAULT_SMOOTHING = 0.05
"""RMS residual ``σ`` [m] of the centre-line smoothing spline (see the module docstring)."""
DEFAULT_DS = 0.5
"""Target spacing of the lookup tables [m] (the exact ``ds`` divides the lap evenly)."""
DEFAULT_WIDTH_SMOOTHING = 5.0
"""Standard deviation [m] of the periodic Gaussian that smooths the widths."""
MIN_POINTS = 20
"""Fewest points a closed lap may have."""
MAX_CURVATURE = 0.5
"""Largest plausible ``|κ|`` after smoothing [1/m] (radius 2 m); more means bad points."""

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(4)


@dataclass(frozen=True)
class RawTrack:
    """The checked points of a CSV: ``(n, 2)`` positions and the right/left widths [m]."""

    xy: FloatArray
    w_right: FloatArray
    w_left: FloatArray


class SmoothedTrack(Track):
    """A :class:`Track` built from raw points; also records how far it is from them."""

    raw_deviation: float
    """Largest distance of a raw point from the smoothed centre line [m]."""
    raw_length: float
    """Length of the raw closed polyline [m]."""


def read_track_csv(path: str | os.PathLike[str]) -> RawTrack:
    """Read and check a track CSV; :class:`ConfigError` naming the file, line and problem."""
    where = os.fspath(path)
    try:
        with open(where, encoding="utf-8") as fh:
            lines = fh.readlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"track file {where!r}: cannot read it ({exc})") from exc
    rows: list[list[float]] = []
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = text.split(",")
        if len(fields) != 4:
            raise ConfigError(
                f"track file {where!r} line {number}: expected 4 columns "
                f"(x_m, y_m, w_tr_right_m, w_tr_left_m), got {len(fields)}"
            )
        try:
            values = [float(f) for f in fields]
        except ValueError as exc:
            raise ConfigError(f"track file {where!r} line {number}: not a number ({text!r})") from exc
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"track file {where!r} line {number}: non-finite value (NaN or inf)")
        if values[2] <= 0 or values[3] <= 0:
            raise ConfigError(
                f"track file {where!r} line {number}: widths must be > 0, got {values[2]:g}, {values[3]:g}"
            )
        rows.append(values)
    data = np.array(rows, dtype=np.float64).reshape(-1, 4)
    if len(data) > 1 and np.array_equal(data[0, :2], data[-1, :2]):
        data = data[:-1]  # a closing repeat of the first point
    if len(data) < MIN_POINTS:
        raise ConfigError(f"track file {where!r}: too few points ({len(data)} < {MIN_POINTS})")
    seg = np.hypot(*(np.roll(data[:, :2], -1, axis=0) - data[:, :2]).T)
    if seg.min() <= 1e-6:
        i = int(np.argmin(seg))
        raise ConfigError(f"track file {where!r}: points {i} and {(i + 1) % len(data)} (data rows) coincide")
    return RawTrack(xy=data[:, :2].copy(), w_right=data[:, 2].copy(), w_left=data[:, 3].copy())


def _arc_length_table(tck: object, period: float, step: float) -> tuple[FloatArray, FloatArray]:
    """Parameter grid ``u_j`` and the spline's exact arc length ``S(u_j)`` from ``u = 0``."""
    m = max(8, math.ceil(period / step))
    u = np.linspace(0.0, period, m + 1)
    half = 0.5 * (u[1] - u[0])
    mid = 0.5 * (u[:-1] + u[1:])
    nodes = mid[:, None] + half * _GL_NODES[None, :]
    dx, dy = splev(nodes.ravel(), tck, der=1)
    speed = np.hypot(dx, dy).reshape(nodes.shape)
    pieces = half * speed @ _GL_WEIGHTS
    return u, np.concatenate([[0.0], np.cumsum(pieces)])


def _invert_arc_length(tck: object, u_tab: FloatArray, s_tab: FloatArray, s: FloatArray) -> FloatArray:
    """Parameters ``u`` with ``S(u) = s``: table interpolation, then two Newton steps."""
    u = np.interp(s, s_tab, u_tab)
    for _ in range(2):
        j = np.clip(np.searchsorted(u_tab, u, side="right") - 1, 0, len(u_tab) - 2)
        half = 0.5 * (u - u_tab[j])
        nodes = (u_tab[j] + half)[:, None] + half[:, None] * _GL_NODES[None, :]
        dx, dy = splev(nodes.ravel(), tck, der=1)
        partial = s_tab[j] + half * (np.hypot(dx, dy).reshape(nodes.shape) @ _GL_WEIGHTS)
        dx, dy = splev(u, tck, der=1)
        u = u + (s - partial) / np.hypot(dx, dy)
    return np.asarray(u, dtype=np.float64)


OPEN_GAP_RATIO = 10.0
OPEN_GAP_MIN = 50.0
"""A lap whose last point is more than ``OPEN_GAP_RATIO`` median spacings and ``OPEN_GAP_MIN`` m from its
first is refused as not closed (the closing chord would be silently added; every shipped circuit closes
at one spacing). Figure-eights (Suzuka) and widths beyond a corner's radius (Norisring) are real: not
checked."""


def build_track(
    name: str,
    raw: RawTrack,
    *,
    ds: float = DEFAULT_DS,
    smoothing: float = DEFAULT_SMOOTHING,
    width_smoothing: float = DEFAULT_WIDTH_SMOOTHING,
) -> SmoothedTrack:
    """Smooth ``raw`` into a :class:`SmoothedTrack` (see the module docstring).

    Raises :class:`ConfigError` naming ``name`` when the options are invalid, the spline fit
    fails, the smoothed curvature exceeds :data:`MAX_CURVATURE` or a width ends up ``<= 0``.
    """
    for key, value in (("ds", ds), ("smoothing", smoothing), ("width_smoothing", width_smoothing)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"track {name!r}: option {key}={value!r} must be a finite number >= 0")
    if ds <= 0:
        raise ConfigError(f"track {name!r}: option ds={ds!r} must be > 0")
    xy = raw.xy
    n = len(xy)
    seg = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
    raw_length = float(seg.sum())
    spacing = float(np.median(seg))
    if seg[-1] > max(OPEN_GAP_RATIO * spacing, OPEN_GAP_MIN):
        raise ConfigError(
            f"track {name!r}: not a closed lap — its last point is {seg[-1]:.0f} m from its first (points "
            f"are {spacing:.1f} m apart): a circuit's centre line ends where it starts"
        )
    u_raw = np.concatenate([[0.0], np.cumsum(seg)])
    closed_pts = np.vstack([xy, xy[:1]])
    try:
        tck, _ = splprep(
            [closed_pts[:, 0], closed_pts[:, 1]], u=u_raw, per=1, k=5, s=n * smoothing**2, quiet=1
        )
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"track {name!r}: spline fit failed ({exc})") from exc
    u_tab, s_tab = _arc_length_table(tck, raw_length, step=1.0)
    length = float(s_tab[-1])
    count = max(MIN_POINTS, round(length / ds))
    s_nodes = np.arange(count, dtype=np.float64) * (length / count)
    u_nodes = _invert_arc_length(tck, u_tab, s_tab, s_nodes)
    x, y = splev(u_nodes, tck)
    dx, dy = splev(u_nodes, tck, der=1)
    ddx, ddy = splev(u_nodes, tck, der=2)
    kappa = (dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    psi = np.unwrap(np.arctan2(dy, dx))
    if not (np.isfinite(kappa).all() and np.isfinite(x).all()):
        raise ConfigError(f"track {name!r}: the smoothed centre line is not finite (degenerate points?)")
    worst = int(np.argmax(np.abs(kappa)))
    if abs(kappa[worst]) > MAX_CURVATURE:
        raise ConfigError(
            f"track {name!r}: implausible curvature |κ| = {abs(kappa[worst]):.3g} 1/m "
            f"(radius {1 / abs(kappa[worst]):.2g} m) at s = {s_nodes[worst]:.1f} m after smoothing "
            f"(limit {MAX_CURVATURE:g} 1/m): check the points there"
        )
    ones = np.ones(count)
    geometry = Track(name, length, x, y, psi, kappa, ones, ones)
    s_hint = np.interp(u_raw[:-1], u_tab, s_tab)
    s_raw, d_raw = geometry.to_frenet(xy[:, 0], xy[:, 1], s_hint=s_hint, window=10.0)
    w_left = _smooth_periodic(s_raw, raw.w_left + d_raw, length, count, width_smoothing)
    w_right = _smooth_periodic(s_raw, raw.w_right - d_raw, length, count, width_smoothing)
    if min(w_left.min(), w_right.min()) <= 0:
        raise ConfigError(f"track {name!r}: a width is <= 0 after smoothing (centre line outside the track?)")
    track = SmoothedTrack(name, length, x, y, psi, kappa, w_left, w_right)
    track.raw_deviation = float(np.max(np.abs(d_raw)))
    track.raw_length = raw_length
    return track


def _smooth_periodic(
    s: FloatArray, values: FloatArray, length: float, count: int, sigma: float
) -> FloatArray:
    """Values at scattered ``s`` interpolated onto the uniform periodic grid and smoothed."""
    order = np.argsort(s)
    grid = np.arange(count) * (length / count)
    on_grid = np.interp(grid, s[order], values[order], period=length)
    if sigma <= 0:
        return on_grid
    return np.asarray(gaussian_filter1d(on_grid, sigma * count / length, mode="wrap"), dtype=np.float64)
