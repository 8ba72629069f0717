"""Seeded procedural circuits: straights, clothoid-entered arcs and chicanes, closed exactly.

Construction (one attempt; a seeded ``numpy`` generator draws everything, so the same seed
and options always give the identical track):

1. Corners: ``n`` turns (a quarter of them right-handers) with angles 25–120°, the left turns
   scaled so the signed total is exactly ``+2π`` (an anticlockwise lap); each has a radius
   ``R`` log-uniform in ``[r_min, r_max]`` and linear curvature ramps (clothoids) of 10–40 m
   in and out, so ``κ(s)`` is continuous, piecewise linear and ``|κ| ≤ 1/r_min``.
2. Between corners a straight; with probability ``chicane_prob`` a chicane follows it (two
   opposite 15–40° turns of radius ``[r_min, 3 r_min]`` around a 0–15 m straight).
3. Closing: the straights' headings do not depend on their lengths, so the end-point error is
   linear in them; a linear program (HiGHS) picks lengths in ``[min_straight, max_straight]``
   closest (L1) to their drawn values that close the loop. The remaining quadrature error
   (~1e-4 m) is removed by a linear drift correction of the positions.
4. Rejected (and redrawn) if the LP is infeasible or the lap comes within ``width + 2`` m of
   itself away from the neighbourhood (a crossing or touching track).

Heading, curvature and position are tabulated on a uniform grid (``ψ`` integrated exactly
from the piecewise-linear ``κ``, positions by Simpson's rule) and wrapped in a :class:`Track`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import cKDTree

from gp_overtake_env.errors import ConfigError
from gp_overtake_env.tracks.track import FloatArray, Track

Profile = tuple[FloatArray, FloatArray]
"""A piecewise-linear curvature profile: breakpoints ``s`` (non-decreasing, from 0) and ``κ``."""


def _corner(theta: float, radius: float, ramp: float) -> Profile:
    """Signed turn ``theta`` [rad] at ``radius`` with ramps of (at most) ``ramp`` metres."""
    k0 = math.copysign(1.0 / radius, theta)
    ramp = min(ramp, abs(theta) * radius)
    arc = abs(theta) * radius - ramp  # turn = k0 * (arc + ramp)
    return np.array([0.0, ramp, ramp + arc, 2 * ramp + arc]), np.array([0.0, k0, k0, 0.0])


def _straight(length: float) -> Profile:
    return np.array([0.0, length]), np.array([0.0, 0.0])


def _heading(profile: Profile, s: FloatArray) -> FloatArray:
    """``ψ(s) = ∫₀ˢ κ`` exactly for the piecewise-linear ``κ`` (``ψ(0) = 0``)."""
    sb, kb = profile
    seg = np.diff(sb)
    psi_b = np.concatenate([[0.0], np.cumsum(0.5 * (kb[:-1] + kb[1:]) * seg)])
    j = np.clip(np.searchsorted(sb, s, side="right") - 1, 0, len(sb) - 2)
    t = s - sb[j]
    slope = np.divide(kb[j + 1] - kb[j], seg[j], out=np.zeros_like(t), where=seg[j] > 0)
    return np.asarray(psi_b[j] + kb[j] * t + 0.5 * slope * t * t, dtype=np.float64)


def _displacement(profile: Profile) -> tuple[complex, float]:
    """End-point displacement (as ``x + iy``) and turn of a piece starting at heading 0."""
    length = float(profile[0][-1])
    if length <= 0:
        return 0j, 0.0
    m = 2 * max(4, math.ceil(length / 0.1))
    s = np.linspace(0.0, length, m + 1)
    z = np.exp(1j * _heading(profile, s))
    w = np.ones(m + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return complex(np.dot(w, z) * length / (3 * m)), float(_heading(profile, np.array([length]))[0])


def _concat(pieces: list[Profile]) -> Profile:
    """Chain profiles (each starts and ends at ``κ = 0``) into one."""
    sb: list[float] = [0.0]
    kb: list[float] = [0.0]
    for s, k in pieces:
        offset = sb[-1]
        sb.extend(offset + s[1:])
        kb.extend(k[1:])
    return np.array(sb), np.array(kb)


Element = Profile | float
"""A layout element: a fixed profile, or an adjustable straight given by its nominal length."""


def _layout(
    rng: np.random.Generator, corners: tuple[int, int], r_min: float, r_max: float, chicane_prob: float
) -> list[Element] | None:
    """Draw corners and chicanes; ``None`` if the angles cannot be scaled to ``2π``."""
    n = int(rng.integers(corners[0], corners[1] + 1))
    theta = np.radians(rng.uniform(25.0, 120.0, n))
    sign = np.where(rng.random(n) < 0.25, -1.0, 1.0)
    pos, neg = theta[sign > 0].sum(), theta[sign < 0].sum()
    if pos <= 0:
        return None
    theta = np.where(sign > 0, theta * (2 * math.pi + neg) / pos, theta)
    if theta.max() > math.radians(170.0):
        return None
    elements: list[Element] = []
    for k in range(n):
        elements.append(float(rng.uniform(40.0, 400.0)))
        if rng.random() < chicane_prob:
            first = math.radians(rng.uniform(15.0, 40.0)) * (1 if rng.random() < 0.5 else -1)
            radius = r_min * rng.uniform(1.0, 3.0)
            ramp = rng.uniform(5.0, 15.0)
            elements += [
                _corner(first, radius, ramp),
                _straight(rng.uniform(0.0, 15.0)),
                _corner(-first, radius, ramp),
            ]
            elements.append(float(rng.uniform(20.0, 100.0)))
        radius = r_min * math.exp(rng.uniform(0.0, math.log(r_max / r_min)))
        elements.append(_corner(float(sign[k] * theta[k]), radius, float(rng.uniform(10.0, 40.0))))
    return elements


def _close(elements: list[Element], min_straight: float, max_straight: float) -> list[Profile] | None:
    """Choose the adjustable straights' lengths so the lap closes; ``None`` if impossible."""
    heading, fixed = 0.0, 0j
    dirs: list[complex] = []
    nominal: list[float] = []
    for e in elements:
        if isinstance(e, float):
            dirs.append(complex(math.cos(heading), math.sin(heading)))
            nominal.append(e)
        else:
            disp, turn = _displacement(e)
            fixed += disp * complex(math.cos(heading), math.sin(heading))
            heading += turn
    u = np.array(dirs)
    nom = np.clip(np.array(nominal), min_straight, max_straight)
    target = -fixed - complex(np.dot(nom, u))
    m = len(nom)
    a_eq = np.vstack([np.concatenate([u.real, -u.real]), np.concatenate([u.imag, -u.imag])])
    bounds = [(0.0, max_straight - v) for v in nom] + [(0.0, v - min_straight) for v in nom]
    res = linprog(np.ones(2 * m), A_eq=a_eq, b_eq=[target.real, target.imag], bounds=bounds, method="highs")
    if res.status != 0:
        return None
    lengths = iter(nom + res.x[:m] - res.x[m:])
    return [_straight(float(next(lengths))) if isinstance(e, float) else e for e in elements]


def _touches_itself(x: FloatArray, y: FloatArray, ds: float, clearance: float) -> bool:
    step = max(1, int(2.0 / ds))
    pts = np.column_stack([x[::step], y[::step]])
    n = len(pts)
    pairs = cKDTree(pts).query_pairs(clearance, output_type="ndarray")
    if len(pairs) == 0:
        return False
    gap = np.abs(pairs[:, 0] - pairs[:, 1])
    gap = np.minimum(gap, n - gap) * step * ds
    return bool(np.any(gap > 4.0 * clearance))


def procedural(
    seed: int,
    *,
    r_min: float = 15.0,
    r_max: float = 150.0,
    width: float = 12.0,
    corners: tuple[int, int] = (6, 11),
    chicane_prob: float = 0.3,
    min_straight: float = 20.0,
    max_straight: float = 1000.0,
    ds: float = 0.5,
    name: str | None = None,
    max_tries: int = 200,
) -> Track:
    """A seeded random closed circuit (anticlockwise, ``∫κ ds = 2π``, ``max|κ| ≤ 1/r_min``).

    ``width`` is the total width (``width/2`` each side); ``corners`` the inclusive range of
    the number of main corners. Same arguments → identical track. :class:`ConfigError` on
    invalid options or when ``max_tries`` draws all fail (too tight a setting).
    """
    if not (0 < r_min <= r_max and width > 0 and ds > 0 and 0 <= chicane_prob <= 1):
        raise ConfigError(
            "procedural track: need 0 < r_min <= r_max, width > 0, ds > 0, 0 <= chicane_prob <= 1"
        )
    if not (3 <= corners[0] <= corners[1] and 0 < min_straight < max_straight):
        raise ConfigError(
            "procedural track: need 3 <= corners[0] <= corners[1] and 0 < min_straight < max_straight"
        )
    rng = np.random.default_rng(seed)
    for _ in range(max_tries):
        elements = _layout(rng, corners, r_min, r_max, chicane_prob)
        pieces = None if elements is None else _close(elements, min_straight, max_straight)
        if pieces is None:
            continue
        profile = _concat(pieces)
        length = float(profile[0][-1])
        count = round(length / ds)
        h = length / count
        s = np.arange(count + 1, dtype=np.float64) * h
        psi = _heading(profile, s)
        z_mid = np.exp(1j * _heading(profile, s[:-1] + 0.5 * h))
        z = np.exp(1j * psi)
        steps = h / 6.0 * (z[:-1] + 4.0 * z_mid + z[1:])
        pos = np.concatenate([[0j], np.cumsum(steps)])
        pos -= pos[-1] * np.arange(count + 1) / count  # drift correction: pos[count] == pos[0]
        x, y = pos.real[:-1], pos.imag[:-1]
        if _touches_itself(x, y, h, width + 2.0):
            continue
        kappa = np.interp(s[:-1], *profile)
        half = np.full(count, 0.5 * width)
        return Track(name or f"procedural-{seed}", length, x, y, psi[:-1], kappa, half, half)
    raise ConfigError(
        f"procedural track: no valid circuit in {max_tries} draws for seed {seed} (options too tight?)"
    )
