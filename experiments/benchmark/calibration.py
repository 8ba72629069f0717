"""Calibration of a predicted TV position against the true one, per horizon step (SPEC §8). Pure numpy.

A prediction made at control step ``t`` gives the TV position's mean ``μ_k`` and std ``σ_k`` per
axis ``(x, y)`` for the steps ``t + k``, ``k = 0..N`` (``agent.diagnostics.tv_mean`` /
``sqrt(tv_var)`` at indices 0 and 2). At horizon step ``k`` (1..N) the true position ``p`` lies
outside the predicted ``β``-ellipse when

    z_x² + z_y² > η(β),   z = (p - μ_k) / σ_k,   η(β) = chi2.ppf(β, 2) = -2 ln(1 - β),

which, for a calibrated Gaussian prediction with independent axes, happens with probability
``1 - β``; and then ``E[z_x²] = E[z_y²] = 1`` (RMS ``z`` = 1 per axis: below 1 the prediction
is too wide, above 1 too narrow).

Which entries count (the SPEC's definition, made precise):

* control steps whose GP holds at least ``min_points`` (20) data points — a GP's first steps
  say nothing about its calibration; an agent without a GP (``gp_size`` 0 at every step, e.g.
  ``smpc_fixed``) has every step counted (``gp_sizes=None``): its model is the same from the
  first step on;
* horizon steps ``t + k`` within the episode (a prediction running past the end is censored);
* entries with a finite mean and ``σ_x, σ_y > 0`` finite: a deterministic prediction (``mpc``,
  ``σ = 0``) has no ellipse and is skipped, so ``mpc`` has no calibration at all.

The entries are not independent (successive predictions overlap, an episode's errors are
correlated): intervals that treat them as independent are optimistic.

:func:`calibration_counts` gives one episode's table, :func:`pool_tables` sums tables,
:func:`violation_shares` / :func:`rms_z` read them and :func:`verdict` checks the SPEC's target
(``1 - β ± 3`` points at every ``k``). The benchmark stores the table in every
:class:`~experiments.benchmark.rollout.EpisodeRecord` as ``calibration``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

CALIBRATION_BETAS: tuple[float, ...] = (0.9, 0.95, 0.99)
"""The ``β`` levels of every calibration table."""
MIN_GP_POINTS = 20
"""A step counts once the agent's GP holds at least this many points."""
TOLERANCE = 0.03
"""Calibrated: the violation share within ``1 - β ± TOLERANCE`` at every ``k``."""


def eta(beta: float) -> float:
    """``chi2.ppf(beta, 2)``: the squared radius of the ``beta``-ellipse of a 2-D Gaussian."""
    if not 0.0 < beta < 1.0:
        raise ValueError(f"beta must be in (0, 1), got {beta!r}")
    return float(chi2.ppf(beta, 2))


def table_columns(betas: Sequence[float] = CALIBRATION_BETAS) -> list[str]:
    """The column names of a calibration table: ``n``, ``out_<β>`` per β, ``sum_zx2``, ``sum_zy2``."""
    return ["n", *(f"out_{b:g}" for b in betas), "sum_zx2", "sum_zy2"]


def squared_z(
    means: np.ndarray, stds: np.ndarray, truth: np.ndarray, steps: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(valid, zx², zy²)``, each ``(T, N)`` over prediction step ``t`` and horizon step ``k = 1..N``.

    ``means``/``stds``: ``(T, N+1, 2)``; ``truth``: ``(L, 2)`` true positions at steps ``0..L-1``;
    ``steps``: ``(T,)`` bool, the prediction steps to count (None: all). ``valid`` marks the
    entries that count (see the module doc); ``z²`` is 0 where not valid.
    """
    means, stds, truth = (np.asarray(a, dtype=float) for a in (means, stds, truth))
    if means.ndim != 3 or means.shape[2] != 2 or means.shape[1] < 2:
        raise ValueError(f"means must be (T, N+1, 2) with N >= 1, got shape {means.shape}")
    if stds.shape != means.shape:
        raise ValueError(f"stds must have the shape of means {means.shape}, got {stds.shape}")
    if truth.ndim != 2 or truth.shape[1] != 2:
        raise ValueError(f"truth must be (L, 2), got shape {truth.shape}")
    n_t, n_k = means.shape[0], means.shape[1] - 1
    target = np.arange(n_t)[:, None] + np.arange(1, n_k + 1)[None, :]  # the step t + k
    in_episode = target < len(truth)
    p = truth[np.minimum(target, max(len(truth) - 1, 0))] if len(truth) else np.full((n_t, n_k, 2), np.nan)
    mu, sigma = means[:, 1:, :], stds[:, 1:, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (p - mu) / sigma
    valid = (
        in_episode
        & np.all(np.isfinite(sigma) & (sigma > 0.0), axis=2)
        & np.all(np.isfinite(mu) & np.isfinite(p), axis=2)
    )
    if steps is not None:
        steps = np.asarray(steps, dtype=bool)
        if steps.shape != (n_t,):
            raise ValueError(f"steps must be ({n_t},), got shape {steps.shape}")
        valid &= steps[:, None]
    z2 = np.square(np.where(valid[:, :, None], z, 0.0))  # 0 where not counted (NaN/inf dropped)
    return valid, z2[:, :, 0], z2[:, :, 1]


def calibration_counts(
    means: np.ndarray,
    stds: np.ndarray,
    truth: np.ndarray,
    gp_sizes: np.ndarray | Sequence[int] | None = None,
    min_points: int = MIN_GP_POINTS,
    betas: Sequence[float] = CALIBRATION_BETAS,
) -> np.ndarray:
    """One episode's calibration table: ``(N, 3 + len(betas))`` float, a row per ``k = 1..N``.

    Inputs (``T`` control steps, horizon ``N``):

    * ``means``, ``stds``: ``(T, N+1, 2)`` predicted mean and std of the TV position ``(x, y)``
      made at step ``t`` for steps ``t + 0..N`` (NaN rows: no prediction at that step);
    * ``truth``: ``(L, 2)`` true TV positions at steps ``0..L-1`` (``L = T + 1`` for an episode of
      ``T`` steps: the initial state and the state after every step);
    * ``gp_sizes``: ``(T,)`` the GP's data count at each step, or None for an agent without a GP
      (every step counts); steps with fewer than ``min_points`` are left out.

    Row ``k - 1`` holds ``[n, out_β1, out_β2, ..., sum z_x², sum z_y²]`` (:func:`table_columns`):
    ``n`` counted entries, ``out_β`` of them outside the ``β``-ellipse, and the sums of the
    squared normalised errors per axis over the same ``n`` entries (see the module doc).
    """
    means = np.asarray(means, dtype=float)
    steps = None
    if gp_sizes is not None:
        sizes = np.asarray(gp_sizes, dtype=float)
        if sizes.shape != (len(means),):
            raise ValueError(f"gp_sizes must be ({len(means)},) like means' steps, got shape {sizes.shape}")
        steps = sizes >= min_points
    valid, zx2, zy2 = squared_z(means, stds, truth, steps)
    r2 = zx2 + zy2
    columns = [valid.sum(axis=0)]
    columns += [(valid & (r2 > eta(b))).sum(axis=0) for b in betas]
    columns += [zx2.sum(axis=0), zy2.sum(axis=0)]
    return np.column_stack(columns).astype(float)


def pool_tables(tables: Iterable[np.ndarray | Sequence[Sequence[float]] | None]) -> np.ndarray | None:
    """The sum of calibration tables (horizons may differ: rows missing in one count as 0); None if none."""
    pooled: np.ndarray | None = None
    for table in tables:
        if table is None:
            continue
        t = np.asarray(table, dtype=float)
        if t.size == 0:
            continue
        if pooled is None:
            pooled = t.copy()
            continue
        if t.shape[1] != pooled.shape[1]:
            raise ValueError(f"tables with different columns: {pooled.shape[1]} vs {t.shape[1]}")
        rows = max(len(pooled), len(t))
        pooled = np.pad(pooled, ((0, rows - len(pooled)), (0, 0))) + np.pad(t, ((0, rows - len(t)), (0, 0)))
    return pooled


def violation_shares(table: np.ndarray) -> np.ndarray:
    """``(N, B)``: the share of entries outside each ``β``-ellipse per ``k`` (NaN where ``n = 0``)."""
    t = np.asarray(table, dtype=float)
    n = t[:, :1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, t[:, 1:-2] / n, np.nan)


def rms_z(table: np.ndarray) -> np.ndarray:
    """``(N, 2)``: RMS of ``z_x`` and ``z_y`` per ``k`` (NaN where ``n = 0``)."""
    t = np.asarray(table, dtype=float)
    n = t[:, :1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, np.sqrt(t[:, -2:] / n), np.nan)


@dataclass(frozen=True)
class Verdict:
    """Whether a table is calibrated at one ``β``: the violation share within ``1 - β ± tolerance`` at every ``k``."""

    beta: float
    status: str
    """``pass``, ``fail`` or ``no data`` (some ``k`` without entries)."""
    over: list[int] = field(default_factory=list)
    """The ``k`` whose share is above the band (false confidence)."""
    under: list[int] = field(default_factory=list)
    """The ``k`` whose share is below the band (wasted caution)."""

    def text(self) -> str:
        """``pass``, ``no data`` or ``fail (above at k=3-10; below at k=1)``."""
        if self.status != "fail":
            return self.status
        parts = [
            f"{what} at k={_ranges(ks)}" for what, ks in (("above", self.over), ("below", self.under)) if ks
        ]
        return f"fail ({'; '.join(parts)})"


def _ranges(ks: Sequence[int]) -> str:
    """``[1, 2, 3, 5]`` -> ``1-3,5``."""
    out: list[str] = []
    for k in ks:
        if out and out[-1].split("-")[-1] == str(k - 1):
            out[-1] = f"{out[-1].split('-')[0]}-{k}"
        else:
            out.append(str(k))
    return ",".join(out)


def verdict(
    table: np.ndarray | None, betas: Sequence[float] = CALIBRATION_BETAS, tolerance: float = TOLERANCE
) -> list[Verdict]:
    """Per ``β``: is the (pooled) table within ``1 - β ± tolerance`` at every ``k``? (point estimates)."""
    if table is None or len(table) == 0:
        return [Verdict(b, "no data") for b in betas]
    return share_verdict(violation_shares(table), betas, tolerance)


def share_verdict(
    shares: np.ndarray, betas: Sequence[float] = CALIBRATION_BETAS, tolerance: float = TOLERANCE
) -> list[Verdict]:
    """:func:`verdict` from the violation shares ``(N, B)`` (NaN: no entries at that ``k``)."""
    shares = np.asarray(shares, dtype=float).reshape(-1, len(betas))
    if len(shares) == 0:
        return [Verdict(b, "no data") for b in betas]
    out = []
    for j, beta in enumerate(betas):
        share = shares[:, j]
        if np.any(np.isnan(share)):
            out.append(Verdict(beta, "no data"))
            continue
        target = 1.0 - beta
        # A hair of slack: a share that equals a band edge up to rounding is inside.
        over = [k + 1 for k in np.flatnonzero(share > target + tolerance + 1e-12)]
        under = [k + 1 for k in np.flatnonzero(share < target - tolerance - 1e-12)]
        out.append(Verdict(beta, "fail" if over or under else "pass", over, under))
    return out
