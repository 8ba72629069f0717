"""GP-SMPC in closed loop: the paper's behaviour, determinism, noise, fallbacks, the interface."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401
from gp_overtake_env.geometry import rectangle_clearance


def run(agent_name: str = "gp_smpc", scenario: str = "paper", seed: int = 0, config=None, **options):
    env = gym.make("Overtake-v0", scenario=scenario, config=config)
    agent = agents.make(agent_name, env, **options)
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    states, actions, diags = [np.concatenate([info["ev_state"], info["tv_state"]])], [], []
    while True:
        action = agent.act(obs, info)
        assert np.all(np.isfinite(action))
        actions.append(action)
        diags.append(agent.diagnostics)
        obs, _, terminated, truncated, info = env.step(action)
        states.append(np.concatenate([info["ev_state"], info["tv_state"]]))
        if terminated or truncated:
            return np.array(states), np.array(actions), diags, info


@pytest.fixture(scope="module")
def paper_run():
    return run()


def _clearance(states: np.ndarray) -> float:
    return min(
        rectangle_clearance((s[0], s[1], s[2]), (s[4], s[6], np.arctan2(s[7], s[5])), 5.0, 2.0)
        for s in states
    )


def test_paper_scenario_overtakes_like_results_tex(paper_run):
    states, actions, diags, info = paper_run
    assert info["overtaken"] and not info["collision"] and not info["off_road"]
    sides = [d.side for d in diags if d.case != "A"]
    assert sides[0] == "left", "the EV first heads to pass on the left"
    switch = next(k for k, d in enumerate(diags) if d.case != "A" and d.side != "left")
    assert 14 <= switch <= 22, f"the switch to the right comes at about step 17, got {switch}"
    alongside = next(k for k, s in enumerate(states) if s[0] >= s[4])
    assert states[alongside, 1] < states[alongside, 6], "it passes on the right"
    assert np.all(np.abs(states[:, 3] - 60.0) < 1.0), "speed stays near 60 m/s"
    assert _clearance(states) > 0.45, "about eps_safe = 0.5 m between the bodies"
    assert diags[-1].counters == {"qp_failures": 0, "fallback_shifted": 0, "fallback_safe": 0}
    first_left = next(k for k, d in enumerate(diags) if d.case != "A")
    assert np.max(states[first_left : switch + 1, 1]) > 0.5, "it really moved left before switching"


def test_same_seed_gives_the_identical_trajectory(paper_run):
    states, actions, _, _ = paper_run
    states2, actions2, _, _ = run()
    assert np.array_equal(states, states2)
    assert np.array_equal(actions, actions2)


def test_diagnostics_expose_the_internals(paper_run):
    _, _, diags, _ = paper_run
    d = diags[20]
    n, m = 10, 50
    assert d.plan_states.shape == (n + 1, 4) and d.plan_inputs.shape == (n, 2)
    assert d.tv_samples.shape == (m, n + 1, 4)
    assert d.tv_mean.shape == d.tv_var.shape == (n + 1, 4)
    assert np.all(d.tv_var >= 0.0)
    assert d.constraint_rows.shape == (n, 3) and d.case in "ABCDE"
    assert d.beta == 0.95 and d.eta == pytest.approx(-2 * np.log(0.05))
    assert d.solver_status == "solved" and d.solved and d.fallback == "none"
    assert set(d.timings_ms) >= {"gp_update", "sampling", "constraints", "qp", "total"}
    assert d.gp_size == 20


def test_sensor_noise_with_the_filter_stays_collision_free():
    for seed in range(4):
        states, _, diags, info = run(seed=seed, config={"sensor_noise_std": 0.2})
        assert info["overtaken"], f"seed {seed}: {info}"
        assert _clearance(states) > 0.2
        assert diags[-1].counters["fallback_safe"] == 0


def test_the_filter_is_on_only_with_noise():
    env = gym.make("Overtake-v0", scenario="paper")
    assert agents.make("gp_smpc", env).tv_filter is None
    noisy = gym.make("Overtake-v0", scenario="paper", config={"sensor_noise_std": 0.2})
    assert agents.make("gp_smpc", noisy).tv_filter is not None
    assert agents.make("gp_smpc", noisy, state_estimator="none").tv_filter is None


class _FailingOnce:
    """Wraps the agent's QP: at the given solves it gets a genuinely infeasible collision row.

    ``d_k >= 20`` at every step lies beyond the road: with the paper's hard rows OSQP reports
    the problem infeasible, and its iterate must never reach the env.
    """

    def __init__(self, qp, fail_at: set[int]) -> None:
        self.qp, self.fail_at, self.calls = qp, fail_at, 0

    def reset(self, *args, **kwargs):
        return self.qp.reset(*args, **kwargs)

    def solve(self, xi0, u_prev, rows):
        self.calls += 1
        if self.calls in self.fail_at:
            rows = np.tile([-1.0, 0.0, 20.0], (len(rows), 1))
        return self.qp.solve(xi0, u_prev, rows)


def test_an_infeasible_qp_applies_the_shifted_previous_plan_then_solves_again():
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, soft_collision=False)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    agent.qp = _FailingOnce(agent.qp, {6})
    for step in range(1, 9):
        action = agent.act(obs, info)
        diag = agent.diagnostics
        if step == 5:
            plan = diag.plan_inputs.copy()
        if step == 6:
            assert diag.fallback == "shifted_plan" and not diag.solved
            assert "infeasible" in diag.solver_status
            np.testing.assert_array_equal(action, plan[1])
            assert diag.counters["qp_failures"] == 1 and diag.counters["fallback_shifted"] == 1
        if step == 7:
            assert diag.solved and diag.fallback == "none", "the next feasible step solves again"
        obs, _, _, _, info = env.step(action)


def test_when_the_plan_runs_out_the_safe_fallback_brakes_and_holds_the_lane():
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, soft_collision=False)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    agent.qp = _FailingOnce(agent.qp, set(range(2, 40)))
    modes = []
    for _ in range(16):
        action = agent.act(obs, info)
        modes.append(agent.diagnostics.fallback)
        assert np.all(np.isfinite(action))
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
    assert modes[0] == "none" and modes[1:10] == ["shifted_plan"] * 9
    assert set(modes[10:]) == {"safe"}
    assert agent.diagnostics.counters["fallback_safe"] == 6
    assert info["ev_state"][3] < 60.0 - 5.0, "the safe fallback brakes"
    assert agent.diagnostics.action[0] < 0.0


def test_hard_rows_option_and_its_failure_counting():
    states, _, diags, info = run(soft_collision=False)
    assert not info["collision"]
    counters = diags[-1].counters
    assert counters["qp_failures"] == counters["fallback_shifted"] + counters["fallback_safe"]
    assert all(np.all(np.isnan(d.slack)) or np.allclose(d.slack, 0.0, atol=1e-6) for d in diags)


def test_options_are_validated():
    env = gym.make("Overtake-v0", scenario="paper")
    with pytest.raises(ValueError, match="unknown option"):
        agents.make("gp_smpc", env, bta=0.9)
    with pytest.raises(ValueError, match="beta"):
        agents.make("gp_smpc", env, beta=1.5)
    with pytest.raises(ValueError, match="sampler"):
        agents.make("gp_smpc", env, sampler="bogus")
    with pytest.raises(ValueError, match="prior_mean"):
        agents.make("gp_smpc", env, prior_mean="linear")
    with pytest.raises(ValueError, match="unknown agent"):
        agents.make("nope", env)


def test_bad_observations_are_rejected():
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("mpc", env)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    with pytest.raises(ValueError, match="observation"):
        agent.act(np.full(8, np.nan), info)
    with pytest.raises(ValueError, match="observation"):
        agent.act(obs[:4], info)


def test_sb3_evaluate_policy_drives_the_agent():
    from stable_baselines3.common.evaluation import evaluate_policy

    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env)
    agent.reset(seed=0)
    mean, _ = evaluate_policy(agent, env, n_eval_episodes=1, warn=False)
    assert mean > 90.0, "the overtake bonus (100) dominates the return"


def test_overlay_renders(paper_run):
    env = gym.make("Overtake-v0", scenario="paper", render_mode="rgb_array")
    agent = agents.make("gp_smpc", env)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    for _ in range(15):
        obs, *_, info = env.step(agent.act(obs, info))
    plain = env.render()
    env.unwrapped.set_overlay(agent.overlay())
    drawn = env.render()
    assert drawn.shape == plain.shape and not np.array_equal(drawn, plain)
    env.close()
