"""The reward terms of ``Overtake-v0``: one per field of :class:`~gp_overtake_env.config.RewardWeights`."""

from __future__ import annotations

from gp_overtake_env.config import OvertakeConfig


def mean_x(tv_states: tuple[tuple[float, float, float, float], ...]) -> float:
    """The TVs' mean ``x``, the progress term's reference (the TV's ``x`` for one)."""
    if len(tv_states) == 1:
        return 0.0 + tv_states[0][0]  # what sum() / 1 gives, -0.0 to 0.0 included
    return sum([tv[0] for tv in tv_states]) / len(tv_states)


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
    return RewardTerms(cfg, d_max)(ev, tv_x, gap_before, a, delta, collision, off_road, overtake_share)


class RewardTerms:
    """:func:`reward_terms` of one config and ``d_max``, the constants worked out once (the env
    makes one per episode: its step asks for the terms every step)."""

    def __init__(self, cfg: OvertakeConfig, d_max: float) -> None:
        w = cfg.reward
        self.d_max = d_max
        self.v_ref = cfg.ev_v_ref
        self.v_scale = max(cfg.ev_v_ref, 1.0)
        # Each input normalised by its bound; a zero bound admits only a zero input.
        self.a_bound_up, self.a_bound_down = cfg.ev_u_max[0], -cfg.ev_u_min[0]
        self.delta_bound = max(abs(cfg.ev_u_min[1]), abs(cfg.ev_u_max[1]))
        # The weights with the sign each term carries (``-w * x`` is ``(-w) * x``, the same bits).
        self.progress, self.overtake = w.progress, w.overtake
        self.speed, self.centering, self.heading = -w.speed, -w.centering, -w.heading
        self.effort, self.collision, self.off_road = -w.effort, -w.collision, -w.off_road

    def __call__(
        self,
        ev: tuple[float, float, float, float],
        tv_x: float,
        gap_before: float,
        a: float,
        delta: float,
        collision: bool,
        off_road: bool,
        overtake_share: float,
    ) -> dict[str, float]:
        s, d, phi, v = ev
        a_bound = self.a_bound_up if a >= 0.0 else self.a_bound_down
        delta_bound = self.delta_bound
        effort = (a / a_bound) ** 2 if a_bound > 0.0 else 0.0
        effort += (delta / delta_bound) ** 2 if delta_bound > 0.0 else 0.0
        return {
            "progress": self.progress * ((s - tv_x) - gap_before),
            "speed": self.speed * ((v - self.v_ref) / self.v_scale) ** 2,
            "centering": self.centering * (d / self.d_max) ** 2,
            "heading": self.heading * phi * phi,
            "effort": self.effort * effort,
            "collision": self.collision if collision else 0.0,
            "off_road": self.off_road if off_road else 0.0,
            "overtake": self.overtake * overtake_share if overtake_share else 0.0,
        }
