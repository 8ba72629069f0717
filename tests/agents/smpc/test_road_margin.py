"""On a circuit the plan keeps ``circuit_road_margin`` from the edge, not the straight road's 1 cm."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import run_episode
from agents.smpc.qp_settings import QPTuning


@pytest.mark.slow
def test_a_plan_that_holds_the_edge_of_a_circuit_stays_on_the_road():
    # Behind a train of three on Spielberg the EV swerves to the left edge braking for a hairpin:
    # its plan held 4.44 m against a 4.45 m limit, the car drove 4.453 m where the road had
    # narrowed to 4.444 m (the stages are linearised along the previous plan): off the road at
    # step 59 with the 1 cm margin (0.12.2).
    env = gym.make("Overtake-v0", scenario="circuit_train", max_episode_steps=300)
    default = run_episode(env, agents.make("gp_smpc", env), seed=2977595109)
    assert default.outcome == "overtaken"
    thin = run_episode(env, agents.make("gp_smpc", env, circuit_road_margin=0.01), seed=2977595109)
    assert thin.outcome == "off_road", "the case this guards: with the thin margin it leaves the road"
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
