"""GP-SMPC in closed loop: the paper's behaviour, determinism, noise, fallbacks, the interface."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401
from gp_overtake_env.geometry import rectangle_clearance


def run(agent_name: str = "gp_smpc", scenario: str = "paper", seed: int = 0, config=None, **options):
    """``(states (T+1, 8) = [ev, tv], actions, diagnostics, final info)`` of one episode."""
    env = gym.make("Overtake-v0", scenario=scenario, config=config)
    agent = agents.make(agent_name, env, **options)
    episode = agents.run_episode(env, agent, seed=seed, keep_diagnostics=True)
    assert np.all(np.isfinite(episode.actions))
    states = np.hstack([episode.ev_states, episode.tv_states])
    return states, episode.actions, episode.diagnostics, episode.final_info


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
    assert set(diags[-1].counters.values()) == {0} and "qp_failures" in diags[-1].counters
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

    def __getattr__(self, name):  # everything else is the wrapped QP's (its mode, its settings)
        return getattr(self.qp, name)

    def solve(self, xi0, u_prev, rows, **kwargs):
        self.calls += 1
        if self.calls in self.fail_at:
            rows = np.tile([-1.0, 0.0, 20.0], (len(rows), 1))
        return self.qp.solve(xi0, u_prev, rows, **kwargs)


def test_an_infeasible_qp_applies_the_shifted_previous_plan_then_solves_again():
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, soft_collision=False, recover=False)  # the paper's rule alone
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
    agent = agents.make("gp_smpc", env, soft_collision=False, recover=False)  # the paper's rule alone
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


def test_hard_rows_have_no_slack_and_the_counters_match_the_steps():
    states, _, diags, info = run(soft_collision=False, scenario="multi_blocker", seed=3)
    assert not info["collision"]
    counters = diags[-1].counters
    # Every episode total equals what the per-step records say happened.
    assert counters["qp_failures"] == sum(not d.solved for d in diags)
    assert counters["fallback_shifted"] == sum(d.fallback == "shifted_plan" for d in diags)
    assert counters["fallback_safe"] == sum(d.fallback == "safe" for d in diags)
    assert all(d.fallback == "none" for d in diags if d.solved)
    solved = [d for d in diags if d.solved]
    assert solved and all(np.allclose(d.slack, 0.0, atol=1e-6) for d in solved)
    assert all(np.all(np.isnan(d.slack)) for d in diags if not d.solved)


def test_ev_input_constant_changes_the_paper_run(paper_run):
    """The ablation holds the EV state over the horizon in the GP input: other predictions, other actions."""
    _, actions, diags, _ = paper_run
    _, constant_actions, constant_diags, _ = run(ev_input="constant")
    n = min(len(actions), len(constant_actions))
    assert not np.allclose(actions[:n], constant_actions[:n])
    k = next(i for i, d in enumerate(diags) if d.case != "A")
    assert not np.allclose(diags[k + 3].tv_mean, constant_diags[k + 3].tv_mean)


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
    with pytest.raises(agents.UnknownAgentError, match="unknown agent"):
        agents.make("nope", env)
    with pytest.raises(agents.AgentOptionError, match="ev_input"):
        agents.make("gp_smpc", env, ev_input="frozen")
    with pytest.raises(agents.AgentOptionError, match="threads"):
        agents.make("gp_smpc", env, threads=0)


def test_flat_options_go_to_their_groups():
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, beta=0.9, n_samples=20, horizon=8, state_estimator="kalman")
    opt = agent.options
    assert opt.constraints.beta == 0.9 and opt.gp.n_samples == 20 and opt.qp.horizon == 8
    assert opt.estimator.state_estimator == "kalman"
    assert agents.make("mpc", env).options.constraints.tighten is False
    assert agents.make("mpc", env, tighten=True).options.constraints.tighten is True
    from agents.base import flat_options

    assert flat_options(opt)["beta"] == 0.9 and flat_options(opt)["capacity"] == 200


def test_the_agent_rebuilds_only_when_the_controller_spec_changes():
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make("gp_smpc", env)
    qp, predictor = agent.qp, agent.predictor
    for seed in range(3):  # every episode of a seeded family has another config, not another spec
        env.reset(seed=seed)
        agent.reset(seed=seed)
        assert agent.qp is qp and agent.predictor is predictor
    base = env.unwrapped.config
    env.unwrapped.config = base.replace(road_width=14.0)  # another road: a new spec
    agent.reset(seed=0)
    assert agent.qp is not qp and agent.qp.limits.d_max == pytest.approx(6.0 - agent.options.qp.road_margin)


def test_the_controller_spec_knows_nothing_of_the_opponent():
    from gp_overtake_env import OvertakeConfig

    a = OvertakeConfig()
    b = a.replace(
        tv_behavior="weaver", tv_init=(50.0, 40.0, 1.0, 0.0), tv_gain=((0, -1, 0, 0), (0, 0, -1, -1))
    )
    assert agents.ControllerSpec.from_config(a) == agents.ControllerSpec.from_config(b)
    noisy = a.replace(sensor_noise_std=0.2)
    assert agents.ControllerSpec.from_config(noisy).sensor_noise_std == (0.2, 0.2, 0.2, 0.2)


def test_building_and_running_an_agent_leaves_the_thread_limits_alone():
    """The per-step limit (option ``threads``) is restored after every step."""
    import threadpoolctl
    import torch

    def limits():
        return {i["filepath"]: i["num_threads"] for i in threadpoolctl.threadpool_info()}

    torch_before = torch.get_num_threads()
    torch.set_num_threads(2)  # a process that uses both cores
    threadpoolctl.threadpool_limits(limits=2)
    before = limits()
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env)
    seen = []
    predict = agent.predictor.predict

    def spying_predict(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return predict(*args, **kwargs)

    agent.predictor.predict = spying_predict
    agents.run_episode(env, agent, seed=0, max_steps=3)
    assert seen == [1, 1, 1], "one thread during each control step"
    assert torch.get_num_threads() == 2
    after = limits()
    assert {path: after[path] for path in before} == before
    with agents.limit_threads(1):
        assert torch.get_num_threads() == 1
        assert all(i["num_threads"] == 1 for i in threadpoolctl.threadpool_info())
    assert torch.get_num_threads() == 2
    torch.set_num_threads(torch_before)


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


@pytest.mark.parametrize(
    ("agent_name", "options", "named"),
    [
        ("gp_smpc", {"eps_safe": -5.0}, "eps_safe"),
        ("gp_smpc", {"beta": float("nan")}, "beta"),
        ("gp_smpc", {"n_samples": 2.5}, "n_samples"),
        ("gp_smpc", {"horizon": 10**6}, "horizon"),
        ("gp_smpc", {"eps_abs": 0.0}, "eps_abs"),
        ("gp_smpc", {"max_iter": 0}, "max_iter"),
        ("mpc", {"tighten": "yes"}, "tighten"),
        ("smpc_fixed", {"accel_std": (1.0, -0.4)}, "accel_std"),
        ("rule", {"clearance": float("inf")}, "clearance"),
        ("idle", {"follow_any_lane": 1}, "follow_any_lane"),
    ],
)
def test_every_bad_option_fails_at_make_naming_it(agent_name, options, named):
    env = gym.make("Overtake-v0", scenario="paper")
    with pytest.raises(agents.AgentOptionError, match=named):
        agents.make(agent_name, env, **options)


@pytest.mark.parametrize("name", ["gp_smpc", "mpc", "smpc_fixed"])
def test_an_mpc_agent_pickles_mid_episode_and_drives_on(name):
    import pickle

    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make(name, env)
    obs, info = env.reset(seed=4)
    agent.reset(seed=4)
    for _ in range(12):
        obs, _, _, _, info = env.step(agent.act(obs, info))
    clone_env, clone = pickle.loads(pickle.dumps((env, agent)))
    # The clone's QP is set up afresh (OSQP cannot be pickled): same problem, no warm start.
    for _ in range(10):
        action, cloned = agent.act(obs, info), clone.act(obs, info)
        np.testing.assert_allclose(cloned, action, atol=1e-3)
        obs, _, terminated, _, info = env.step(action)
        clone_env.step(action)
        if terminated:
            break
    assert clone.diagnostics.solved


@pytest.mark.parametrize("seed", [3528156938, 4133751525])
def test_the_mpc_keeps_a_margin_to_the_off_road_limit(seed):
    """With the QP's road bound equal to the env's limit, these episodes left the road by ~3 µm."""
    env = gym.make("Overtake-v0", scenario="blocking")
    episode = agents.run_episode(env, agents.make("mpc", env), seed=seed)
    assert episode.outcome == "overtaken"
    assert np.max(np.abs(episode.ev_states[:, 1])) <= env.unwrapped.config.d_max - 0.005


def test_a_reused_agent_drives_an_episode_as_a_new_one_does():
    # The benchmark keeps one agent per worker; until 0.12.7 its GP started an episode from the
    # previous episode's noise-adjusted hyperparameters, so a resumed run differed from a whole one.
    env = gym.make("Overtake-v0", scenario="noisy")
    reused = agents.make("gp_smpc", env)
    agents.run_episode(env, reused, seed=5)
    again = agents.run_episode(env, reused, seed=2)
    fresh = agents.run_episode(env, agents.make("gp_smpc", env), seed=2)
    assert np.array_equal(again.actions, fresh.actions)
