"""Several opponents predicted at once: one sampling pass, the same numbers, rough stand-ins."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.gp.kernels import GPHyperparameters
from agents.smpc.options import GPOptions
from agents.smpc.predictors import GPPredictor, predict_together

DT, N = 0.2, 10
SAME = 1e-9
"""[m] The same samples: batched BLAS kernels may round differently from one call each (OpenBLAS
0.3.31 differs by up to 1e-11 m here); a different random stream or pairing differs by metres."""


def _predictors(seed: int, count: int = 3) -> list[GPPredictor]:
    """``count`` GP predictors sharing one generator (as the agent's do), each fed 30 steps of its own TV."""
    rng = np.random.default_rng(seed)
    predictors = [GPPredictor(DT, N, GPOptions()) for _ in range(count)]
    ev = np.array([0.0, 0.0, 0.0, 60.0])
    for i, p in enumerate(predictors):
        p.reset(rng)
        tv = np.array([30.0 + 25 * i, 45.0, 2.0 - 2 * i, 0.0])
        for t in range(30):
            p.observe(ev + [60.0 * DT * t, 0.0, 0.0, 0.0], tv)
            uy = 0.4 * np.sin(t / 3 + i)
            tv = tv + DT * np.array([tv[1], 0.0, tv[3] + 0.5 * DT * uy, uy])
    return predictors


def _inputs(predictors: list[GPPredictor]) -> tuple[list[np.ndarray], np.ndarray]:
    tvs = [p._previous[1] for p in predictors]  # type: ignore[index]  # their last observed states
    ev0 = predictors[0]._previous[0]  # type: ignore[index]
    plan = np.array([ev0 + [60.0 * DT * k, 0.1 * k, 0.0, 0.0] for k in range(N)])
    return tvs, plan


def test_one_pass_predicts_what_one_call_each_would():
    one_by_one = _predictors(seed=7)
    tvs, plan = _inputs(one_by_one)
    expected = [p.predict(tv, plan) for p, tv in zip(one_by_one, tvs, strict=True)]
    together = predict_together(_predictors(seed=7), tvs, plan, [True, True, True])
    for got, want in zip(together, expected, strict=True):
        assert not got.rough and got.samples is not None
        np.testing.assert_allclose(got.samples, want.samples, rtol=0, atol=SAME)
        np.testing.assert_allclose(got.var, want.var, rtol=1e-9, atol=1e-15)


def test_a_rough_opponent_leaves_the_others_samples_unchanged():
    tvs, plan = _inputs(_predictors(seed=3))
    full = predict_together(_predictors(seed=3), tvs, plan, [True, True, True])
    mixed = predict_together(_predictors(seed=3), tvs, plan, [False, True, False])
    assert mixed[0].rough and mixed[2].rough and not mixed[1].rough
    assert mixed[0].samples is None  # no sampling for it: the warm-up model's moments
    np.testing.assert_array_equal(mixed[0].mean[:, 0], tvs[0][0] + tvs[0][1] * DT * np.arange(N + 1))
    np.testing.assert_allclose(mixed[1].samples, full[1].samples, rtol=0, atol=SAME)


def test_only_opponents_far_ahead_or_well_passed_are_predicted_roughly():
    env = gym.make("Overtake-v0", scenario="train")
    model = agents.make("gp_smpc", env).opponent_models[0]
    far_gap = model.constraints.tuning.far_gap
    ev = np.array([100.0, 0.0, 0.0, 60.0])
    assert not model.may_constrain(np.array([100.0 + far_gap + 1.0, 45.0, 0.0, 0.0]), ev)  # case A
    assert model.may_constrain(np.array([100.0 + far_gap - 1.0, 45.0, 0.0, 0.0]), ev)
    assert model.may_constrain(np.array([98.0, 45.0, 3.0, 0.0]), ev)  # alongside
    assert not model.may_constrain(np.array([80.0, 45.0, 0.0, 0.0]), ev)  # 20 m behind, slower
    assert model.may_constrain(np.array([80.0, 65.0, 0.0, 0.0]), ev)  # behind but faster: it may come back


def test_opponents_whose_gps_group_their_outputs_differently_are_sampled_apart():
    # Output-specific lengthscales (e.g. after a fit) split one GP into 4 groups of one output:
    # it cannot share the stacked pass with GPs of one group, and must still predict as on its own.
    def split(predictors: list[GPPredictor]) -> list[GPPredictor]:
        h = predictors[1].gp.hyperparameters
        lengthscales = np.array(h.lengthscales, dtype=float)
        lengthscales[0] *= 1.5
        predictors[1].gp.set_hyperparameters(GPHyperparameters(lengthscales, h.signal_var, h.noise_var))
        return predictors

    one_by_one = split(_predictors(seed=11))
    assert [p.gp.groups for p in one_by_one] == [1, 4, 1]
    tvs, plan = _inputs(one_by_one)
    expected = [p.predict(tv, plan) for p, tv in zip(one_by_one, tvs, strict=True)]
    together = predict_together(split(_predictors(seed=11)), tvs, plan, [True, True, True])
    for got, want in zip(together, expected, strict=True):
        np.testing.assert_allclose(got.samples, want.samples, rtol=0, atol=SAME)
