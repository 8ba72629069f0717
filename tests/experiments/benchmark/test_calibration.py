"""The calibration table (SPEC §8): synthetic Gaussian predictions, the GP filter, censoring, verdicts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from experiments.benchmark.calibration import (
    CALIBRATION_BETAS,
    calibration_counts,
    eta,
    pool_tables,
    rms_z,
    share_verdict,
    table_columns,
    verdict,
    violation_shares,
)

N = 10


def _gaussian_episode(steps: int, std_scale: float = 1.0, seed: int = 0):
    """Predictions whose true error is N(0, σ²) per axis; the reported std is ``std_scale * σ``."""
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.normal(size=(steps + 1, 2)), axis=0)
    sigma = rng.uniform(0.2, 3.0, size=(steps, N + 1, 2))
    means = np.full((steps, N + 1, 2), np.nan)
    for t in range(steps):
        j = np.minimum(t + np.arange(N + 1), steps)
        means[t] = truth[j] + sigma[t] * rng.normal(size=(N + 1, 2))
    return means, std_scale * sigma, truth


def test_calibrated_gaussian_predictions_violate_at_one_minus_beta_with_unit_rms():
    means, stds, truth = _gaussian_episode(4000)
    table = calibration_counts(means, stds, truth)
    assert table.shape == (N, len(table_columns()))
    shares = violation_shares(table)
    for j, beta in enumerate(CALIBRATION_BETAS):
        # ~4000 entries per k: the standard error of a 5 % share is 0.35 points.
        assert np.all(np.abs(shares[:, j] - (1 - beta)) < 0.02), (beta, shares[:, j])
        assert verdict(table)[j].status == "pass"
    assert np.all(np.abs(rms_z(table) - 1.0) < 0.05)


@pytest.mark.parametrize(("scale", "rms"), [(2.0, 0.5), (0.5, 2.0)])
def test_a_std_wrong_by_2x_is_clearly_miscalibrated(scale, rms):
    means, stds, truth = _gaussian_episode(2000, std_scale=scale, seed=1)
    table = calibration_counts(means, stds, truth)
    # z scales with 1 / scale: P(chi2_2 > eta / (1/scale)^2) = (1 - beta) ** (scale^2).
    expected = (1 - 0.95) ** (scale**2)
    assert np.all(np.abs(violation_shares(table)[:, 1] - expected) < 0.04)
    assert np.all(np.abs(rms_z(table) - rms) < 0.1 * rms)
    assert [v.status for v in verdict(table)] != ["pass"] * 3
    side = verdict(table)[1]
    assert (side.under if scale > 1 else side.over) == list(range(1, N + 1))


def test_eta_is_the_chi2_quantile():
    for beta in CALIBRATION_BETAS:
        assert eta(beta) == pytest.approx(chi2.ppf(beta, 2)) == pytest.approx(-2 * math.log(1 - beta))
    with pytest.raises(ValueError, match="beta"):
        eta(1.0)


def test_only_steps_with_20_gp_points_count_and_none_means_all():
    means, stds, truth = _gaussian_episode(60)
    sizes = np.arange(60)  # the GP gains one point per step: steps 20..59 count
    table = calibration_counts(means, stds, truth, sizes)
    # Prediction t counts at k when t >= 20 and t + k <= 60.
    assert table[:, 0].tolist() == [float(len(range(20, 61 - k))) for k in range(1, N + 1)]
    everything = calibration_counts(means, stds, truth, None)
    assert everything[:, 0].tolist() == [float(60 - k + 1) for k in range(1, N + 1)]
    assert (
        calibration_counts(means, stds, truth, sizes, min_points=0)[:, 0].tolist()
        == everything[:, 0].tolist()
    )
    with pytest.raises(ValueError, match="gp_sizes"):
        calibration_counts(means, stds, truth, sizes[:10])


def test_hand_made_entries_censoring_zero_sigma_and_nan():
    truth = np.zeros((4, 2))  # the TV stands at the origin, steps 0..3
    mean = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3.0]])  # N = 2
    std = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    means = np.stack([mean, mean, mean, mean])
    stds = np.stack([std, np.zeros_like(std), std, np.full_like(std, np.nan)])
    table = calibration_counts(means, stds, truth, betas=(0.95,))
    # t=0: k=1 z=(-1, 0) r2=1 inside, k=2 z=(0, -3) r2=9 > 5.99 outside; t=1: sigma 0 skipped;
    # t=2: k=1 inside, k=2 censored (2 + 2 = 4 > 3); t=3: no prediction (NaN), k=1 censored anyway.
    assert table.tolist() == [[2.0, 0.0, 2.0, 0.0], [1.0, 1.0, 0.0, 9.0]]


def test_pooling_verdicts_and_bad_shapes():
    a = np.array([[10, 1, 0, 0, 10.0, 10.0]])
    b = np.array([[10, 1, 1, 0, 10.0, 10.0], [5, 0, 0, 0, 5.0, 5.0]])
    pooled = pool_tables([a, None, b])
    assert pooled.tolist() == [[20, 2, 1, 0, 20, 20], [5, 0, 0, 0, 5, 5]]
    assert pool_tables([None]) is None
    v = verdict(pooled)
    # k=1: 10 % / 5 % / 0 % in every band; k=2: 0 % is below the 0.9 and 0.95 bands, inside 0.99's 0-4 %.
    assert (
        [x.status for x in v] == ["fail", "fail", "pass"]
        and v[0].under == v[1].under == [2]
        and not v[0].over
    )
    assert share_verdict(np.array([[0.2, 0.05, 0.0], [0.12, 0.2, 0.0]]))[1].text() == "fail (above at k=2)"
    assert share_verdict(np.array([[0.0, 0.0, 0.0]] * 4))[0].text() == "fail (below at k=1-4)"
    assert verdict(None)[0].status == "no data"
    assert share_verdict(np.array([[np.nan, 0.05, 0.0]]))[0].status == "no data"
    with pytest.raises(ValueError, match="means must be"):
        calibration_counts(np.zeros((3, 4)), np.zeros((3, 4)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="stds must"):
        calibration_counts(np.zeros((3, 4, 2)), np.zeros((3, 5, 2)), np.zeros((3, 2)))
