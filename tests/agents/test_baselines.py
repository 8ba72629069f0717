"""Baseline agents (``rule``, ``idle``) and a closed-loop smoke test of every MPC agent."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

PASSIVE_SEEDS = range(20)


def _make(name: str, scenario: str = "paper", config: dict | None = None, **options):
    env = gym.make("Overtake-v0", scenario=scenario, config=config)
    return env, agents.make(name, env, **options)


def _episode(env, agent, seed: int | None = 0):
    """Run one episode; returns (final info, steps, actions (T, 2), EV states (T+1, 4))."""
    episode = agents.run_episode(env, agent, seed=seed)
    return episode.final_info, episode.steps, episode.actions, episode.ev_states


@pytest.mark.parametrize("name", ["rule", "mpc", "smpc_fixed", "gp_smpc"])
def test_every_overtaker_passes_the_paper_blocker_cleanly(name):
    env, agent = _make(name)
    info, steps, actions, ev = _episode(env, agent)
    assert info["overtaken"] and not info["collision"] and not info["off_road"]
    cfg = env.unwrapped.config
    assert np.all(actions >= np.array(cfg.ev_u_min) - 1e-9) and np.all(
        actions <= np.array(cfg.ev_u_max) + 1e-9
    )
    assert np.max(np.abs(ev[:, 1])) <= cfg.d_max
    assert steps < gp_overtake_env.MAX_EPISODE_STEPS, "passed before the time limit"


def test_idle_runs_the_paper_scenario_to_the_time_limit_behind_the_tv():
    env, agent = _make("idle")
    info, steps, _, ev = _episode(env, agent)
    assert not info["overtaken"] and not info["collision"] and not info["off_road"]
    assert steps == gp_overtake_env.MAX_EPISODE_STEPS
    assert np.all(ev[:, 0] < np.asarray(info["tv_state"])[0])


@pytest.mark.parametrize("name", ["rule", "mpc"])
def test_never_leaves_the_road_on_passive(name):
    env, agent = _make(name, "passive")
    limit = env.unwrapped.config.d_max
    for seed in PASSIVE_SEEDS:
        info, _, _, ev = _episode(env, agent, seed)
        assert not info["off_road"], f"seed {seed}"
        assert np.max(np.abs(ev[:, 1])) <= limit, f"seed {seed}"


def test_rule_overtakes_the_passive_tv_in_most_seeds():
    env, agent = _make("rule", "passive")
    results = [_episode(env, agent, seed)[0] for seed in PASSIVE_SEEDS]
    overtaken = sum(info["overtaken"] and not info["collision"] for info in results)
    assert overtaken >= 0.8 * len(results), f"overtook {overtaken}/{len(results)}"
    assert not any(info["collision"] for info in results)


def test_rule_overtakes_the_paper_blocker_without_collision():
    env, agent = _make("rule")
    info, steps, _, _ = _episode(env, agent)
    assert info["overtaken"] and not info["collision"], steps


def test_idle_never_overtakes_a_blocking_tv():
    env, agent = _make("idle", "blocking")
    for seed in range(20):
        info, steps, _, _ = _episode(env, agent, seed)
        assert not info["overtaken"] and not info["collision"] and not info["off_road"], f"seed {seed}"


def test_idle_does_not_collide_on_passive():
    env, agent = _make("idle", "passive")
    for seed in PASSIVE_SEEDS:
        info, _, _, _ = _episode(env, agent, seed)
        assert not info["collision"] and not info["off_road"], f"seed {seed}"


@pytest.mark.parametrize("name", ["rule", "idle"])
@pytest.mark.parametrize("scenario", ["blocking", "weaver"])
def test_actions_respect_bounds_and_rates(name, scenario):
    env, agent = _make(name, scenario)
    cfg = env.unwrapped.config
    lo, hi, du = np.array(cfg.ev_u_min), np.array(cfg.ev_u_max), np.array(cfg.ev_du_max)
    for seed in range(5):
        _, _, actions, _ = _episode(env, agent, seed)
        assert np.all(actions >= lo - 1e-12) and np.all(actions <= hi + 1e-12)
        steps = np.diff(np.vstack([np.zeros(2), actions]), axis=0)
        assert np.all(np.abs(steps) <= du + 1e-12), np.abs(steps).max(axis=0)


def test_rule_keeps_a_lane_change_well_damped():
    # The TV far ahead and as fast as the EV: the rule agent only has to move beside its line.
    config = {"ev_init": (0.0, 0.0, 0.0, 60.0), "tv_init": (400.0, 60.0, 0.0, 0.0), "tv_behavior": "passive"}
    env, agent = _make("rule", "paper", config)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    d, phi = [], []
    for _ in range(60):
        obs, *_ = env.step(agent.act(obs, info))
        d.append(obs[1])
        phi.append(obs[2])
    target = agent.diagnostics.d_target
    assert target == pytest.approx(2.0 + agent.options.clearance), "left of the TV by width + clearance"
    d = np.array(d)
    assert abs(d[-1] - target) < 0.05, "settles on the target"
    assert np.all(np.diff(d) >= -1e-6), "monotonic: no oscillation"
    assert d.max() <= target + 0.05, "no overshoot"
    assert max(np.abs(phi)) <= 0.15 and abs(phi[-1]) < 1e-3


@pytest.mark.parametrize(("tv_y", "side"), [(3.0, "right"), (-3.0, "left"), (0.0, "left")])
def test_rule_picks_the_side_with_more_room(tv_y, side):
    env, agent = _make("rule", "paper", {"tv_init": (80.0, 50.0, tv_y, 0.0), "tv_behavior": "passive"})
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    agent.act(obs, info)
    assert agent.diagnostics.side == side


def test_rule_does_not_flip_sides_every_step():
    env, agent = _make("rule", "blocking")
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        agent.reset(seed=seed)
        sides = []
        while True:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            sides.append(agent.diagnostics.side)
            if terminated or truncated:
                break
        flips = sum(a != b for a, b in zip(sides, sides[1:], strict=False))
        assert flips <= 3, f"seed {seed}: {flips} side switches"
        assert agent.diagnostics.counters["side_switches"] == flips


@pytest.mark.parametrize("name", ["rule", "idle"])
def test_unknown_option_raises(name):
    env = gym.make("Overtake-v0", scenario="paper")
    with pytest.raises(ValueError, match="valid options"):
        agents.make(name, env, no_such_option=1)
    with pytest.raises(ValueError, match="pole"):
        agents.make(name, env, pole=1.5)


def test_options_change_the_behaviour():
    env, agent = _make("idle", "paper", {"tv_init": (60.0, 40.0, 0.0, 0.0), "tv_behavior": "passive"})
    info, _, _, ev_default = _episode(env, agent)
    env2, agent2 = _make(
        "idle", "paper", {"tv_init": (60.0, 40.0, 0.0, 0.0), "tv_behavior": "passive"}, time_gap=2.0
    )
    _, _, _, ev_long_gap = _episode(env2, agent2)
    gap_default = 60.0 + 40.0 * 0.2 * (len(ev_default) - 1) - ev_default[-1, 0]
    gap_long = 60.0 + 40.0 * 0.2 * (len(ev_long_gap) - 1) - ev_long_gap[-1, 0]
    assert gap_long > gap_default + 10.0


@pytest.mark.parametrize("name", ["rule", "idle"])
def test_a_vanishing_lateral_speed_of_the_tv_is_no_division_by_zero(name):
    # The blocking TV's vy decays towards 0; below ~1e-154 m/s its square underflowed to 0 and the
    # closest-approach time divided by it (idle crashed at step 1444 of blocking's seed 0, unwrapped).
    env, agent = _make(name, "paper")
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    for vy in (1e-170, -1e-162, 0.0):
        obs[7] = vy
        assert np.all(np.isfinite(agent.act(obs, info)))
