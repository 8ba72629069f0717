"""Event rewards (collision, off-road, overtake) are paid once: on the step the event first happens.

With ``terminate_on_*=False`` an episode runs on while the condition holds; the ``info`` flags
keep reporting the current state, but the event's reward term is paid only on the first step
of the episode on which it holds (``reset`` starts counting afresh).
"""

from __future__ import annotations

import gymnasium as gym
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

NO_TERMINATION = {
    "terminate_on_collision": False,
    "terminate_on_off_road": False,
    "terminate_on_overtake": False,
}
EVENTS = {"collision": "collision", "off_road": "off_road", "overtake": "overtaken"}
"""Reward term -> its ``info`` flag."""


def _episode(config: dict, action, steps: int = 60) -> list[dict]:
    env = gym.make("Overtake-v0", config={**config, **NO_TERMINATION})
    env.reset(seed=0)
    infos = []
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(action)
        assert not terminated
        assert reward == sum(info["rewards"].values())
        infos.append(info)
    return infos


def _check_paid_once(infos: list[dict], term: str, weight: float) -> int:
    flag = EVENTS[term]
    held = [k for k, info in enumerate(infos) if info[flag]]
    assert len(held) >= 3, f"the scripted {flag} should hold for a while, held on steps {held}"
    first = held[0]
    paid = [k for k, info in enumerate(infos) if info["rewards"][term] != 0.0]
    assert paid == [first], f"{term} paid on steps {paid}, the event first held on step {first}"
    assert infos[first]["rewards"][term] == weight
    return first


def test_overtake_bonus_is_paid_once():
    cfg = {"tv_behavior": "passive", "tv_init": [30.0, 30.0, -3.0, 0.0], "ev_init": [0.0, 1.0, 0.0, 60.0]}
    infos = _episode(cfg, [0.0, 0.0], steps=40)
    first = _check_paid_once(infos, "overtake", 100.0)
    assert all(info["overtaken"] for info in infos[first:])  # the flag still reports the state


def test_collision_penalty_is_paid_once():
    cfg = {"tv_behavior": "passive", "tv_init": [20.0, 40.0, 0.0, 0.0], "ev_init": [0.0, 0.0, 0.0, 45.0]}
    infos = _episode(cfg, [0.0, 0.0], steps=40)
    _check_paid_once(infos, "collision", -100.0)


def test_off_road_penalty_is_paid_once():
    cfg = {"tv_behavior": "passive", "tv_init": [300.0, 60.0, -4.0, 0.0]}
    infos = _episode(cfg, [0.0, 0.05], steps=40)
    first = _check_paid_once(infos, "off_road", -100.0)
    assert all(info["off_road"] for info in infos[first : first + 3])


@pytest.mark.parametrize("weight", [0.0, 7.5])
def test_reset_pays_again_and_weights_scale(weight):
    cfg = {
        "tv_behavior": "passive",
        "tv_init": [30.0, 30.0, -3.0, 0.0],
        "ev_init": [0.0, 1.0, 0.0, 60.0],
        "reward": {"overtake": weight},
        **NO_TERMINATION,
    }
    env = gym.make("Overtake-v0", config=cfg)
    for seed in (0, 1):
        env.reset(seed=seed)
        total = 0.0
        for _ in range(40):
            total += env.step([0.0, 0.0])[4]["rewards"]["overtake"]
        assert total == weight  # once per episode, in every episode


def test_an_event_that_ends_and_recurs_is_not_paid_again():
    """Leave the road, come back, leave again: one off-road penalty."""
    cfg = {"tv_behavior": "passive", "tv_init": [500.0, 60.0, 0.0, 0.0], **NO_TERMINATION}
    env = gym.make("Overtake-v0", config=cfg)
    env.reset(seed=0)
    flags, paid = [], 0.0
    for action in [[0.0, 0.1]] * 6 + [[0.0, -0.2]] * 8 + [[0.0, 0.2]] * 10:
        info = env.step(action)[4]
        flags.append(info["off_road"])
        paid += info["rewards"]["off_road"]
    episodes_off = sum(1 for a, b in zip([False, *flags], flags, strict=False) if b and not a)
    assert episodes_off >= 2, flags  # it really left the road twice
    assert paid == -100.0
