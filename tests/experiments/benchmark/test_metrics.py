"""Aggregation on hand-made records: known counts -> known rates and intervals."""

from __future__ import annotations

import math

import pytest

from experiments.benchmark.metrics import pool_coverage, rate_ci, summarize, wilson_interval
from experiments.benchmark.rollout import EpisodeRecord


def test_wilson_interval_known_values():
    # Reference values (Wilson 1927; e.g. statsmodels proportion_confint(method="wilson")).
    lo, hi = wilson_interval(5, 100)
    assert lo == pytest.approx(0.021543, abs=1e-5) and hi == pytest.approx(0.111752, abs=1e-5)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.403832, abs=1e-5) and hi == pytest.approx(0.596168, abs=1e-5)
    lo, hi = wilson_interval(1, 10)
    assert lo == pytest.approx(0.017876, abs=1e-5) and hi == pytest.approx(0.404155, abs=1e-5)


def test_wilson_interval_rejects_bad_counts():
    with pytest.raises(ValueError):
        wilson_interval(0, 0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_rate_ci_rule_of_three_at_zero_and_n():
    zero = rate_ci(0, 100)
    assert (zero.rate, zero.lo, zero.hi, zero.method) == (0.0, 0.0, pytest.approx(0.03), "rule_of_three")
    assert zero.with_upper() == "0/100 (≤3.0%)"
    full = rate_ci(100, 100)
    assert (full.rate, full.lo, full.hi) == (1.0, pytest.approx(0.97), 1.0)
    assert rate_ci(0, 2).hi == 1.0, "3/n capped at 1"
    empty = rate_ci(0, 0)
    assert empty.rate is None and empty.method == "none"
    mid = rate_ci(5, 100)
    assert mid.method == "wilson" and mid.rate == 0.05 and mid.hi == pytest.approx(0.111752, abs=1e-5)
    assert mid.with_upper() == "5/100 (≤11.2%)"


def _rec(outcome, seed, **kw):
    base = dict(agent="a", family="f", seed=seed, outcome=outcome, steps=10)
    if outcome == "error":
        base.update(steps=0, error="RuntimeError: boom")
    base.update(kw)
    return EpisodeRecord(**base)


def _records():
    recs = [_rec("overtaken", i, time_to_overtake=float(i + 1), min_clearance=1.0 + i) for i in range(7)]
    recs += [
        _rec("collision", 7, min_clearance=0.0, fallbacks=4, qp_failures=3),
        _rec("timeout", 8, steps=150, min_clearance=5.0, fallbacks=1, qp_failures=1),
        _rec("error", 9),
    ]
    for i, r in enumerate(recs):
        if r.outcome != "error":
            r.act_ms_median, r.act_ms_p95 = float(i + 1), float(10 * (i + 1))
            r.mean_abs_da, r.mean_abs_ddelta = 1.0, 0.01
    return recs


def test_summary_rates_and_intervals_count_errors_apart():
    (s,) = summarize(_records())
    assert (s.agent, s.family, s.n, s.errors, s.episodes) == ("a", "f", 9, 1, 10), "the error is no trial"
    assert s.success.k == 7 and s.success.n == 9 and s.success.rate == pytest.approx(7 / 9)
    assert (s.success.lo, s.success.hi) == pytest.approx(wilson_interval(7, 9))
    assert s.collision.k == 1 and (s.collision.lo, s.collision.hi) == pytest.approx(wilson_interval(1, 9))
    assert s.off_road.k == 0 and s.off_road.hi == pytest.approx(3 / 9), "rule of three: 3/n"
    assert s.timeout.rate == pytest.approx(1 / 9)
    total = s.success.rate + s.collision.rate + s.off_road.rate + s.timeout.rate
    assert total == pytest.approx(1.0)
    assert not hasattr(s, "error"), "no error rate: errors are not outcomes of trials"
    assert s.error_messages == ["RuntimeError: boom"]


def test_only_errors_give_no_trials():
    (s,) = summarize([_rec("error", i) for i in range(3)])
    assert (s.n, s.errors, s.episodes) == (0, 3, 3)
    assert s.success.rate is None and s.collision.with_upper() == "0/0"


def _paper(seed, outcome="overtaken", **kw):
    return _rec(outcome, seed, **{"family": "paper", "min_clearance": 1.5, "time_to_overtake": 8.0, **kw})


def test_repeated_episodes_of_a_deterministic_family_are_one_trial():
    same = [_paper(s, act_ms_median=1.0 + s) for s in range(100)]  # timings differ, results do not
    (s,) = summarize(same)
    assert (s.n, s.episodes) == (1, 100) and s.success.fraction() == "1/1"
    assert s.success.lo == 0.0, "one trial proves little: the interval spans [0, 1]"
    assert s.act_ms_median == pytest.approx(50.5), "timings: every run is a measurement"
    sampled = [_paper(s, min_clearance=1.0 + s / 100) for s in range(100)]  # a sampling agent differs
    (s,) = summarize(sampled)
    assert s.n == 100
    mixed = [_paper(s) for s in range(50)] + [
        _paper(s, "collision", min_clearance=0.0) for s in range(50, 60)
    ]
    (s,) = summarize(mixed)
    assert (s.n, s.success.k, s.collision.k) == (2, 1, 1)


def test_repeated_records_elsewhere_are_distinct_trials():
    recs = [_rec("overtaken", s, family="blocking", min_clearance=1.5) for s in range(5)]
    assert summarize(recs)[0].n == 5, "another seed is another start: the same numbers are a coincidence"
    (s,) = summarize([_paper(s) for s in range(5)], deterministic=())
    assert s.n == 5, "who declares no family deterministic counts every episode"
    both = [_paper(s) for s in range(5)] + [_rec("overtaken", s, family="blocking") for s in range(5)]
    pooled = [x for x in summarize(both, pool_families=True) if x.family == "all"]
    assert pooled[0].n == 1 + 5


def test_summary_time_steps_fallbacks():
    (s,) = summarize(_records())
    assert s.time_to_overtake_mean == pytest.approx(4.0) and s.time_to_overtake_median == pytest.approx(4.0)
    assert s.steps == 7 * 10 + 10 + 150, "errors excluded"
    assert s.fallbacks_per_step == pytest.approx(5 / 230)
    assert s.fallbacks_per_episode == pytest.approx(5 / 9)
    assert s.fallback_episodes.k == 2 and s.fallback_episodes.n == 9
    assert s.qp_failures_per_step == pytest.approx(4 / 230)
    assert s.act_ms_median == pytest.approx(5.0), "median of the 9 per-episode medians 1..9"
    assert s.act_ms_p95 == pytest.approx(50.0)
    assert s.mean_abs_da == pytest.approx(1.0) and s.mean_abs_ddelta == pytest.approx(0.01)
    assert s.min_clearance == 0.0 and s.min_clearance_median == pytest.approx(4.0)
    assert s.gp_ms_median is None and s.coverage is None and s.violation is None


def test_coverage_pooling_and_violation_rate():
    recs = [
        _rec("overtaken", 0, beta=0.95, coverage=[[9, 10], [8, 10]]),
        _rec("overtaken", 1, beta=0.95, coverage=[[10, 10]]),
        _rec("collision", 2, beta=0.95, coverage=None),
    ]
    assert pool_coverage(recs) == [[19, 20], [8, 10]]
    (s,) = summarize(recs)
    assert s.coverage_per_k == [[19, 20], [8, 10]]
    assert s.coverage == pytest.approx(27 / 30)
    assert s.violation.k == 3 and s.violation.n == 30 and s.violation.rate == pytest.approx(0.1)
    assert s.beta == 0.95 and s.nominal_violation == pytest.approx(0.05)


def test_mixed_betas_give_no_nominal_rate():
    recs = [_rec("overtaken", 0, beta=0.95), _rec("overtaken", 1, beta=0.99)]
    (s,) = summarize(recs)
    assert s.beta is None and s.nominal_violation is None


def test_grouping_order_and_pooled_rows():
    recs = [
        _rec("overtaken", 0, agent="b", family="x"),
        _rec("collision", 1, agent="a", family="x"),
        _rec("overtaken", 2, agent="a", family="y"),
    ]
    out = summarize(recs, pool_families=True, agents=["a", "b"], families=["y", "x"])
    expected = [("a", "y"), ("a", "x"), ("b", "x"), ("a", "all"), ("b", "all")]
    assert [(s.agent, s.family) for s in out] == expected
    pooled_a = out[3]
    assert pooled_a.n == 2 and pooled_a.success.k == 1 and pooled_a.collision.k == 1
    assert math.isclose(out[2].success.rate, 1.0)


def test_wilson_matches_scipy():
    from scipy.stats import binomtest

    for k, n in [(1, 3), (2, 7), (13, 40), (99, 100), (250, 1000)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_near_misses_and_planned_violations_are_counted_per_trial():
    from experiments.benchmark.metrics import summarize as summarize_records

    def rec(seed, **kw):
        base = dict(agent="a", family="blocking", seed=seed, outcome="overtaken", steps=10, min_clearance=1.0)
        base.update(kw)
        return EpisodeRecord(**base)

    records = [
        rec(0),
        rec(1, min_clearance=0.1, near_miss=True),
        rec(2, max_slack=0.3, planned_violation=True),
        rec(3, outcome="collision", min_clearance=0.0),
    ]
    (s,) = [x for x in summarize_records(records) if x.family == "blocking"]
    assert (s.near_miss.k, s.planned_violation.k, s.collision.k, s.n) == (1, 1, 1, 4)
