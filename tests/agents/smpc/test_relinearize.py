"""On a circuit a plan far from the one its stages were linearised along is re-solved along itself."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import run_episode
from agents.smpc.qp import QPResult
from agents.smpc.recovery import GRIP_TOLERANCE


def _after_one_step(**options: object) -> tuple[Any, np.ndarray, np.ndarray, QPResult]:
    """A GP-SMPC agent one step into a Budapest episode, with its state, rows and that step's plan."""
    env = gym.make(
        "Overtake-v0", scenario="circuit", config={"track": "Budapest", "tv_behavior": "paper_blocker"}
    )
    agent = agents.make("gp_smpc", env, **options)
    obs, info = env.reset(seed=5011)
    agent.reset(seed=5011)
    agent.act(obs, info)
    diag = agent.diagnostics
    ev = np.asarray(info["ev_state"], dtype=float)
    plan = QPResult(
        solved=True, status="solved", inputs=diag.plan_inputs.copy(), states=diag.plan_states.copy()
    )
    env.close()
    return agent, ev, diag.constraint_rows, plan


def test_a_plan_that_steers_beyond_the_grip_at_its_own_speeds_is_resolved_along_itself():
    # What the stages of a much slower previous plan let through (0.12.1: 0.6 rad at 22 m/s behind a
    # paper_blocker pulling out of a Budapest corner, then off the road): steering that the car
    # cannot have at the plan's speeds. Re-solved with the stages linearised along that plan, the
    # grip rows hold at its speeds and the new plan steers within the grip at its own.
    agent, ev, rows, plan = _after_one_step()
    grip = np.array([agent.road.grip_steering(float(v)) for v in plan.states[:-1, 3]])
    plan.inputs[3:, 1] = np.where(np.arange(len(grip) - 3) % 2, -1.0, 1.0) * (grip[3:] + 0.2)
    solves = []
    solve = agent.qp.solve
    agent.qp.solve = lambda *args, **kwargs: solves.append(kwargs["stages"]) or solve(*args, **kwargs)
    again = agent._relinearized(ev, rows, plan)
    # one re-solve, its stages linearised at the plan's own states (speeds) and inputs
    assert len(solves) == 1 and solves[0] is agent._stages
    np.testing.assert_array_equal(solves[0].v_bar, plan.states[:-1, 3])
    assert agent.counters["relinearized"] == 1 and agent.counters["relinearize_failed"] == 0
    assert again is not plan and again.solved
    own_grip = np.array([agent.road.grip_steering(float(v)) for v in again.states[:-1, 3]])
    assert np.all(np.abs(again.inputs[:, 1]) <= own_grip + GRIP_TOLERANCE)


def test_a_plan_within_the_grip_or_the_switch_off_keeps_the_plan():
    agent, ev, rows, plan = _after_one_step()
    assert agent._relinearized(ev, rows, plan) is plan  # the step's own plan is within the grip
    assert agent.counters["relinearized"] == 0
    agent, ev, rows, plan = _after_one_step(relinearize=False)
    plan.inputs[:, 1] = 0.59
    assert agent._relinearized(ev, rows, plan) is plan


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
