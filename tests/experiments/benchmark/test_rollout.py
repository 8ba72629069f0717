"""Families, seeds and single-episode records."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import get_args

import numpy as np
import pytest

import agents
from agents.episode import Outcome, run_episode
from experiments.benchmark.families import FAMILIES, UnknownFamilyError, episode_seeds, get_family
from experiments.benchmark.rollout import (
    OUTCOMES,
    EpisodeRecord,
    _prediction,
    coverage_counts,
    record_episode,
)
from gp_overtake_env.errors import OvertakeError
from gp_overtake_env.geometry import rectangle_clearance

DOCUMENTED_FAMILIES = ("paper", "blocking", "multi_blocker", "late_blocker", "weaver", "passive", "noisy")


def test_spec_families_exist_and_map_to_env_scenarios():
    for name in DOCUMENTED_FAMILIES:
        fam = get_family(name)
        env = fam.make_env()
        assert env.unwrapped.scenario.name in (fam.scenario, "random")
        env.close()
    assert get_family("paper").deterministic and not get_family("blocking").deterministic
    assert get_family("noisy").make_env().unwrapped.base_config.sensor_noise_std == 0.2
    with pytest.raises(UnknownFamilyError, match="unknown family.*valid families are: paper"):
        get_family("nope")
    assert issubclass(UnknownFamilyError, ValueError) and issubclass(UnknownFamilyError, OvertakeError)
    assert set(DOCUMENTED_FAMILIES) <= set(FAMILIES)


def test_episode_seeds_are_deterministic_distinct_and_prefix_stable():
    a = episode_seeds(0, "blocking", 50)
    assert a == episode_seeds(0, "blocking", 50)
    assert a[:10] == episode_seeds(0, "blocking", 10)
    assert len(set(a)) == 50
    assert a != episode_seeds(1, "blocking", 50)
    assert a != episode_seeds(0, "passive", 50)
    assert all(isinstance(s, int) and s >= 0 for s in a)
    assert episode_seeds(0, "paper", 0) == []


def test_record_episode_record_is_json_able_and_deterministic():
    rec = record_episode("rule", {}, "blocking", 123)
    assert isinstance(rec, EpisodeRecord)
    assert rec.outcome in ("overtaken", "collision", "off_road", "timeout") and rec.error is None
    data = json.loads(json.dumps(rec.to_dict()))
    assert EpisodeRecord.from_dict(data).comparable() == rec.comparable()
    assert record_episode("rule", {}, "blocking", 123).comparable() == rec.comparable()
    assert rec.steps > 0 and rec.act_ms_median > 0 and rec.act_ms_p95 >= rec.act_ms_median
    assert rec.coverage is None and rec.gp_ms_median is None and rec.fallbacks == 0


def test_record_episode_fields_match_a_manual_rollout():
    rec = record_episode("rule", {}, "paper", 0)
    fam = get_family("paper")
    env = fam.make_env()
    agent = agents.make("rule", env)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    steps, prev, du = 0, np.zeros(2), np.zeros(2)
    while True:
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        steps += 1
        du += np.abs(info["action_applied"] - prev)
        prev = info["action_applied"]
        if terminated or truncated:
            break
    assert rec.outcome == "overtaken" and info["overtaken"]
    assert rec.steps == steps and rec.time_to_overtake == pytest.approx(steps * 0.2)
    assert rec.mean_abs_da == pytest.approx(du[0] / steps)
    assert rec.mean_abs_ddelta == pytest.approx(du[1] / steps)
    assert 0.0 < rec.min_clearance < 50.0


def test_mpc_episode_reports_solver_fields():
    rec = record_episode("mpc", {}, "paper", 0)
    assert rec.outcome == "overtaken"
    assert rec.qp_ms_median is not None and rec.qp_ms_median > 0
    assert rec.gp_ms_median is not None, "the predictor reports (zero) GP timings"
    assert rec.beta == pytest.approx(0.95)
    assert rec.coverage is None, "deterministic prediction: no region to check"


def test_unknown_agent_or_option_is_an_error_record():
    rec = record_episode("rule", {"nope": 1}, "paper", 0)
    assert rec.outcome == "error" and "nope" in rec.error
    rec = record_episode("no_such_agent", {}, "paper", 0)
    assert rec.outcome == "error" and "unknown agent" in rec.error


def test_crashing_agent_is_an_error_record(monkeypatch):
    monkeypatch.setitem(agents.AGENTS, "crash_test", "experiments.benchmark.testing:CrashAgent")
    rec = record_episode("crash_test", {"crash_step": 4}, "paper", 0)
    assert rec.outcome == "error" and rec.error == "RuntimeError: crash_test agent crashed at step 4"
    # The broken agent was dropped from the cache: the next episode starts fresh and runs.
    ok = record_episode("crash_test", {"crash_step": 4, "crash_seeds": (99,)}, "paper", 0)
    assert ok.outcome != "error"


def _pred(mean_xy, std_xy, eta, rough=False):
    mean = np.zeros((len(mean_xy), 4))
    var = np.zeros((len(mean_xy), 4))
    mean[:, [0, 2]] = mean_xy
    var[:, [0, 2]] = np.square(std_xy)
    return _prediction({"tv_mean": mean, "tv_var": var, "eta": eta, "tv_rough": rough})


def test_coverage_counts_inside_outside_skip_and_censoring():
    eta = -2.0 * math.log(1.0 - 0.95)
    truth = np.zeros((4, 4))  # true TV at (0, 0) at steps 0..3
    truth[:, 0] = [0.0, 0.0, 0.0, 0.0]
    mean = np.array([[0.0, 0.0], [0.5, 0.0], [10.0, 0.0]])  # k = 1 inside, k = 2 far outside
    std = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    deterministic = np.zeros_like(std)
    preds = [
        _pred(mean, std, eta),  # t = 0: k = 1 inside, k = 2 outside
        _pred(mean, deterministic, eta),  # t = 1: no region -> skipped
        _pred(mean, std, eta),  # t = 2: k = 1 inside, k = 2 censored (t + k = 4 > 3)
        None,  # t = 3: no prediction
    ]
    assert coverage_counts(preds, truth) == [[2, 2], [0, 1]]
    assert coverage_counts([_pred(mean, deterministic, eta)], truth) is None
    assert coverage_counts([None, None], truth) is None
    # a rough stand-in (an opponent that could not constrain the plan) is not the model: left out
    assert _pred(mean, std, eta, rough=True) is None


def test_coverage_uses_the_beta_ellipse():
    eta = -2.0 * math.log(1.0 - 0.95)  # chi2.ppf(0.95, 2)
    truth = np.zeros((2, 4))
    r = math.sqrt(eta)
    for offset, inside in ((0.99 * r, 1), (1.01 * r, 0)):
        mean = np.array([[0.0, 0.0], [offset * 2.0, 0.0]])  # sigma_x = 2: normalised distance = offset
        std = np.array([[0.0, 0.0], [2.0, 1.0]])
        assert coverage_counts([_pred(mean, std, eta)], truth) == [[inside, 1]]


def test_stochastic_agent_reports_coverage():
    rec = record_episode("smpc_fixed", {}, "paper", 0)
    assert rec.coverage is not None and len(rec.coverage) == 10
    assert rec.coverage[0][1] == rec.steps, "k = 1: one entry per step"
    totals = [total for _, total in rec.coverage]
    assert totals == [rec.steps - k for k in range(10)], "censoring: prediction t counts k <= steps - t"
    covered, total = np.array(rec.coverage).sum(axis=0)
    # A calibrated-enough model covers most but not all of the true positions at beta = 0.95.
    assert 0.8 < covered / total < 1.0


# --- the record from agents.episode.run_episode vs the benchmark's own former loop ---------------
def _reference_record(agent_name, family, seed):
    """The record fields as the benchmark's hand-written loop computed them (before run_episode)."""
    env = get_family(family).make_env()
    agent = agents.make(agent_name, env)
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    cfg = env.unwrapped.config

    def pose_tv(tv):
        x, vx, y, vy = tv
        return (x, y, math.atan2(vy, vx) if abs(vx) > 1e-3 else 0.0)

    ev, tv = info["ev_state"], info["tv_state"]
    clearance = rectangle_clearance((ev[0], ev[1], ev[2]), pose_tv(tv), cfg.veh_length, cfg.veh_width)
    tv_true, predictions, qp_ms = [tv.copy()], [], []
    u_prev, abs_du, speed, reward, steps, outcome, tto = np.zeros(2), np.zeros(2), 0.0, 0.0, 0, None, None
    while True:
        action = agent.act(obs, info)
        predictions.append(_prediction(agent.diagnostics))
        if agent.diagnostics is not None and "qp" in agent.diagnostics.timings_ms:
            qp_ms.append(agent.diagnostics.timings_ms["qp"])
        obs, r, terminated, truncated, info = env.step(action)
        steps += 1
        reward += float(r)
        abs_du += np.abs(info["action_applied"] - u_prev)
        u_prev = info["action_applied"]
        ev, tv = info["ev_state"], info["tv_state"]
        tv_true.append(tv.copy())
        speed += float(ev[3])
        clearance = min(
            clearance, rectangle_clearance((ev[0], ev[1], ev[2]), pose_tv(tv), cfg.veh_length, cfg.veh_width)
        )
        if info["collision"]:
            outcome, clearance = "collision", 0.0
        elif info["off_road"]:
            outcome = "off_road"
        elif info["overtaken"]:
            outcome, tto = "overtaken", steps * cfg.dt
        if terminated or truncated or outcome is not None:
            break
    counters = getattr(agent.diagnostics, "counters", {}) or {}
    env.close()
    return {
        "outcome": outcome or "timeout", "steps": steps, "time_to_overtake": tto,
        "min_clearance": clearance, "mean_abs_da": abs_du[0] / steps, "mean_abs_ddelta": abs_du[1] / steps,
        "mean_speed": speed / steps, "total_reward": reward,
        "fallbacks": sum(v for k, v in counters.items() if k.startswith("fallback")),
        "qp_failures": counters.get("qp_failures", 0), "has_qp_ms": bool(qp_ms),
        "coverage": coverage_counts(predictions, np.array(tv_true)),
    }  # fmt: skip


@pytest.mark.parametrize(
    ("agent_name", "family", "seed"),
    [("rule", "paper", 0), ("idle", "blocking", 5), ("rule", "weaver", 3), ("smpc_fixed", "blocking", 1)],
)
def test_record_matches_the_former_benchmark_loop(agent_name, family, seed):
    rec = record_episode(agent_name, {}, family, seed)
    ref = _reference_record(agent_name, family, seed)
    assert rec.error is None
    for name in ("outcome", "steps", "fallbacks", "qp_failures", "coverage"):
        assert getattr(rec, name) == ref[name], name
    for name in ("time_to_overtake", "min_clearance", "mean_abs_da", "mean_abs_ddelta", "mean_speed"):
        expected = ref[name]
        assert getattr(rec, name) == (None if expected is None else pytest.approx(expected, rel=1e-12)), name
    assert rec.total_reward == pytest.approx(ref["total_reward"], rel=1e-12)
    assert (rec.qp_ms_median is not None) == ref["has_qp_ms"]


def test_outcome_literals_agree_with_the_episode_loop():
    assert set(OUTCOMES) == {*get_args(Outcome), "error"}


def test_a_planned_violation_is_recorded_even_without_a_collision():
    """Soft rows: the blocking seeds where a solved QP cut into the safety rectangle by > 5 cm."""
    from experiments.benchmark.rollout import PLANNED_VIOLATION_SLACK, record_episode

    records = [
        record_episode("gp_smpc", {"soft_collision": True}, "multi_blocker", seed)
        for seed in episode_seeds(0, "multi_blocker", 12)
    ]
    assert all(r.outcome != "error" for r in records)
    for r in records:
        assert r.max_slack is not None and r.max_slack >= 0.0
        assert r.planned_violation == (r.max_slack > PLANNED_VIOLATION_SLACK)
        assert r.near_miss == (r.outcome != "collision" and r.min_clearance < 0.25)
    assert any(r.planned_violation for r in records), (
        "multi_blocker has planned violations behind 0 collisions"
    )
    rule = record_episode("rule", {}, "multi_blocker", 0)
    assert rule.max_slack is None and not rule.planned_violation


def test_traffic_families_measure_every_opponent():
    """The least clearance is over all opponents; an agent that races one opponent is an error record."""
    from agents.sb3 import default_model_path
    from experiments.benchmark.families import TRAFFIC_FAMILIES
    from experiments.benchmark.rollout import min_clearance, record_episode

    assert set(TRAFFIC_FAMILIES) <= set(FAMILIES)
    record = record_episode("idle", None, "train", 3)
    assert record.outcome == "timeout" and record.min_clearance is not None
    env = get_family("train").make_env()
    agent = agents.make("idle", env)
    episode = run_episode(env, agent, seed=3)
    assert episode.opponent_states.shape == (episode.steps + 1, 3, 4)
    first_only = dataclasses.replace(episode, opponent_states=None)
    assert min_clearance(episode, 5.0, 2.0) <= min_clearance(first_only, 5.0, 2.0)
    assert record.min_clearance == pytest.approx(min_clearance(episode, 5.0, 2.0))
    one_opponent_model = {"model_path": str(default_model_path("ppo"))}  # no opponent slots
    error = record_episode("ppo", one_opponent_model, "train", 3)
    assert error.outcome == "error" and "sees one opponent" in error.error


def test_with_several_opponents_every_opponent_is_calibrated_against_its_own_path():
    # smpc_fixed predicts every opponent from the first step (no GP warm-up), so every opponent
    # not predicted roughly has entries; the record pools them, each against its own true path.
    family = get_family("train")
    env = family.make_env()
    agent = agents.make("smpc_fixed", env)
    per_step = []
    episode = run_episode(env, agent, 5, callback=lambda step: per_step.append(step.diagnostics))
    truth = episode.opponent_states
    assert truth is not None and truth.shape[1] == 3
    expected = np.zeros((10, 2), dtype=np.int64)
    for i in range(3):
        preds = [
            _prediction({"tv_mean": d.opponent_means[i], "tv_var": d.opponent_vars[i], "eta": d.eta,
                         "tv_rough": d.opponent_rough[i]})
            for d in per_step
        ]  # fmt: skip
        counts = coverage_counts(preds, truth[:, i])
        assert counts is not None, f"opponent {i} has no calibration entries"
        expected += np.array(counts)
    first_only = np.array(coverage_counts([_prediction(d) for d in per_step], episode.tv_states))
    rec = record_episode("smpc_fixed", {}, family, 5)
    assert rec.coverage == expected.tolist()
    assert np.array(rec.coverage)[:, 1].sum() > first_only[:, 1].sum()  # more than the first opponent
