"""Paired comparison on the same seeds: wins, losses, ties and the exact McNemar p-value."""

from __future__ import annotations

import pytest
from scipy.stats import binomtest

from experiments.benchmark.paired import mcnemar_exact, paired_comparison
from experiments.benchmark.rollout import EpisodeRecord


def _rec(agent, seed, outcome, family="cell"):
    return EpisodeRecord(agent=agent, family=family, seed=seed, outcome=outcome)


def test_a_constructed_pairing():
    a = ["overtaken"] * 9 + ["timeout"] * 3  # seeds 0..11
    b = ["timeout"] * 8 + ["overtaken"] * 4  # a wins on 0..7, ties on 8, loses on 9..11
    records = [_rec("gp", s, o) for s, o in enumerate(a)] + [_rec("mpc", s, o) for s, o in enumerate(b)]
    records += [_rec("gp", 99, "overtaken"), _rec("mpc", 98, "timeout")]  # unpaired: left out
    records += [_rec("gp", 50, "error"), _rec("mpc", 50, "timeout")]  # an error is no trial
    records += [_rec("gp", 0, "timeout", family="other"), _rec("mpc", 0, "overtaken", family="other")]
    r = paired_comparison(records, "gp", "mpc", family="cell")
    assert (r.n, r.wins, r.losses, r.ties) == (12, 8, 3, 1)
    # Two-sided exact binomial of 8 of 11 at 1/2: 2 * P(X >= 8) = 2 * (165 + 55 + 11 + 1) / 2048.
    assert r.p_value == pytest.approx(2 * 232 / 2048) == pytest.approx(binomtest(8, 11).pvalue)
    assert r.text() == "W/L/T 8/3/1, p = 0.23"
    both = paired_comparison(records, "gp", "mpc")
    assert (both.n, both.wins, both.losses) == (13, 8, 4), "without a family: every family's pairs"


def test_mcnemar_edge_cases():
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 5) == 1.0
    assert mcnemar_exact(6, 0) == pytest.approx(2 / 64)
    assert mcnemar_exact(0, 6) == mcnemar_exact(6, 0)
    with pytest.raises(ValueError):
        mcnemar_exact(-1, 2)
    swap = paired_comparison([_rec("a", 1, "overtaken"), _rec("b", 1, "collision")], "b", "a")
    assert (swap.wins, swap.losses, swap.ties) == (0, 1, 0)
