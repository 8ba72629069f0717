"""On a circuit a plan far from the one its stages were linearised along is re-solved along itself."""

from __future__ import annotations

import gymnasium as gym
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import run_episode


@pytest.mark.slow
def test_a_plan_far_from_its_linearisation_is_resolved_and_the_car_stays_on_the_road():
    # A paper blocker brakes from 40 to 14 m/s into a Budapest corner 50 m ahead and pulls away:
    # the GP predicts it stopping, the EV plans to stop (the next stages linearised at 0-2 m/s),
    # then the blocker is predicted to pull away and the QP's plan along those slow stages steered
    # 0.6 rad at 22 m/s: a swerve to the road edge and off it at step 145 (0.12.1).
    env = gym.make(
        "Overtake-v0", scenario="circuit", config={"tv_behavior": "paper_blocker"}, max_episode_steps=300
    )
    default = run_episode(env, agents.make("gp_smpc", env), seed=5011, keep_diagnostics=True)
    assert default.outcome == "overtaken"
    assert default.diagnostics[-1].counters["relinearized"] > 0
    without = run_episode(env, agents.make("gp_smpc", env, relinearize=False), seed=5011)
    assert without.outcome == "off_road", "the case this guards: without the re-solve it leaves the road"
    env.close()


def test_the_straight_road_is_never_relinearised():
    env = gym.make("Overtake-v0", scenario="paper")
    episode = run_episode(env, agents.make("gp_smpc", env), seed=0, keep_diagnostics=True)
    assert episode.diagnostics[-1].counters["relinearized"] == 0
    env.close()


@pytest.mark.parametrize("bad", [0, 1.0, "yes", None])
def test_the_relinearisation_switch_is_a_validated_option(bad: object):
    env = gym.make("Overtake-v0", scenario="circuit")
    with pytest.raises(ValueError, match="relinearize"):
        agents.make("gp_smpc", env, relinearize=bad)
    assert agents.make("mpc", env, relinearize=False).options.qp.relinearize is False
    env.close()
