"""The offline GP pipeline: record a corpus, replay it exactly, fit and ship hyperparameters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.gp_corpus import load_corpus, record_episode, replay, save_corpus


@pytest.fixture(scope="module")
def recorded():
    return record_episode("blocking", 11)


def test_replay_reproduces_the_closed_loop_predictions(recorded, tmp_path):
    """Open-loop replay of the recorded stream gives the agent's own predictions, bit for bit."""
    import gymnasium as gym

    import agents
    import gp_overtake_env  # noqa: F401
    from agents.smpc.options import GPOptions
    from agents.smpc.predictors import GPPredictor

    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make("gp_smpc", env)
    means = []
    agents.run_episode(env, agent, 11, callback=lambda step: means.append(step.diagnostics.tv_mean))
    path = tmp_path / "corpus.npz"
    save_corpus(path, [recorded])
    (episode,) = load_corpus(path)
    assert (episode.family, episode.seed) == ("blocking", 11)
    assert len(episode.ev) == len(means) and len(episode.tv_true) == len(means) + 1
    mean, var, sizes = replay(GPPredictor(0.2, 10, GPOptions()), episode, seed=11)
    np.testing.assert_array_equal(mean, np.array(means))
    assert sizes[0] == 0 and sizes[-1] == len(means) - 1
    np.testing.assert_array_equal(episode.extra_var, 0.0)  # no sensor noise, no filter


def test_fit_writes_a_loadable_card_with_its_training_record(recorded, tmp_path):
    from agents.gp.shipped import shipped_card, shipped_hyperparameters
    from experiments import gp_fit

    corpus = tmp_path / "corpus.npz"
    save_corpus(corpus, [recorded, record_episode("weaver", 5)])
    out = tmp_path / "h.json"
    assert gp_fit.main(["--corpus", str(corpus), "--out", str(out)]) == 0
    card = json.loads(out.read_text())
    assert card["training"]["families"] == ["blocking", "weaver"]
    assert card["training"]["episode_seeds"] == {"blocking": [11], "weaver": [5]}
    h = shipped_hyperparameters(out)
    assert shipped_card(out)["features"][0] == "gap_x_minus_s"
    # The B u structure: position variances are (dt/2)^2 the velocity ones.
    np.testing.assert_allclose(h.signal_var[[0, 2]], 0.01 * h.signal_var[[1, 3]])
    np.testing.assert_allclose(h.noise_var / h.signal_var, (h.noise_var / h.signal_var)[0])


def test_every_opponent_of_a_traffic_episode_is_recorded_against_its_own_path(tmp_path):
    """Several opponents: one recorded stream each (what its predictor observed), with its own true
    path. (The opponents share the agent's generator, so a stream alone does not replay its samples.)"""
    from experiments.gp_corpus import record_opponents

    streams = record_opponents("train", 21)
    assert [e.opponent for e in streams] == [0, 1, 2]
    path = tmp_path / "corpus.npz"
    save_corpus(path, streams)
    loaded = load_corpus(path)
    for i, stream in enumerate(loaded):
        assert stream.opponent == i and len(stream.tv_true) == len(stream.ev) + 1
        # noise-free: the estimate each predictor observed is that opponent's true state
        np.testing.assert_array_equal(stream.tv_estimate, stream.tv_true[:-1])
        np.testing.assert_array_equal(stream.ev, loaded[0].ev)
    assert np.abs(loaded[0].tv_true[:, 0] - loaded[1].tv_true[:, 0]).min() > 5.0  # other cars
    first = record_episode("train", 21)
    np.testing.assert_array_equal(first.tv_true, streams[0].tv_true)
