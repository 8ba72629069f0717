"""The reward terms of ``Overtake-v0``: one per field of :class:`~gp_overtake_env.config.RewardWeights`."""

from __future__ import annotations

from gp_overtake_env.config import OvertakeConfig


def mean_x(tv_states: tuple[tuple[float, float, float, float], ...]) -> float:
    """The TVs' mean ``x``, the progress term's reference (the TV's ``x`` for one)."""
    return sum(tv[0] for tv in tv_states) / len(tv_states)


def reward_terms(
    cfg: OvertakeConfig,
    ev: tuple[float, float, float, float],
    tv_x: float,
    gap_before: float,
    a: float,
    delta: float,
    d_max: float,
    collision: bool,
    off_road: bool,
    overtake_share: float,
) -> dict[str, float]:
    """The terms of :class:`~gp_overtake_env.config.RewardWeights` (its field docstrings give these
    formulas) after a step to ``ev`` (the TVs' mean ``x`` at ``tv_x``) under ``[a, delta]``; the flags
    say whether the event happens for the first time in the episode, ``overtake_share`` which share
    of the opponents is passed for the first time (1 for the one opponent, 1/K per opponent of K).
    """
    w = cfg.reward
    s, d, phi, v = ev
    # Each input normalised by its bound; a zero bound admits only a zero input.
    a_bound = cfg.ev_u_max[0] if a >= 0.0 else -cfg.ev_u_min[0]
    delta_bound = max(abs(cfg.ev_u_min[1]), abs(cfg.ev_u_max[1]))
    effort = (a / a_bound) ** 2 if a_bound > 0.0 else 0.0
    effort += (delta / delta_bound) ** 2 if delta_bound > 0.0 else 0.0
    v_scale = max(cfg.ev_v_ref, 1.0)
    return {
        "progress": w.progress * ((s - tv_x) - gap_before),
        "speed": -w.speed * ((v - cfg.ev_v_ref) / v_scale) ** 2,
        "centering": -w.centering * (d / d_max) ** 2,
        "heading": -w.heading * phi * phi,
        "effort": -w.effort * effort,
        "collision": -w.collision if collision else 0.0,
        "off_road": -w.off_road if off_road else 0.0,
        "overtake": w.overtake * overtake_share if overtake_share else 0.0,
    }
