"""Against several opponents on the straight road a plan whose rollout breaks its rows is re-solved along
that rollout (``QPTuning.relinearize_rollout``, :mod:`agents.smpc.rollout_check`): the excess measured
on the rows, the model linearised along the rollout, the QP solving with it, the episode it saves, and
nowhere else."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.smpc.fallback import rollout_ev
from agents.smpc.prediction_model import StageModel, linearize_discretize
from agents.smpc.qp import QPTuning
from agents.smpc.rollout_check import model_along, rollout_excess
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family

N = 10
XI0 = np.array([0.0, 1.5, 0.0, 50.0])  # the straight_qp fixture's reset state
U0 = np.zeros(2)
# Opponent 0: d >= 3.5 m from step 2 on (pass it on the left); opponent 1 inactive.
LEFT = np.vstack([np.zeros((1, 3)), np.tile([-1.0, 0.0, 3.5], (N - 1, 1)), np.zeros((N, 3))])


def _states(d: np.ndarray) -> np.ndarray:
    """``(len(d), 4)`` states at s = 10 k m with lateral offsets ``d``."""
    out = np.zeros((len(d), 4))
    out[:, 0], out[:, 1], out[:, 3] = 10.0 * np.arange(len(d)), d, 50.0
    return out


def test_the_excess_is_how_much_further_than_the_plan_the_rollout_breaks_a_row():
    rows = np.zeros((2 * N, 3))
    rows[3] = (-1.0, 0.0, 2.0)  # opponent 0, step 4: d >= 2
    rows[N + 5] = (1.0, 0.0, 1.0)  # opponent 1, step 6: d <= -1 (never met below: the plan breaks it too)
    plan = _states(np.r_[0.0, np.full(N, 2.0)])  # meets row 3 exactly, breaks row N + 5 by 3 m
    assert rollout_excess(rows, plan, plan[1:]) == pytest.approx(0.0)
    rolled = plan[1:].copy()
    rolled[3, 1] = 1.7  # row 3 broken by 0.3 where the plan met it
    assert rollout_excess(rows, plan, rolled) == pytest.approx(0.3)
    rolled[3, 1], rolled[5, 1] = 2.0, 2.1  # row N + 5: 3.1 against the plan's own 3.0
    assert rollout_excess(rows, plan, rolled) == pytest.approx(0.1)
    assert rollout_excess(np.zeros((2 * N, 3)), plan, rolled) == -np.inf  # no active row: nothing to check


def test_the_model_along_a_straight_run_is_the_papers_model_at_each_stage():
    spec = ControllerSpec()
    ev = XI0.copy()
    inputs = np.zeros((N, 2))
    rolled = rollout_ev(ev, inputs, spec)
    model = model_along(ev, rolled, inputs, spec)
    for k in range(N):  # heading 0, no input: each stage is the paper's model at that state
        point = np.r_[ev[None], rolled][k]
        paper = linearize_discretize(point, spec.dt, spec.l_f, spec.l_r)
        np.testing.assert_allclose(model.a_d[k], paper.a_d, atol=1e-12)
        np.testing.assert_allclose(model.b_d[k], paper.b_d, atol=1e-12)
        np.testing.assert_allclose(model.a_d[k] @ point + model.c_d[k], point + paper.g_d, atol=1e-9)


def test_a_plan_resolved_along_its_rollout_is_what_the_car_does(straight_qp):
    spec = ControllerSpec()
    qp = straight_qp()
    plan = qp.solve(XI0, U0, LEFT)
    assert plan.solved
    rolled = rollout_ev(XI0, plan.inputs, spec)
    # the swerve to the left: the paper's model at XI0 (u = 0) misses where the car goes
    first_error = float(np.max(np.abs(rolled[:, 1] - plan.states[1:, 1])))
    along = model_along(XI0, rolled, plan.inputs, spec)
    again = qp.solve(XI0, U0, LEFT, along=along)
    assert again.solved
    rolled_again = rollout_ev(XI0, again.inputs, spec)
    error = float(np.max(np.abs(rolled_again[:, 1] - again.states[1:, 1])))
    assert first_error > 0.05 and error < 0.2 * first_error
    assert np.all(rolled_again[1:, 1] >= 3.5 - 0.02)  # the rows hold where the car goes


def test_along_is_checked_and_is_the_straight_roads(straight_qp):
    qp = straight_qp()
    bad = StageModel(a_d=np.zeros((N - 1, 4, 4)), b_d=np.zeros((N, 4, 2)), c_d=np.zeros((N, 4)))
    with pytest.raises(ValueError, match=r"StageModel\.a_d"):
        qp.solve(XI0, U0, LEFT, along=bad)
    nan = StageModel(a_d=np.zeros((N, 4, 4)), b_d=np.full((N, 4, 2), np.nan), c_d=np.zeros((N, 4)))
    with pytest.raises(ValueError, match=r"StageModel\.b_d"):
        qp.solve(XI0, U0, LEFT, along=nan)
    with pytest.raises((TypeError, ValueError), match="relinearize_rollout"):
        QPTuning(relinearize_rollout=1)  # type: ignore[arg-type]


def test_the_slalom_that_hit_the_first_blocker_now_passes(episode_outcome):
    # train 2572234930 (benchmark seed 101), GP-SMPC, three blockers: at step 27 a plan passing the
    # first blocker on the left met its row 0.4 s ahead with nothing to spare; the car's own model put
    # it 0.23 m short, the next problem was infeasible with the heading committed, contact at step 29.
    # (0.24.0's stoppable headings alone pass it too: pinned off for the counterfactual)
    assert (
        episode_outcome("train", 2572234930, relinearize_rollout=False, stoppable_heading=False)
        == "collision"
    )
    assert episode_outcome("train", 2572234930) == "overtaken"


@pytest.mark.parametrize("family", ["paper", "circuit_train"])
def test_one_opponent_or_a_circuit_never_resolves_along_the_rollout(family):
    # one opponent (the paper's scenario, bit for bit 0.22.0's) and circuits (whose stages are already
    # linearised along the plan) keep their solves as they were
    env = get_family(family).make_env()
    agent = agents.make("mpc", env)
    obs, info = env.reset(seed=7)
    agent.reset(seed=7)  # (sets the QP up for the track)
    alongs = []
    solve = agent.qp.solve
    agent.qp.solve = lambda *args, **kwargs: alongs.append(kwargs.get("along")) or solve(*args, **kwargs)
    for _ in range(30):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        if terminated or truncated:
            break
    env.close()
    assert alongs and all(a is None for a in alongs) and agent.counters["relinearized"] == 0


def test_the_road_checks_re_solve_keeps_the_model_along_the_rollout(monkeypatch):
    # a step re-solved along its rollout whose plan then needs the road check's tightened re-solve:
    # that re-solve keeps the model along the rollout (not the paper's model at the current state)
    from agents.smpc import road_check
    from agents.smpc.qp import QPResult

    env = get_family("train").make_env()
    agent = agents.make("mpc", env)
    obs, info = env.reset(seed=3)
    agent.reset(seed=3)
    agent.act(obs, info)
    ev = np.asarray(obs[:4], dtype=float)
    inputs = np.zeros((N, 2))
    near_edge = np.vstack([ev, rollout_ev(ev, inputs, agent.spec)])
    near_edge[1:, 1] = agent.spec.d_max - 0.02  # within the road check's band of the QP's bound
    plan = QPResult(solved=True, status="solved", inputs=inputs, states=near_edge)
    beyond = near_edge[1:].copy()
    beyond[:, 1] = agent.spec.d_max + 0.3  # the car's own model leaves the road
    monkeypatch.setattr(road_check, "rollout_ev", lambda *_: beyond)
    agent._along = model_along(ev, near_edge[1:], inputs, agent.spec)
    seen = []
    solve = agent.qp.solve
    agent.qp.solve = lambda *args, **kwargs: seen.append(kwargs.get("along")) or solve(*args, **kwargs)
    agent._kept_on_road(ev, np.zeros((3 * N, 3)), plan)
    env.close()
    assert seen == [agent._along]
