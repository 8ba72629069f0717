"""Target-vehicle (TV) behaviours: each chooses the TV's reference, the paper's feedback tracks it.

Every behaviour produces ``xi_ref = [x, vx_ref, y_ref, 0]`` each step; the TV input is then
``u = clip(K (xi - xi_ref), u_min, u_max)`` (SPEC §3). ``x_ref`` is the TV's own ``x``, so
the longitudinal position is never tracked. All behaviours keep ``y_ref`` inside
``±tv_y_limit`` (the road limit minus ``tv_road_margin``), so the TV stays on the road.

=================  ==========================================================================
``tv_behavior``    what the TV does
=================  ==========================================================================
``paper_blocker``  The paper (``results.tex``): while the EV is behind (``s < x``) it sets
                   ``y_ref`` to the EV's ``d``. The first time its reference leaves its line
                   (by ``tv_commit_threshold``) it commits to that side; from then on ``y_ref``
                   only moves further that way and never lies behind the TV's own ``y`` (a
                   ratchet: it never swings back). Once passed it drives straight.
``multi_blocker``  Like the paper blocker, but reacts to the EV's ``d`` of ``tv_reaction_delay``
                   steps ago and may change its side up to ``tv_max_switches`` times.
``late_blocker``   Holds its line until the gap ``x - s`` drops below ``tv_block_gap``, then
                   blocks like the paper blocker.
``weaver``         Ignores the EV: ``y_ref`` is a sinusoid (amplitude ``tv_weave_amplitude``,
                   period ``tv_weave_period``, phase ``tv_weave_phase``) about its start line.
``passive``        Holds its initial line and speed.
=================  ==========================================================================
"""

from __future__ import annotations

import math
from collections import deque

from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.dynamics import tv_feedback


def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


class TVBehavior:
    """Base class: subclasses implement :meth:`lateral_reference`."""

    def __init__(self, config: OvertakeConfig) -> None:
        self.config = config
        self.vx_ref = config.tv_reference_speed
        self.y_limit = config.tv_y_limit
        self.y_ref = 0.0
        self.step_count = 0
        self.passed = False

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        """Start of an episode (states as ``[x, vx, y, vy]`` and ``[s, d, phi, v]``)."""
        self.y_ref = _clip(tv_state[2], self.y_limit)
        self.step_count = 0
        self.passed = False

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        raise NotImplementedError

    def control(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> tuple[float, float]:
        """The TV input ``[ux, uy]`` for this step (also advances the behaviour's memory)."""
        self.y_ref = self.lateral_reference(ev_state, tv_state)
        self.step_count += 1
        cfg = self.config
        ref = (tv_state[0], self.vx_ref, self.y_ref, 0.0)
        return tv_feedback(tv_state, ref, cfg.tv_gain, cfg.tv_u_min, cfg.tv_u_max)


class PaperBlocker(TVBehavior):
    """Blocks by following the EV's ``d`` while behind; commits to one side once (see module doc)."""

    def __init__(self, config: OvertakeConfig) -> None:
        super().__init__(config)
        self.direction = 0  # 0: not yet committed, +1: left, -1: right
        self.switches = 0
        self.max_switches = 0

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.direction = 0
        self.switches = 0

    def observed_ev_d(self, ev_state: tuple[float, ...]) -> float:
        return ev_state[1]

    def blocking_active(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> bool:
        return True

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        ev_d = self.observed_ev_d(ev_state)
        y = tv_state[2]
        if self.passed or ev_state[0] >= tv_state[0]:
            self.passed = True
            return _clip(y, self.config.d_max)  # drive straight: only damp the lateral speed
        if not self.blocking_active(ev_state, tv_state):
            return self.y_ref
        wanted = _clip(ev_d, self.y_limit)
        threshold = self.config.tv_commit_threshold
        if self.direction == 0:
            if abs(wanted - y) <= threshold:
                return self.y_ref
            self.direction = 1 if wanted > y else -1
        elif (wanted - self.y_ref) * self.direction < -threshold and self.switches < self.max_switches:
            self.direction = -self.direction
            self.switches += 1
            return wanted
        # The ratchet: never back towards the other side, neither of the last reference nor
        # of the TV's own position (the saturated feedback overshoots; following it back
        # would be a swing back). Past the reference limit it may only hold its own y.
        ref = max(self.y_ref, wanted, y) if self.direction > 0 else min(self.y_ref, wanted, y)
        return _clip(ref, max(self.y_limit, min(abs(y), self.config.d_max)))


class MultiBlocker(PaperBlocker):
    """A blocker that reacts with a delay and may change side ``tv_max_switches`` times."""

    def __init__(self, config: OvertakeConfig) -> None:
        super().__init__(config)
        self.max_switches = config.tv_max_switches
        self.ev_d_history: deque[float] = deque(maxlen=config.tv_reaction_delay + 1)

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.ev_d_history.clear()

    def observed_ev_d(self, ev_state: tuple[float, ...]) -> float:
        self.ev_d_history.append(ev_state[1])
        return self.ev_d_history[0]  # the oldest kept: tv_reaction_delay steps ago


class LateBlocker(PaperBlocker):
    """Holds its line until the gap is below ``tv_block_gap``, then blocks like the paper's."""

    def __init__(self, config: OvertakeConfig) -> None:
        super().__init__(config)
        self.active = False

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        self.active = False

    def blocking_active(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> bool:
        self.active = self.active or (tv_state[0] - ev_state[0] < self.config.tv_block_gap)
        return self.active


class Weaver(TVBehavior):
    """Sinusoidal lateral reference about its start line; ignores the EV."""

    def reset(self, tv_state: tuple[float, ...], ev_state: tuple[float, ...]) -> None:
        super().reset(tv_state, ev_state)
        amplitude = min(self.config.tv_weave_amplitude, self.y_limit)
        self.amplitude = amplitude
        self.centre = _clip(tv_state[2], self.y_limit - amplitude)

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        cfg = self.config
        t = self.step_count * cfg.dt
        phase = 2.0 * math.pi * t / cfg.tv_weave_period + cfg.tv_weave_phase
        return _clip(self.centre + self.amplitude * math.sin(phase), self.y_limit)


class Passive(TVBehavior):
    """Holds its initial line and speed."""

    def lateral_reference(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> float:
        return self.y_ref


BEHAVIORS: dict[str, type[TVBehavior]] = {
    "paper_blocker": PaperBlocker,
    "multi_blocker": MultiBlocker,
    "late_blocker": LateBlocker,
    "weaver": Weaver,
    "passive": Passive,
}


def make_behavior(config: OvertakeConfig) -> TVBehavior:
    """The behaviour named by ``config.tv_behavior``."""
    return BEHAVIORS[config.tv_behavior](config)
