"""On a circuit the plan keeps ``circuit_road_margin`` from the edge, not the straight road's 1 cm."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import run_episode
from agents.smpc.qp_settings import QPTuning
from experiments.benchmark.families import get_family


@pytest.mark.slow
def test_a_plan_that_holds_the_edge_of_a_circuit_stays_on_the_road():
    # Behind a train of three at Moscow Raceway (circuit_train 180892087 of traffic seed 64) the EV
    # holds the left edge: with the 1 cm margin its plan held 6.05 m against a 6.06 m limit and the
    # car drove 6.067 m (the stages are linearised along the previous plan): off the road at step 40.
    # (Until 0.15.0 the witness was Spielberg 2977595109, the same centimetre, which 0.16.0's
    # prediction no longer drives to the edge. The episode as 0.16.0 drove it: since 0.17.0 the
    # recovery drops back earlier behind the car beside it, its predicted spread forgiven, and
    # neither margin reaches the edge there; nor, since 0.19.0, with the nearest car's rows first in
    # the plan of least violation.)
    env = get_family("circuit_train").make_env()
    old = {"drop_back_spread": False, "nearest_rows_weight": 1.0, "edge_heading": False}
    default = run_episode(env, agents.make("gp_smpc", env, **old), seed=180892087)
    assert default.outcome == "overtaken"
    thin = run_episode(env, agents.make("gp_smpc", env, circuit_road_margin=0.01, **old), seed=180892087)
    assert thin.outcome == "off_road", "the case this guards: with the thin margin it leaves the road"
    assert run_episode(env, agents.make("gp_smpc", env), seed=180892087).outcome == "overtaken"
    env.close()


def test_the_stages_keep_the_circuit_margin_and_the_straight_road_its_own():
    env = gym.make("Overtake-v0", scenario="circuit", config={"track": "Monza"})
    bounds = {}
    for margin in (0.01, 0.2):
        agent = agents.make("mpc", env, circuit_road_margin=margin)
        obs, info = env.reset(seed=3)
        agent.reset(seed=3)
        agent.act(obs, info)  # the first step: the same expected plan whatever the margin
        bounds[margin] = (agent._stages.d_lo, agent._stages.d_hi)
    np.testing.assert_allclose(bounds[0.2][0] - bounds[0.01][0], 0.19, atol=1e-12)
    np.testing.assert_allclose(bounds[0.01][1] - bounds[0.2][1], 0.19, atol=1e-12)
    assert QPTuning(road_margin=0.03, circuit_road_margin=0.2).edge_margin(False) == 0.03
    env.close()


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "wide"])
def test_the_circuit_margin_is_a_validated_option(bad: object):
    env = gym.make("Overtake-v0", scenario="circuit")
    with pytest.raises(ValueError, match="circuit_road_margin"):
        agents.make("gp_smpc", env, circuit_road_margin=bad)
    env.close()
