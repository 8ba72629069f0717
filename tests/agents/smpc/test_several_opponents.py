"""MPC agents against several opponents: the QP's row blocks, the gap choice, closed loops."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import run_episode
from agents.smpc.constraints import FOLLOW
from agents.smpc.gap_choice import OpponentGap, choose_sides, combination_cost
from agents.smpc.qp import OvertakeQP, QPTuning, VehicleLimits


def _gap(x, y, held=None, locked=False, vx=45.0, can_follow=False, way_back=False):
    return OpponentGap(
        x=x, vx=vx, left_target=y + 2.5, right_target=y - 2.5, rear=5.0, front=8.0, room=(-4.0, 4.0),
        held=held, locked=locked, can_follow=can_follow, way_back=way_back,
    )  # fmt: skip


def test_the_qp_enforces_every_opponents_block_of_rows():
    n = 10
    qp = OvertakeQP(QPTuning(horizon=n, soft_collision=False), VehicleLimits(), opponents=3)
    xi0 = np.array([0.0, 0.0, 0.0, 60.0])
    qp.reset(xi0)
    rows = np.zeros((3 * n, 3))
    rows[2 * n : 3 * n] = (-1.0, 0.0, 1.5)  # opponent 2: d_k >= 1.5 at every step
    result = qp.solve(xi0, np.zeros(2), rows)
    assert result.solved
    assert np.all(result.states[1:, 1] >= 1.5 - 1e-4)
    with pytest.raises(ValueError, match=r"shape \(30, 3\) \(N per opponent\)"):
        qp.solve(xi0, np.zeros(2), np.zeros((n, 3)))


def test_the_gap_choice_refuses_a_slalom_the_car_cannot_drive():
    # The first TV on the centre line, the second 12 m on at y = -3: right-then-left is a slalom,
    # right-right leaves no room beside the second; left of both is the gap.
    gaps = [_gap(30.0, 0.0), _gap(42.0, -3.0)]
    assert choose_sides(gaps, 0.0, -1.5, 60.0, 5.0) == ("left", "left")
    slalom = combination_cost(("right", "left"), gaps, 0.0, -1.5, 60.0, 5.0)
    assert slalom > combination_cost(("left", "left"), gaps, 0.0, -1.5, 60.0, 5.0) + 50.0


def test_no_gap_means_falling_in_behind_if_the_car_still_can():
    # Both TVs side by side in the pack's middle, the road leaves no room beside either: follow.
    boxed = [_gap(30.0, 2.0, can_follow=True), _gap(32.0, -2.0, can_follow=True)]
    assert choose_sides(boxed, 0.0, 0.0, 60.0, 5.0) == (FOLLOW, None)
    too_late = [_gap(30.0, 2.0), _gap(32.0, -2.0)]
    assert FOLLOW not in choose_sides(too_late, 0.0, 0.0, 60.0, 5.0)
    # Inside the rectangle's front extent but with the way back behind the first body: follow.
    inside = [_gap(30.0, 2.0, way_back=True), _gap(32.0, -2.0)]
    assert choose_sides(inside, 0.0, 0.0, 60.0, 5.0) == (FOLLOW, None)
    # A pass that misses nothing is still taken: the way back only replaces a pass that cannot work.
    assert choose_sides([_gap(40.0, 0.0, way_back=True)], 0.0, 0.0, 60.0, 5.0) != (FOLLOW,)


def test_a_locked_side_is_kept_and_holding_a_side_is_preferred():
    gaps = [_gap(6.0, 0.0, held="right", locked=True), _gap(60.0, 0.0)]
    assert choose_sides(gaps, 0.0, -3.0, 60.0, 5.0)[0] == "right"
    # Two equally good sides: the held one wins (no flip-flop).
    assert choose_sides([_gap(40.0, 0.0, held="left")], 0.0, 0.0, 60.0, 5.0) == ("left",)
    assert choose_sides([_gap(40.0, 0.0, held="right")], 0.0, 0.0, 60.0, 5.0) == ("right",)


@pytest.mark.parametrize("name", ["mpc", "smpc_fixed", "gp_smpc"])
def test_mpc_agents_race_a_train(name):
    env = gym.make("Overtake-v0", scenario="train", max_episode_steps=60)
    agent = agents.make(name, env)
    episode = run_episode(env, agent, seed=0, keep_diagnostics=True)
    assert episode.outcome in ("overtaken", "collision", "timeout", "off_road")
    diag = episode.diagnostics[0]
    assert diag.constraint_rows.shape == (3 * agent.horizon, 3) and len(diag.opponent_cases) == 3
    assert len(agent.opponent_models) == 3
    assert len({id(m.predictor) for m in agent.opponent_models}) == 3  # one predictor (GP) each


def test_collision_rows_are_hard_by_default_and_soft_on_request():
    one = gym.make("Overtake-v0", scenario="blocking")
    train = gym.make("Overtake-v0", scenario="train")  # the preset draws its 3 opponents at reset
    assert agents.make("gp_smpc", one).qp.soft_collision is False
    assert agents.make("gp_smpc", one, soft_collision=True).qp.soft_collision is True
    assert agents.make("gp_smpc", train).qp.soft_collision is False
    assert agents.make("gp_smpc", train, soft_collision=True).qp.soft_collision is True
    assert agents.make("mpc", one, soft_collision=False).qp.soft_collision is False
