"""Keeping the way back (option ``keep_escape``): the first acceleration is bounded so that braking
at the rate limit from it still stops behind an opponent the EV has not surely passed."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc.escape import ESCAPE_MARGIN, escape_accel_cap, stopping_room, surely_past
from agents.spec import ControllerSpec
from experiments.benchmark.families import get_family

SPEC = ControllerSpec()  # dt 0.2, a in [-15, 10], 5 m/s² per step, cars 5 x 2 m
FAR = 60.0


def test_the_stopping_room_is_exact_for_constant_braking():
    # Already at the hardest braking: a constant deceleration, room = gap - c^2 / (2 |a|).
    assert stopping_room(30.0, 15.0, -15.0, SPEC) == pytest.approx(30.0 - 15.0**2 / 30.0)
    # From full throttle the ramp to -15 takes five steps in which the closing grows and holds.
    assert stopping_room(30.0, 15.0, 10.0, SPEC) < stopping_room(30.0, 15.0, 0.0, SPEC) - 5.0
    # Not closing and braking: the gap is what it is.
    assert stopping_room(10.0, 0.0, -15.0, SPEC) == 10.0


def test_the_cap_keeps_the_way_back_and_no_more():
    ev = [0.0, 0.0, 0.0, 56.0]
    tv = ([24.0, 43.0, 0.5, 0.0], 0.0)  # right ahead, 13 m/s slower, overlapping sideways
    cap = escape_accel_cap(ev, 5.0, [tv], SPEC, FAR, 0.5)
    assert cap is not None and 0.0 < cap < 10.0
    bumper, closing = 24.0 - SPEC.veh_length, 13.0
    assert stopping_room(bumper, closing, cap, SPEC) >= ESCAPE_MARGIN
    assert stopping_room(bumper, closing, cap + 1e-3, SPEC) < ESCAPE_MARGIN
    # Two opponents: the tighter bound wins.
    nearer = ([20.0, 43.0, -0.5, 0.0], 0.0)
    both = escape_accel_cap(ev, 5.0, [tv, nearer], SPEC, FAR, 0.5)
    assert both is not None and both < cap


def test_no_bound_where_none_is_needed_or_none_helps():
    ev = [0.0, 0.0, 0.0, 56.0]
    assert (
        escape_accel_cap(ev, 5.0, [([70.0, 43.0, 0.0, 0.0], 0.0)], SPEC, FAR, 0.5) is None
    )  # beyond far_gap
    assert escape_accel_cap(ev, 5.0, [([4.0, 43.0, 0.0, 0.0], 0.0)], SPEC, FAR, 0.5) is None  # alongside
    assert escape_accel_cap(ev, 5.0, [([55.0, 43.0, 0.0, 0.0], 0.0)], SPEC, FAR, 0.5) is None  # room enough
    # Too close to stop whatever the EV does now: bounding only ends the pass.
    assert escape_accel_cap(ev, 10.0, [([12.0, 40.0, 0.0, 0.0], 0.0)], SPEC, FAR, 0.5) is None
    # Well clear sideways of an opponent that holds its line: the pass is sure.
    clear = ([24.0, 43.0, 4.5, 0.0], 0.0)
    assert surely_past(ev, clear[0], 0.0, SPEC, 0.5)
    assert escape_accel_cap(ev, 5.0, [clear], SPEC, FAR, 0.5) is None
    # The same room, but the opponent comes over at 1 m/s: not sure any more.
    assert not surely_past(ev, [24.0, 43.0, 4.5, -1.0], 0.0, SPEC, 0.5)
    assert not surely_past(ev, clear[0], -1.0, SPEC, 0.5)  # ...or accelerates toward the EV


def test_the_option_is_off_by_default_validated_and_bounds_the_applied_acceleration(capped_episode):
    family = get_family("circuit_melbourne")
    env = family.make_env()
    assert agents.make("gp_smpc", env).options.constraints.keep_escape is False
    with pytest.raises(ValueError, match="keep_escape"):
        agents.make("gp_smpc", env, keep_escape=1)
    with pytest.raises(ValueError, match="escape_lateral_accel"):
        agents.make("gp_smpc", env, keep_escape=True, escape_lateral_accel=-1.0)
    # Held-out circuit seed 25: the blocker slides into the EV's gap while the EV accelerates at
    # +9.6 m/s² 24 m behind it; by the next step no braking is left and it collides. With the
    # bound the acceleration stops at what braking can still undo, and the EV gets through.
    seed = 855001687
    # (escape_closing_speed off: it keeps the way back here too, 0.21.0)
    episode = run_episode(env, agents.make("gp_smpc", env, escape_closing_speed=0.0), seed=seed)
    assert episode.outcome == "collision"
    outcome, caps = capped_episode(env, agents.make("gp_smpc", env, keep_escape=True), seed)
    assert outcome == "overtaken"
    assert caps and all(a <= cap + 1e-6 for cap, a in caps)
    assert np.any([a >= cap - 1e-3 for cap, a in caps])  # the bound is what held it back


def test_the_way_back_while_learning_binds_only_while_the_gp_is_short_of_points():
    family = get_family("circuit_melbourne")
    env = family.make_env()
    with pytest.raises(ValueError, match="escape_while_learning"):
        agents.make("gp_smpc", env, escape_while_learning=-1)
    # Held-out circuit seed 40: with the GP still empty the EV accelerates at +10 m/s² 29 m behind a
    # blocker moving into its side; a step later every plan begins +5, 0, -5 m/s² (the rate limit)
    # and it collides at step 12. Kept the way back while the GP holds < 20 points, it gets through.
    seed = 716461264
    unbounded = agents.make("gp_smpc", env, escape_closing_speed=0.0)  # which keeps it here too (0.21.0)
    assert run_episode(env, unbounded, seed=seed).outcome == "collision"
    agent = agents.make("gp_smpc", env, escape_while_learning=20)
    bounded: list[int] = []  # the GP's size at each step whose first acceleration had a bound

    def record(step) -> None:  # type: ignore[no-untyped-def]
        if np.isfinite(agent.qp.first_accel_cap):
            bounded.append(int(step.diagnostics.gp_size))

    assert run_episode(env, agent, seed=seed, callback=record).outcome == "overtaken"
    assert bounded and max(bounded) < 20
