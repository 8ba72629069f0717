"""Pressure while following (:mod:`agents.smpc.pressure`): behind a blocker that mirrors the EV and
so leaves no side open, the EV shows a wheel and closes up instead of following it for the rest of
the race."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.episode import run_episode
from agents.smpc.constraints import ConstraintGenerator, ConstraintTuning
from agents.smpc.pressure import PROBE_EDGE_MARGIN, FollowPressure, PressureTuning
from gp_overtake_env import policies

N, DT = 10, 0.2


class Mirror:
    """Not a built-in behaviour: steers onto the EV's lateral position while it is behind, PD with
    the env's TV gains, at full lateral authority, never committing to a side."""

    def reset(self, seed: int | None, config: object) -> None:
        self.uy = config.tv_u_max[1]  # type: ignore[attr-defined]

    def act(self, obs: np.ndarray) -> list[float]:
        target = obs[1] if obs[0] < obs[4] else obs[6]
        return [0.0, float(np.clip(0.63 * (target - obs[6]) - 1.15 * obs[7], -self.uy, self.uy))]


policies.register("mirror_for_pressure_test", Mirror)


def _shut_case_f(y0: float = 0.3, half_width: float = 3.0):
    """Case F behind a TV on a stretch whose room beside it is below the block margin on both sides."""
    gen = ConstraintGenerator(ConstraintTuning())
    tv = np.zeros((N + 1, 4))
    tv[:, 0], tv[:, 1], tv[:, 2] = 35.0 + 30.0 * DT * np.arange(N + 1), 30.0, y0
    ev = np.array([0.0, 0.0, 0.0, 30.0])
    road = (np.full(N, -half_width), np.full(N, half_width))
    cons = gen.generate(ev, 30.0 * DT * np.arange(1, N + 1), tv, np.zeros((N + 1, 4)), road)
    return cons, road


def test_the_probe_shows_a_wheel_only_while_both_sides_are_shut():
    cons, (lo, hi) = _shut_case_f()
    assert cons.case == "F" and max(cons.rooms) < 1.0
    pressure = FollowPressure(PressureTuning(), block_margin=1.0)
    ref = pressure.lateral_reference(cons, lo, hi)
    assert ref is not None
    # The TV sits left of the centre: more room on the right, so the wheel goes right, 2 m off its line.
    assert pressure.sign == -1.0
    np.testing.assert_allclose(ref, np.maximum(0.3 - 2.0, lo + PROBE_EDGE_MARGIN))
    # The side is kept while the case lasts (a probe that flips every step only weaves) ...
    mirrored, _ = _shut_case_f(y0=-0.3)
    assert pressure.lateral_reference(mirrored, lo, hi) is not None and pressure.sign == -1.0
    # ... and dropped once a side opens.
    wide, (lo_w, hi_w) = _shut_case_f(half_width=6.0)
    assert pressure.lateral_reference(wide, lo_w, hi_w) is None and pressure.sign == 0.0
    assert FollowPressure(PressureTuning(probe_offset=0.0), 1.0).lateral_reference(cons, lo, hi) is None
    # With probe_gap, not from further back than that.
    assert FollowPressure(PressureTuning(), 1.0).lateral_reference(cons, lo, hi, gap=50.0) is not None
    assert (
        FollowPressure(PressureTuning(probe_gap=25.0), 1.0).lateral_reference(cons, lo, hi, gap=26.0) is None
    )


def test_the_options_resolve_per_race_and_are_validated():
    straight = gym.make("Overtake-v0", scenario="blocking")
    circuit = gym.make("Overtake-v0", scenario="circuit", config={"track": "Monza"})
    assert agents.make("mpc", straight)._uses_pressure is False
    assert agents.make("mpc", circuit)._uses_pressure is True
    assert agents.make("gp_smpc", circuit, follow_pressure=False)._uses_pressure is False
    bad_options = (
        {"probe_offset": -1.0},
        {"probe_gap": -1.0},
        {"approach_decel": float("nan")},
        {"follow_pressure": "yes"},
    )
    for bad in bad_options:
        with pytest.raises(ValueError):
            agents.make("mpc", circuit, **bad)


def test_behind_a_mirroring_blocker_pressure_passes_where_following_times_out():
    # Monza, a mirroring blocker 43 m ahead: without pressure the EV falls in 38 m behind it on the
    # centre line and holds that gap for the whole episode (0.12.4: timeout).
    env = gym.make("Overtake-v0", scenario="circuit", config={"tv_behavior": "mirror_for_pressure_test"})
    pressed = run_episode(env, agents.make("gp_smpc", env), seed=2007)
    held = run_episode(env, agents.make("gp_smpc", env, follow_pressure=False), seed=2007)
    assert held.outcome == "timeout"
    assert pressed.outcome == "overtaken"
