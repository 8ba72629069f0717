"""When the plan cannot meet every row: following, easing, least violation, the yaw widening."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc import recovery
from agents.smpc.constraints import ConstraintGeometry, ConstraintTuning, safety_rectangle, yaw_widening
from agents.smpc.escape import ESCAPE_MARGIN, has_way_back, stopping_room
from agents.smpc.fallback import BRAKING_MARGIN, behind_within_reach, braking_progress
from agents.smpc.follow_speed import APPROACH_MARGIN, follow_speed
from agents.smpc.gap_choice import OpponentGap, follow_instead
from agents.smpc.qp import OvertakeQP, QPTuning, VehicleLimits
from agents.smpc.recovery import FALLBACKS
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family


def _gap(x: float, can_follow: bool, way_back: bool = False) -> OpponentGap:
    return OpponentGap(
        x=x, vx=40.0, left_target=2.5, right_target=-2.5, rear=5.0, front=8.0, room=(-4.0, 4.0),
        held=None, locked=False, can_follow=can_follow, way_back=way_back,
    )  # fmt: skip


def test_the_car_falls_in_behind_the_nearest_opponent_it_can_still_brake_behind():
    # Opponent 2 is beside the EV already (too close to brake behind), opponent 0 the next one.
    assert follow_instead([(2, _gap(8.0, False)), (0, _gap(30.0, True)), (1, _gap(50.0, True))]) == 0
    assert follow_instead([(2, _gap(8.0, False))]) is None


def test_inside_the_rectangle_the_car_still_falls_in_behind_a_body_it_can_stop_behind():
    # No opponent passes the rectangle's test; the nearest one the EV still has the way back behind
    # (its body, braking from now at the rate limit) is followed, before one further on.
    assert follow_instead([(2, _gap(8.0, False, way_back=True)), (0, _gap(30.0, False))]) == 2
    assert follow_instead([(2, _gap(7.0, False)), (0, _gap(9.0, False, way_back=True))]) == 0
    assert follow_instead([(2, _gap(8.0, False, way_back=True)), (0, _gap(30.0, True))]) == 0


def test_a_pass_that_cannot_work_from_inside_the_rectangle_becomes_a_follow():
    # mixed_traffic 2872214356 of traffic seed 23: the third of three blockers drifts into the EV's
    # side while it closes on it at the road edge; from inside the rectangle's front extent the EV
    # may no longer follow it by can_follow, and in 0.13.0 the plans of least violation held it
    # beside the car at 60 m/s for eight steps (collision at step 27). With the way back behind the
    # body (option follow_way_back, the default) it brakes in behind it, then passes.
    env = get_family("mixed_traffic").make_env()
    episode = run_episode(env, agents.make("gp_smpc", env), seed=2872214356, keep_diagnostics=True)
    assert episode.outcome == "overtaken"
    assert "follow" in [d.fallback for d in episode.diagnostics]
    # As 0.18.0 drove it without the way back: since 0.19.0 the plan of least violation keeps clear
    # of the nearest car first (nearest_rows_weight), which passes this episode too; and OSQP alone
    # (0.22.0's infeasibility probe and exact plans of least violation, with which this counterfactual
    # passes too: its plans of least violation were OSQP's warm-start-dependent ones), and with no
    # stoppable-heading bounds (0.24.0's, with which it passes too).
    unguarded = {
        "follow_way_back": False, "nearest_rows_weight": 1.0,
        "infeasibility_probe": False, "exact_least_violation": False, "stoppable_heading": False,
    }  # fmt: skip
    off = run_episode(env, agents.make("gp_smpc", env, **unguarded), seed=2872214356)
    assert off.outcome == "collision"
    env.close()


def test_the_way_back_is_braking_from_the_last_acceleration_at_the_rate_limit():
    # circuit_train 1462592532 of traffic seed 48, step 69: 8.1 m behind the third car's centre,
    # 3.1 m/s faster, at full throttle. From +10 the rate limit leaves five steps to full braking:
    # the closing ends 0.4 m behind its body, inside the 1 m margin. From coasting it ends 1.5 m behind.
    spec = ControllerSpec()
    steady = np.full(11, 39.8)
    assert not has_way_back(8.1, 42.9, 10.0, steady, spec)
    assert has_way_back(8.1, 42.9, 0.0, steady, spec)
    assert stopping_room(8.1 - spec.veh_length, 3.1, 5.0, spec) == pytest.approx(0.38, abs=0.01)
    assert not has_way_back(spec.veh_length + 0.5, 30.0, -15.0, np.full(11, 40.0), spec)  # within the margin
    assert has_way_back(30.0, 40.0, 10.0, np.full(11, 40.0), spec)  # not closing: a way back


def test_the_way_back_counts_the_opponents_predicted_braking():
    # circuit_silverstone 1107311272 of circuit seed 59, step 36: 17.2 m behind a blocker predicted
    # to brake from 39.8 to 28.3 m/s into the corner, 15.5 m/s faster, braking at -10.4 already.
    # At its current speed the EV could stop behind it; braking with it, not: it would have been
    # followed into the corner and hit (0.14.0's first version of the test).
    spec = ControllerSpec()
    braking = np.array([39.8, 39.1, 37.8, 36.6, 35.7, 34.8, 33.7, 32.4, 31.0, 29.6, 28.3])
    assert has_way_back(17.2, 55.3, -10.4, np.full(11, 39.8), spec)
    assert not has_way_back(17.2, 55.3, -10.4, braking, spec)
    # At constant opponent speed the test is escape.stopping_room's (a closed form per step).
    rng = np.random.default_rng(0)
    for _ in range(200):
        gap, speed, tv_speed, a_prev = (
            rng.uniform(6.0, 40.0),
            rng.uniform(20.0, 70.0),
            rng.uniform(20.0, 70.0),
            rng.uniform(-15.0, 10.0),
        )
        first = max(spec.ev_u_min[0], a_prev - spec.ev_du_max[0])
        room = stopping_room(gap - spec.veh_length, speed - tv_speed, first, spec)
        assert has_way_back(gap, speed, a_prev, np.full(11, tv_speed), spec) == (room >= ESCAPE_MARGIN)
    assert ConstraintTuning().follow_way_back
    with pytest.raises(ValueError, match="follow_way_back"):
        ConstraintTuning(follow_way_back=1)  # type: ignore[arg-type]


def test_braking_progress_is_the_hardest_braking_the_rate_bound_allows():
    spec = ControllerSpec()
    ev = np.array([100.0, 0.0, 0.0, 30.0])
    s = braking_progress(ev, np.array([spec.ev_u_min[0], 0.0]), spec, 10)  # already braking fully
    t = spec.dt * np.arange(1, 11)
    b = -spec.ev_u_min[0]
    expected = np.where(t < 30.0 / b, 30.0 * t - 0.5 * b * t**2, 30.0**2 / (2 * b))
    assert np.allclose(s - 100.0, expected)
    ramp = braking_progress(ev, np.zeros(2), spec, 10)  # from coasting: the rate limit ramps it in
    assert np.all(ramp >= s) and ramp[0] > s[0]


def test_a_follow_row_asks_no_more_than_holding_the_gap_or_braking():
    s_brake = np.array([10.0, 20.0, 30.0])
    s_hold = np.array([4.0, 25.0, 0.0])  # the car ahead brakes at first, then pulls away
    rows = np.array(
        [
            [0.0, 1.0, -5.0],  # s_1 <= 5: braking cannot: eased to 10 + margin
            [0.0, 1.0, -22.0],  # s_2 <= 22: braking could, but the gap holds at 25: eased to 25
            [-1.0, 0.0, 2.0],  # d_3 >= 2: a lateral row, unchanged
        ]
    )
    eased = behind_within_reach(rows, s_brake, s_hold)
    assert eased[0, 2] == pytest.approx(-(10.0 + BRAKING_MARGIN))
    assert eased[1, 2] == pytest.approx(-25.0)
    assert np.array_equal(eased[2], rows[2])
    loose = rows.copy()
    loose[:2, 2] = -100.0  # rows braking and holding already meet: unchanged
    assert np.array_equal(behind_within_reach(loose, s_brake, s_hold), loose)
    two_blocks = behind_within_reach(np.vstack([rows, rows]), s_brake, np.r_[s_hold, s_hold])
    assert np.array_equal(two_blocks[3:], eased)


def test_the_speed_reference_follows_the_slowest_car_followed():
    n = 3
    follow = np.tile([0.0, 1.0, -40.0], (n, 1))
    lateral = np.tile([-1.0, 0.0, 2.0], (n, 1))
    speeds = [np.full(n, 30.0), np.array([25.0, 35.0, 20.0]), np.full(n, 10.0)]
    rows = np.vstack([follow, follow, lateral])
    assert np.array_equal(follow_speed(rows, speeds), [25.0, 30.0, 20.0])
    assert follow_speed(np.vstack([lateral, np.zeros((n, 3)), lateral]), speeds) is None


def test_where_a_follow_row_asks_for_the_hardest_braking_the_reference_is_that_braking():
    n = 3
    s_brake, v_brake = np.array([10.0, 19.0, 27.0]), np.array([48.0, 42.0, 36.0])
    # Steps 1 and 2 eased to the hardest braking (s_k <= s_brake + margin), step 0 a looser row.
    bounds = np.array([30.0, 19.0 + BRAKING_MARGIN, 27.0 + BRAKING_MARGIN])
    follow = np.column_stack([np.zeros(n), np.ones(n), -bounds])
    speeds = [np.full(n, 40.0)]
    cap = follow_speed(follow, speeds, (s_brake, v_brake))
    assert np.array_equal(cap, [40.0, 40.0, 36.0])  # the followed car's speed, else the braking's
    assert np.array_equal(follow_speed(follow, speeds), [40.0, 40.0, 40.0])
    lateral = np.tile([-1.0, 0.0, 2.0], (n, 1))
    assert follow_speed(lateral, speeds, (s_brake, v_brake)) is None


def test_far_from_the_follow_bound_the_reference_may_close_on_it_at_the_approach_braking():
    n = 3
    bounds = np.array([40.0, 40.0, 40.0])
    follow = np.column_stack([np.zeros(n), np.ones(n), -bounds])
    lateral = np.tile([-1.0, 0.0, 2.0], (n, 1))
    speeds = [np.full(n, 30.0), np.full(n, 20.0)]
    progress = np.array([10.0, 32.0, 37.0])  # 30 m short of the bound, 8 m, 3 m (inside the margin)
    room = np.array([30.0, 8.0, 0.0]) - np.array([1.0, 1.0, 0.0]) * APPROACH_MARGIN
    cap = follow_speed(np.vstack([follow, lateral]), speeds, approach=(progress, 7.5))
    assert np.allclose(cap, np.sqrt(30.0**2 + 2.0 * 7.5 * room))
    assert cap[2] == 30.0  # close to the bound: the followed car's speed
    # The least over the cars followed; no deceleration: the followed car's speed, as without.
    both = follow_speed(np.vstack([follow, follow]), speeds, approach=(progress, 7.5))
    assert np.allclose(both, np.sqrt(20.0**2 + 2.0 * 7.5 * room))
    assert np.array_equal(follow_speed(follow, speeds[:1], approach=(progress, 0.0)), [30.0] * 3)
    assert follow_speed(lateral, speeds[:1], approach=(progress, 7.5)) is None


@pytest.mark.slow
def test_a_car_passed_to_slot_in_behind_the_next_is_outrun_not_sat_beside(monkeypatch):
    # circuit_train, seed 3's episode 1645743489: the EV passes the last of three blockers on its
    # left to fall in behind the middle one 25 m up the road. Capped at the followed car's speed
    # (the train's common 40.8 m/s) it sat beside the one it passed, 2 m behind its nose, for 16
    # steps while that one moved left into it (collision at step 48); closing on the follow bound
    # at half its braking, it outruns it and slots in. (Since 0.17.0 dropping back behind the body
    # of the one it is beside saves it at the followed car's speed too.)
    env = get_family("circuit_train").make_env()
    episode = run_episode(env, agents.make("gp_smpc", env), seed=1645743489)
    assert episode.outcome == "overtaken"
    monkeypatch.setattr(recovery, "APPROACH_BRAKING_SHARE", 0.0)
    assert run_episode(env, agents.make("gp_smpc", env), seed=1645743489).outcome == "overtaken"
    old = agents.make("gp_smpc", env, drop_back_spread=False)
    assert run_episode(env, old, seed=1645743489).outcome == "collision"
    env.close()


@pytest.mark.slow
def test_beside_a_blocker_that_cannot_be_followed_the_recovery_drops_back_behind_it():
    # train, seed 38's episode 281884104: past the last of three blockers on its right, the EV
    # could no longer brake behind the middle one and the recovery planned to slot in behind the
    # first; capped for that slot it sat beside the middle one at 2 m/s faster for 18 steps while
    # it moved right into the EV at the road edge (0.12.6: collision at step 38). A plan that ends
    # beside a car is now the worse recovery: it drops back behind the middle one, then passes.
    env = get_family("train").make_env()
    episode = run_episode(env, agents.make("gp_smpc", env), seed=281884104, keep_diagnostics=True)
    assert episode.outcome == "overtaken"
    assert "least_violation" in [d.fallback for d in episode.diagnostics]
    assert (
        run_episode(env, agents.make("gp_smpc", env, drop_back=False), seed=281884104).outcome == "collision"
    )
    env.close()


def test_on_a_circuit_the_rows_are_hard_and_the_recovery_keeps_the_car_on_the_road():
    # A blocker braking for the hairpin closes the EV's side: the hard problem has no solution for
    # several steps, the plans of least violation run along the narrowing road edge, and their
    # road check must stay a least-violation solve (re-solved with hard rows it failed every step,
    # the kept plans left the road at step 17 in 0.8.0 with hard rows). Without the gap choice's
    # lateral trend (0.10.0), which falls in behind this blocker before any of that, and without
    # the way back (0.14.0, follow_way_back), which does too.
    env = get_family("circuit_shanghai").make_env()
    agent = agents.make("gp_smpc", env, lateral_trend=False, follow_way_back=False)
    assert (
        agent.qp.soft_collision is False
        and agents.make("gp_smpc", env, soft_collision=True).qp.soft_collision
    )
    episode = run_episode(env, agent, seed=3975520962, keep_diagnostics=True)
    recoveries = [d.fallback for d in episode.diagnostics if d.fallback != "none"]
    assert "least_violation" in recoveries
    assert episode.outcome == "overtaken"


def test_a_hard_problem_without_solution_has_a_plan_of_least_violation():
    n = 10
    qp = OvertakeQP(QPTuning(horizon=n, soft_collision=False), VehicleLimits(), opponents=2)
    xi0 = np.array([0.0, 0.0, 0.0, 60.0])
    qp.reset(xi0)
    rows = np.zeros((2 * n, 3))
    rows[:n] = (-1.0, 0.0, 2.0)  # d >= 2 (opponent 0 on the right) ...
    rows[n:] = (1.0, 0.0, 1.0)  # ... and d <= -1 (opponent 1 on the left): no plan meets both
    assert not qp.solve(xi0, np.zeros(2), rows).solved
    least = qp.solve(xi0, np.zeros(2), rows, min_violation=True)
    assert least.solved and np.all(least.slack > 0.0)
    # Each step's shared slack covers its worse row: d between -1 and 2 splits the 3 m evenly.
    assert least.slack[-1] == pytest.approx(1.5, abs=0.05)
    assert not qp.solve(xi0, np.zeros(2), rows).solved  # the mode itself is unchanged


def test_a_speed_cap_slows_the_plan_without_any_row():
    n = 10
    qp = OvertakeQP(QPTuning(horizon=n, soft_collision=False), VehicleLimits(), opponents=1)
    xi0 = np.array([0.0, 0.0, 0.0, 60.0])
    qp.reset(xi0)
    free = qp.solve(xi0, np.zeros(2), np.zeros((n, 3)))
    capped = qp.solve(xi0, np.zeros(2), np.zeros((n, 3)), speed_cap=np.full(n, 45.0))
    assert free.states[-1, 3] == pytest.approx(60.0, abs=0.1)
    assert capped.states[-1, 3] < 50.0 and np.all(np.abs(capped.states[:, 1]) < 1e-3)


def test_the_rectangle_covers_both_bodies_yaw_on_circuits_only():
    geometry = ConstraintGeometry(veh_length=5.0, veh_width=2.0, d_max=5.0, brake_decel=15.0)
    tuning = ConstraintTuning()
    mean = np.array([[40.0, 20.0, 0.0, 2.0]] * 3)  # the TV drifting sideways at 2 m/s
    var = np.zeros((3, 4))
    heading = np.array([0.0, 0.1, -0.2])
    widening = yaw_widening(heading, mean, geometry)
    assert np.allclose(widening, 2.5 * (np.abs(np.sin(heading)) + np.sin(np.arctan2(2.0, 20.0))))
    assert yaw_widening(None, mean, geometry) == 0.0
    plain = safety_rectangle(50.0, mean, var, tuning, geometry)
    wide = safety_rectangle(50.0, mean, var, tuning, geometry, heading)
    assert np.allclose(wide.half_width - plain.half_width, widening)


def test_a_blocker_closing_the_gap_ahead_is_followed_not_rammed_on_a_stale_plan():
    # train, benchmark seed 0's episode 1878954853: the second blocker moves across the EV's lane
    # while the EV closes at 18 m/s; the hard QP has no solution for 10 steps. Following the
    # shifted plan of an older step (the fallback without recovery) hit it at step 26.
    env = get_family("train").make_env()
    agent = agents.make("gp_smpc", env)
    episode = run_episode(env, agent, seed=1878954853, keep_diagnostics=True)
    counters = episode.diagnostics[-1].counters
    assert episode.outcome == "overtaken"
    assert counters["fallback_follow"] > 0
    assert counters["qp_failures"] == sum(v for k, v in counters.items() if k.startswith("fallback_"))
    assert {d.fallback for d in episode.diagnostics} <= set(FALLBACKS)
    env.close()


def test_the_solve_after_a_recovery_gets_few_iterations_on_the_straight_road_only():
    # Without the exact rescue (which would finish the capped solve: test_exact_rescue.py).
    qp = OvertakeQP(
        QPTuning(horizon=10, soft_collision=False, exact_rescue=False), VehicleLimits(), opponents=3
    )
    xi0 = np.array([0.0, 0.0, 0.0, 60.0])
    qp.reset(xi0)
    rows = np.zeros((30, 3))
    rows[:10] = (-1.0, 0.0, 1.5)  # d_k >= 1.5: needs more than a handful of iterations
    assert qp.solve(xi0, np.zeros(2), rows).solved
    capped = qp.solve(xi0 + [0.0, 0.0, 0.0, 1.0], np.zeros(2), rows, iteration_cap=2)
    assert not capped.solved and capped.iterations <= 2
    made = []
    for family in ("train", "circuit_train"):
        env = get_family(family).make_env()
        env.reset(seed=0)
        made.append(agents.make("gp_smpc", env))
    straight, circuit = made
    for agent in made:
        agent.reset(seed=0)
        assert agent._retry_cap() is None  # the previous step applied its plan
        agent._last_fallback = "follow"
    assert straight._retry_cap() == QPTuning().retry_max_iter == 600
    assert circuit._retry_cap() is None  # there a solve after a recovery needs up to 9800 iterations


def test_the_iteration_caps_are_validated_options():
    env = get_family("train").make_env()
    agent = agents.make("gp_smpc", env, retry_max_iter=10_000, several_hard_max_iter=3000)
    assert agent.options.qp.retry_max_iter == 10_000 and agent.options.qp.several_hard_max_iter == 3000
    with pytest.raises(ValueError, match="retry_max_iter"):
        agents.make("gp_smpc", env, retry_max_iter=0)


def test_hard_rows_on_the_straight_road_recover_before_the_fallback_chain():
    # multi_blocker 1907605468 (benchmark seed 0): with hard rows and one opponent, 0.11.0 went
    # straight to the paper's fallback chain when the QP had no solution (shifted plan, relaxed
    # re-solve, brake) and hit the blocker; the recovery's plan of least violation passes it.
    env = get_family("multi_blocker").make_env()
    agent = agents.make("mpc", env, soft_collision=False)
    episode = run_episode(env, agent, seed=1907605468)
    assert agent.counters["fallback_least_violation"] > 0, "the QP failed and the recovery answered"
    assert episode.outcome == "overtaken"
    paper = agents.make("mpc", env, soft_collision=False, recover=False)  # the paper's chain alone
    assert run_episode(env, paper, seed=1907605468).outcome == "collision"
    assert paper.counters["fallback_least_violation"] == 0 and paper.counters["qp_failures"] > 0
    with pytest.raises(ValueError, match="recover"):
        agents.make("mpc", env, recover="yes")


@pytest.mark.slow
def test_a_plan_whose_road_check_fails_against_several_opponents_falls_back_not_off_the_road():
    # mixed_traffic, traffic seed 20's episode 3481963884: left of a first opponent moving right, right
    # of a second at the left edge, the hard QP plans a slalom to 4.9 m and back at 47 m/s; its rollout
    # leaves the road, the tightened re-solve fails, and the kept plan drove off the road (0.12.1).
    # Since 0.12.7 the recovery drops back behind the first opponent before that slalom
    # (QPTuning.drop_back); without it the slalom, and the road check's fallback, come as before
    # (and since 0.23.0 without the re-solve along the rollout, whose plans leave the slalom out).
    env = get_family("mixed_traffic").make_env()
    agent = agents.make("gp_smpc", env, drop_back=False, relinearize_rollout=False)
    episode = run_episode(env, agent, seed=3481963884, keep_diagnostics=True)
    checks = [d.road_check for d in episode.diagnostics]
    failed = [i for i, c in enumerate(checks) if c.startswith("failed:")]
    assert failed and all(episode.diagnostics[i].fallback != "none" for i in failed)
    assert not any(c.startswith("kept:") for c in checks)
    assert episode.outcome == "overtaken"
    assert run_episode(env, agents.make("gp_smpc", env), seed=3481963884).outcome == "overtaken"
    env.close()


@pytest.mark.parametrize(("family", "seed"), [("blocking", 187625015), ("noisy", 1267459707)])
def test_a_tolerated_slack_keeps_the_chosen_sides_soft_plan_and_counts_it(family, seed):
    """``tolerated_slack`` > 0: where the hard QP has no solution but the chosen rows' soft plan needs
    at most that slack, that plan is applied (``tolerated``), counted as a QP failure and a fallback;
    by default (0) the same episode never takes it."""

    def run(**options):
        env = get_family(family).make_env()
        agent = agents.make("gp_smpc", env, **options)
        return agent, run_episode(env, agent, seed, keep_diagnostics=True)

    plain_agent, plain = run()
    assert plain_agent.counters["qp_failures"] > 0, "the hard QP fails somewhere in this episode"
    assert all(d.fallback != "tolerated" for d in plain.diagnostics)
    assert plain_agent.counters["fallback_tolerated"] == 0

    agent, episode = run(tolerated_slack=0.1)
    tolerated = [d for d in episode.diagnostics if d.fallback == "tolerated"]
    assert tolerated, "the soft plan needed little slack at some failed step"
    assert all(float(np.max(d.slack)) <= 0.1 + 1e-9 for d in tolerated)
    assert agent.counters["fallback_tolerated"] == len(tolerated)
    assert agent.counters["qp_failures"] == sum(d.fallback != "none" for d in episode.diagnostics)
    assert episode.outcome == "overtaken"


def test_a_negative_tolerated_slack_is_refused():
    env = get_family("paper").make_env()
    with pytest.raises(agents.AgentOptionError, match="tolerated_slack"):
        agents.make("gp_smpc", env, tolerated_slack=-0.1)
    assert "tolerated" in FALLBACKS
