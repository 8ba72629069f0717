"""Safe while the opponent is barely known: the fast weaver close ahead, side switches against the
EV's heading, plans that leave the road in reality, and fallbacks after an infeasible QP."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.smpc.constraints import ConstraintGenerator, ConstraintTuning
from agents.smpc.fallback import hold_lane_input, rollout_ev
from agents.spec import ControllerSpec

N, DT = 10, 0.2
FAST_WEAVE = {"tv_behavior": "weaver", "tv_weave_amplitude": 1.0, "tv_weave_period": 9.9}
# Found by a seeded search around "the TV 40 m ahead": the EV closes in at 13 m/s, so the safety
# rectangle's braking-distance extent starts 2 m in front of it and the first plan swerves 5 m to
# the right road edge at once. Planned to the QP's bound, the real car ended 1.7 cm off the road
# (gp_smpc, smpc_fixed and mpc alike), after two QP failures whose shifted plans drove on.
REPRODUCED = {"tv_init": (38.7, 45.35, 0.27, 0.0), "ev_init": (0.0, 0.015, 0.0, 58.1), "tv_weave_phase": 4.33}


def _neighbour(**changes: float) -> dict:
    case = dict(REPRODUCED)
    tv, ev = list(case["tv_init"]), list(case["ev_init"])
    tv[0] += changes.get("gap", 0.0)
    tv[2] += changes.get("y", 0.0)
    ev[3] += changes.get("v", 0.0)
    case.update(tv_init=tuple(tv), ev_init=tuple(ev))
    case["tv_weave_phase"] += changes.get("phase", 0.0)
    return case


CASES = {
    "reproduced": REPRODUCED,
    "closer": _neighbour(gap=-1.0),
    "further": _neighbour(gap=1.0),
    "tv_more_left": _neighbour(y=0.1),
    "ev_slower": _neighbour(v=-1.0),
    "other_phase": _neighbour(phase=0.3),
}


def _run(agent_name: str, case: dict, **options):
    env = gym.make("Overtake-v0", config={**FAST_WEAVE, **case})
    agent = agents.make(agent_name, env, **options)
    return env, agents.run_episode(env, agent, seed=0, keep_diagnostics=True)


def _assert_counted(episode) -> None:
    """Every failed solve is counted once, by what replaced its plan (the recovery or the chain)."""
    counters = episode.diagnostics[-1].counters
    assert counters["qp_failures"] == sum(d.fallback != "none" for d in episode.diagnostics)
    assert sum(v for k, v in counters.items() if k.startswith("fallback_")) == counters["qp_failures"]


@pytest.mark.parametrize("name", list(CASES))
def test_gp_smpc_overtakes_the_fast_weaver_on_the_road(name):
    env, episode = _run("gp_smpc", CASES[name])
    assert episode.outcome == "overtaken", f"{name}: {episode.outcome}"
    assert np.max(np.abs(episode.ev_states[:, 1])) <= env.unwrapped.config.d_max
    _assert_counted(episode)


@pytest.mark.parametrize("agent_name", ["smpc_fixed", "mpc"])
def test_the_baselines_overtake_the_reproduced_weaver_on_the_road(agent_name):
    _, episode = _run(agent_name, REPRODUCED)
    assert episode.outcome == "overtaken", f"{agent_name}: {episode.outcome}"
    _assert_counted(episode)


def test_a_plan_that_leaves_the_road_in_reality_is_re_solved_inside_it():
    """The first plan of the reproduced case: to the QP's bound in the linearised model, past the
    road in the EV's own one; re-solved with the bound tightened by the excess."""
    env, episode = _run("mpc", REPRODUCED, soft_collision=True)  # hard rows: no solution at step 0
    first = episode.diagnostics[0]
    assert first.solved and first.road_check == "solved"
    spec = ControllerSpec.from_config(env.unwrapped.config)
    reality = rollout_ev(episode.ev_states[0], first.plan_inputs, spec)
    assert np.max(np.abs(reality[:, 1])) <= spec.d_max


# --- side switches ------------------------------------------------------------------------
def _tv(x0: float, y0: float, vx: float = 50.0) -> np.ndarray:
    k = np.arange(N + 1)
    return np.column_stack([x0 + vx * DT * k, np.full(N + 1, vx), np.full(N + 1, y0), np.zeros(N + 1)])


def _side_after(ev_heading: float) -> str | None:
    """The pass side after the left gets blocked, for an EV left of the TV heading ``ev_heading``."""
    gen = ConstraintGenerator(ConstraintTuning())
    ev = np.array([0.0, 1.5, 0.0, 60.0])
    s_pred = 60.0 * DT * np.arange(1, N + 1)
    gen.generate(ev, s_pred, _tv(60.0, 0.0), np.zeros((N + 1, 4)))  # open road: pass left
    assert gen.side == "left"
    ev[2] = ev_heading
    # The TV drifts left: the left is blocked at the horizon's end, the right is open.
    tv = _tv(40.0, 0.0)
    tv[:, 2] = np.linspace(0.0, 2.0, N + 1)
    return gen.generate(ev, s_pred, tv, np.zeros((N + 1, 4))).side


def test_no_switch_against_the_evs_own_sideways_motion():
    """Heading left at 0.25 rad (3 m a step away from the right), the right rear corner 3 m to the
    right at step 5: 6 m in 5 steps is more than ``lateral_reach`` (1 m a step): refused."""
    assert _side_after(0.25) == "left"


def test_a_merely_late_switch_is_still_made():
    """Driving straight, the same switch is made: its rows incline through the TV's body."""
    assert _side_after(0.0) == "right"


# --- fallbacks after an infeasible QP --------------------------------------------------------
INFEASIBLE = np.tile([-1.0, 0.0, 20.0], (N, 1))
"""``d_k >= 20`` at every step: beyond the road, no QP with hard rows can meet it."""


def _with_infeasible_rows(agent) -> None:
    generate = agent.constraints.generate

    def infeasible(*args):
        cs = generate(*args)
        cs.rows = INFEASIBLE.copy()
        return cs

    agent.constraints.generate = infeasible


def _drive_with_an_outward_plan(steps: int):
    """EV 4 m left, heading out, a stored plan that steers further out; every QP infeasible."""
    config = {"ev_init": (0.0, 4.0, 0.04, 60.0), "tv_init": (150.0, 50.0, 0.0, 0.0), "tv_behavior": "passive"}
    env = gym.make("Overtake-v0", config=config)
    agent = agents.make("mpc", env, soft_collision=False, recover=False)  # the fallback chain alone
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    spec = agent.spec
    outward = np.tile([0.0, 0.03], (N, 1))
    agent._plan_inputs = outward
    agent._plan_states = np.vstack([obs[:4], rollout_ev(obs[:4], outward, spec)])
    agent._plan_age = 0
    assert np.max(rollout_ev(obs[:4], outward[1:], spec)[:, 1]) > spec.d_max, "replayed, it leaves"
    _with_infeasible_rows(agent)
    diags, ds = [], [obs[1]]
    for _ in range(steps):
        obs, _, terminated, _, info = env.step(agent.act(obs, info))
        diags.append(agent.diagnostics)
        ds.append(info["ev_state"][1])
        if terminated:
            break
    return env, diags, np.array(ds), info


def test_an_infeasible_qp_falls_back_to_inputs_that_keep_the_ev_on_the_road():
    env, diags, ds, info = _drive_with_an_outward_plan(20)
    assert not info["off_road"] and np.max(np.abs(ds)) <= env.unwrapped.config.d_max
    assert len(diags) == 20 and not any(d.solved for d in diags), "every solve fails, loudly"
    first = diags[0]
    assert first.fallback == "safe", "the stored plan would leave the road: not replayed"
    assert "infeasible" in first.solver_status and first.recovery_status == "solved"
    counters = diags[-1].counters
    assert counters["qp_failures"] == 20
    assert counters["fallback_shifted"] + counters["fallback_safe"] == 20
    assert counters["fallback_shifted"] == sum(d.fallback == "shifted_plan" for d in diags) > 0


def test_the_hold_lane_input_brakes_and_steers_back_from_the_edge():
    spec = ControllerSpec()
    ev = np.array([0.0, 4.6, 0.08, 60.0])
    u_prev = np.array([0.0, 0.05])
    states, u = [ev], u_prev
    for _ in range(15):
        u = hold_lane_input(states[-1], u, spec)
        assert u[0] <= 0.0 and abs(u[1] - u_prev[1]) <= spec.ev_du_max[1] + 1e-12
        u_prev = u
        states.append(rollout_ev(states[-1], u[None, :], spec)[0])
    d = np.array(states)[:, 1]
    assert np.max(np.abs(d)) <= spec.d_max
    assert abs(d[-1]) < spec.d_max - 0.5, "back inside the lane band"
    assert states[-1][3] < 60.0 - 10.0, "braking"


def test_per_step_road_bounds_tighten_the_qp():
    from agents.smpc.qp import OvertakeQP, QPTuning

    qp = OvertakeQP(QPTuning(soft_collision=True))
    xi0 = np.array([0.0, 3.0, 0.0, 60.0])
    qp.reset(xi0)
    push_left = np.tile([-1.0, 0.0, 4.8], (N, 1))  # d_k >= 4.8 (soft): towards the left edge
    wide = qp.solve(xi0, np.zeros(2), push_left)
    bounds = np.full(N, 4.6)
    bounds[4:] = 4.3
    tight = qp.solve(xi0, np.zeros(2), push_left, road_bounds=bounds)
    assert wide.solved and tight.solved
    assert np.max(wide.states[1:, 1]) > 4.7
    assert np.all(tight.states[1:, 1] <= bounds + 1e-4)
    with pytest.raises(ValueError, match="road_bounds"):
        qp.solve(xi0, np.zeros(2), push_left, road_bounds=np.full(N - 1, 4.0))
