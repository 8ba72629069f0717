"""``follow_from_body``: falling in behind asks for room behind the opponent's body, not its rectangle."""

from __future__ import annotations

import pytest

import agents
from agents.episode import run_episode
from agents.smpc.constraints import FOLLOW_BODY_MARGIN, ConstraintGenerator, ConstraintTuning
from experiments.benchmark.families import get_family


def test_close_behind_the_body_the_ev_can_follow_only_by_the_body():
    rect_front = 8.0  # l_veh + e_x + front_margin at k = 0, as on the circuits' opponents
    default = ConstraintGenerator(ConstraintTuning())
    body = ConstraintGenerator(ConstraintTuning(follow_from_body=True))
    length = default.geometry.veh_length
    # 6.5 m behind the centre at the opponent's speed: 1.5 m behind its bumper, inside the rectangle
    assert not default.can_follow(6.5, rect_front, 0.0)
    assert body.can_follow(6.5, rect_front, 0.0)
    # closing at 10 m/s the braking room (half the limit) is 100 / 15 m on top of either
    assert not body.can_follow(length + FOLLOW_BODY_MARGIN + 6.0, rect_front, 10.0)
    assert body.can_follow(length + FOLLOW_BODY_MARGIN + 7.0, rect_front, 10.0)
    assert not body.can_follow(length + 0.5, rect_front, 0.0)  # within the margin of the bumper
    with pytest.raises(ValueError, match="follow_from_body"):
        ConstraintTuning(follow_from_body=1)  # type: ignore[arg-type]


@pytest.mark.slow
def test_a_door_that_closes_early_is_followed_through_not_planned_through():
    # Held-out circuit seed 25: with the GP still empty the blocker slides toward the EV's side while
    # the EV closes on it at 13-15 m/s. By default the gap choice flips the EV to the left across
    # the blocker's path and the plans of least violation drive into it (step 13). Measured from its
    # body, falling in behind stays on offer (step 8), the EV keeps the right and gets past.
    family = get_family("circuit_melbourne")
    env = family.make_env()
    seed = 855001687
    without = {"escape_closing_speed": 0.0}  # which keeps the way back there too (0.21.0)
    assert run_episode(env, agents.make("gp_smpc", env, **without), seed=seed).outcome == "collision"
    assert (
        run_episode(env, agents.make("gp_smpc", env, follow_from_body=True, **without), seed=seed).outcome
        == "overtaken"
    )
    env.close()
