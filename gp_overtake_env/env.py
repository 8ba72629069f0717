"""``Overtake-v0``: an ego race car must pass a leading car that actively blocks it."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from gp_overtake_env.config import ConfigError, OvertakeConfig
from gp_overtake_env.dynamics import ev_advance, tv_advance, wrap_angle
from gp_overtake_env.geometry import rectangles_overlap, swept_rectangles_overlap
from gp_overtake_env.opponents import TVBehavior, make_behavior
from gp_overtake_env.scenarios import Scenario, get_scenario

OBS_NAMES = ("s", "d", "phi", "v", "x", "vx", "y", "vy")
REWARD_TERMS = ("progress", "speed", "centering", "heading", "effort", "collision", "off_road", "overtake")


class OvertakeEnv(gym.Env):
    """Overtaking on a straight race track (Brüdigam et al. 2021, "GP-based SMPC for overtaking").

    The ego vehicle (EV, blue), a kinematic bicycle, starts behind a target vehicle (TV, red)
    that blocks it: while the EV is behind, the TV steers towards the EV's lateral position,
    but (in the paper's rules) may commit to one side only once. The EV must pass without
    collision and without leaving the 12 m wide road. Units are SI; lateral positions and
    headings are positive to the left, 0 on the centre line.

    ## Action space

    ``Box(low=ev_u_min, high=ev_u_max, shape=(2,), float64)``, the physical inputs held over
    one period ``dt = 0.2`` s:

    | idx | action                     | min   | max  |
    |-----|----------------------------|-------|------|
    | 0   | acceleration ``a`` [m/s^2] | -15   | 10   |
    | 1   | steering angle ``delta``   | -0.2  | 0.2  |

    Finite values outside the bounds are clipped (``info["action_raw"]`` and
    ``info["action_applied"]`` show both); a non-finite or wrongly shaped action raises
    ``ValueError``. With ``enforce_input_rate=True`` the change per step is clipped to
    ``ev_du_max`` as well. For RL, wrap with ``gymnasium.wrappers.RescaleAction(env, -1, 1)``.

    ## Observation space

    ``Box(shape=(8,), float64)``, the measured physical state. The TV part carries zero-mean
    Gaussian noise of std ``sensor_noise_std`` (seeded from ``np_random``; 0 by default).
    :class:`gp_overtake_env.wrappers.RelativeObservation` gives a float32, normalised view.

    | idx | obs                               | min  | max  |
    |-----|-----------------------------------|------|------|
    | 0   | EV longitudinal position ``s``    | -inf | inf  |
    | 1   | EV lateral position ``d``         | -inf | inf  |
    | 2   | EV heading ``phi`` [rad]          | -pi  | pi   |
    | 3   | EV speed ``v``                    | 0    | inf  |
    | 4   | TV longitudinal position ``x``    | -inf | inf  |
    | 5   | TV longitudinal speed ``vx``      | -inf | inf  |
    | 6   | TV lateral position ``y``         | -inf | inf  |
    | 7   | TV lateral speed ``vy``           | -inf | inf  |

    ## Dynamics

    EV: continuous kinematic bicycle (``l_f = l_r = 2``) integrated with RK4 (``substeps``
    per period) under a zero-order hold; the speed never goes below 0; ``phi`` is wrapped to
    ``[-pi, pi)``. TV: the paper's double integrator ``xi+ = A xi + B u`` with the saturated
    feedback ``u = clip(K (xi - xi_ref))`` of the chosen behaviour (``tv_behavior``, see
    :mod:`gp_overtake_env.opponents`).

    ## Rewards

    The reward is the sum of the named terms in ``info["rewards"]`` (weights in ``config.reward``):

    | term        | value                                                        |
    |-------------|--------------------------------------------------------------|
    | progress    | ``+w * Δ(s - x)``: metres of gap closed on the TV this step    |
    | speed       | ``-w * ((v - v_ref) / v_ref)^2``                              |
    | centering   | ``-w * (d / d_max)^2``                                        |
    | heading     | ``-w * phi^2``                                                |
    | effort      | ``-w * ((a / a_bound)^2 + (delta / delta_max)^2)``            |
    | collision   | ``-w`` once, on collision                                     |
    | off_road    | ``-w`` once, on leaving the road                              |
    | overtake    | ``+w`` once, when the overtake is complete                    |

    ## Starting state

    Set by the scenario preset: ``paper`` is the paper's ``[0, 0, 0, 60]`` (EV) and
    ``[80, 50, -2.5, 0]`` (TV), deterministic; the other presets draw seeded starts
    (:mod:`gp_overtake_env.scenarios`). ``ev_init``/``tv_init`` in ``config`` override them.

    ## Episode end

    Terminated on: ``collision`` (the EV's and TV's oriented 5 x 2 m rectangles overlap at the
    end of the step, or at a pose in between when the closing speed is high enough to drive
    through the TV within one step; the TV's heading is that of its velocity), ``off_road`` (``|d| > road_width/2 - veh_width/2``),
    ``overtaken`` (the EV is fully ahead: ``s - x >= veh_length``). Each can be disabled with
    ``terminate_on_*``. Truncated by the registered step limit (150 steps = 30 s).

    ## Info

    ``ev_state``, ``tv_state`` (true 4-vectors), ``collision``, ``off_road``, ``overtaken``,
    ``rewards`` (dict of the terms), ``action_raw``, ``action_applied``, ``tv_action``, ``step``.

    ## Arguments

    ``gym.make("Overtake-v0", scenario="paper", config=None, render_mode=None)``

    * ``scenario``: a preset name (:data:`gp_overtake_env.scenarios.SCENARIOS`).
    * ``config``: mapping of :class:`gp_overtake_env.config.OvertakeConfig` fields; an unknown
      key or an invalid value raises ``ValueError`` naming it.
    * ``render_mode``: ``"rgb_array"`` or ``"human"`` (highway-env's road and vehicle drawing).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scenario: str = "paper",
        config: Mapping[str, Any] | OvertakeConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.scenario: Scenario = get_scenario(scenario)
        if isinstance(config, OvertakeConfig):
            # The fields that differ from the defaults count as set by the user.
            defaults = OvertakeConfig().to_dict()
            user = {k: v for k, v in config.to_dict().items() if v != defaults[k]}
        elif config is None or isinstance(config, Mapping):
            user = dict(config or {})
        else:
            raise ConfigError(
                f"config must be a mapping of OvertakeConfig fields, got {type(config).__name__}"
            )
        # Validates the user's keys and values now, at construction.
        self.base_config = OvertakeConfig.from_dict({**self.scenario.overrides, **user})
        self._user_keys = frozenset(user)
        self.config = self.base_config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.config.dt))}

        cfg = self.config
        self.action_space = spaces.Box(
            low=np.array(cfg.ev_u_min), high=np.array(cfg.ev_u_max), dtype=np.float64
        )
        inf = np.inf
        self.observation_space = spaces.Box(
            low=np.array([-inf, -inf, -np.pi, 0.0, -inf, -inf, -inf, -inf]),
            high=np.array([inf, inf, np.pi, inf, inf, inf, inf, inf]),
            dtype=np.float64,
        )
        self._ev: tuple[float, float, float, float] | None = None
        self._tv: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._behavior: TVBehavior | None = None
        self._last_action = (0.0, 0.0)
        self._u_lo, self._u_hi, self._d_max = cfg.ev_u_min, cfg.ev_u_max, cfg.d_max
        self._noise_std: float | tuple[float, ...] | None = None
        self._step = 0
        self._history: deque[tuple[tuple[float, ...], tuple[float, ...]]] = deque(maxlen=30)
        self._overlay: Any = None
        self._renderer: Any = None

    # ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        cfg = self.base_config
        if self.scenario.randomizer is not None:
            drawn = self.scenario.randomizer(self.np_random)
            drawn = {k: v for k, v in drawn.items() if k not in self._user_keys}
            cfg = cfg.replace(**drawn)
        self.config = cfg
        # Per-episode constants of step(), read once here instead of from the config each step.
        self._u_lo, self._u_hi, self._d_max = cfg.ev_u_min, cfg.ev_u_max, cfg.d_max
        self._noise_std = cfg.sensor_noise_std if np.any(np.asarray(cfg.sensor_noise_std) > 0.0) else None
        self._ev = tuple(cfg.ev_init)
        self._tv = tuple(cfg.tv_init)
        self._behavior = make_behavior(cfg)
        self._behavior.reset(self._tv, self._ev)
        self._last_action = (0.0, 0.0)
        self._step = 0
        self._history.clear()
        self._history.append((self._ev, self._tv))
        self._overlay = None
        obs = self._observe()
        rewards = dict.fromkeys(REWARD_TERMS, 0.0)
        info = self._info(False, False, False, rewards, np.zeros(2), (0.0, 0.0), (0.0, 0.0))
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self._ev is None:
            raise ResetNeeded("Cannot call env.step() before calling env.reset()")
        cfg = self.config
        action_raw = self._validate_action(action)
        (a_lo, delta_lo), (a_hi, delta_hi) = self._u_lo, self._u_hi
        a = min(max(float(action_raw[0]), a_lo), a_hi)
        delta = min(max(float(action_raw[1]), delta_lo), delta_hi)
        if cfg.enforce_input_rate:
            (a_prev, delta_prev), (da, ddelta) = self._last_action, cfg.ev_du_max
            a = min(max(a, a_prev - da), a_prev + da)
            delta = min(max(delta, delta_prev - ddelta), delta_prev + ddelta)
        ev_before, tv_before = self._ev, self._tv

        # The TV reacts to the current states; then both move over one period.
        ux, uy = self._behavior.control(ev_before, tv_before)
        s, d, phi, v = ev_advance(*ev_before, a, delta, cfg.dt, cfg.substeps, cfg.l_f, cfg.l_r)
        self._ev = (s, d, wrap_angle(phi), v)
        self._tv = tv_advance(*tv_before, ux, uy, cfg.dt)
        self._last_action = (a, delta)
        self._step += 1
        self._history.append((self._ev, self._tv))

        # Collision: the oriented rectangles overlap at the end of the step, or the EV drove
        # through the TV within it (possible once the relative motion per step exceeds the
        # cars' combined extent, e.g. 2 * veh_length = 10 m, a closing speed of 50 m/s, in line).
        ev_pose, tv_pose = (s, d, phi), self._tv_pose(self._tv)
        collision = rectangles_overlap(ev_pose, tv_pose, cfg.veh_length, cfg.veh_width) or (
            swept_rectangles_overlap(
                ev_before[:3], ev_pose, self._tv_pose(tv_before), tv_pose, cfg.veh_length, cfg.veh_width
            )
        )
        off_road = abs(d) > self._d_max
        overtaken = s - self._tv[0] >= cfg.veh_length
        rewards = self._reward_terms(ev_before[0] - tv_before[0], a, delta, collision, off_road, overtaken)
        terminated = (
            (collision and cfg.terminate_on_collision)
            or (off_road and cfg.terminate_on_off_road)
            or (overtaken and cfg.terminate_on_overtake)
        )
        obs = self._observe()
        info = self._info(collision, off_road, overtaken, rewards, action_raw, (a, delta), (ux, uy))
        if self.render_mode == "human":
            self.render()
        return obs, sum(rewards.values()), terminated, False, info

    # ------------------------------------------------------------------------------------
    def _validate_action(self, action: Any) -> np.ndarray:
        try:
            arr = np.array(action, dtype=np.float64)  # a copy: info["action_raw"] is ours
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be numeric [a, delta], got {action!r}") from exc
        if arr.shape != (2,):
            raise ValueError(f"action must have shape (2,) = [a, delta], got shape {arr.shape}")
        if not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
            raise ValueError(f"action must be finite, got {arr.tolist()}")
        return arr

    @staticmethod
    def _tv_pose(tv: tuple[float, float, float, float]) -> tuple[float, float, float]:
        """The TV's rectangle pose ``(x, y, heading)``: its heading is that of its velocity."""
        x, vx, y, vy = tv
        return (x, y, math.atan2(vy, vx) if abs(vx) > 1e-3 else 0.0)

    def _observe(self) -> np.ndarray:
        obs = np.array(self._ev + self._tv)
        if self._noise_std is not None:
            obs[4:] += self.np_random.normal(0.0, self._noise_std, size=4)
        return obs

    def _reward_terms(
        self, gap_before: float, a: float, delta: float, collision: bool, off_road: bool, overtaken: bool
    ) -> dict[str, float]:
        cfg, w = self.config, self.config.reward
        s, d, phi, v = self._ev
        # Each input normalised by its bound; a zero bound admits only a zero input.
        a_bound = cfg.ev_u_max[0] if a >= 0.0 else -cfg.ev_u_min[0]
        delta_bound = max(abs(cfg.ev_u_min[1]), abs(cfg.ev_u_max[1]))
        effort = (a / a_bound) ** 2 if a_bound > 0.0 else 0.0
        effort += (delta / delta_bound) ** 2 if delta_bound > 0.0 else 0.0
        v_scale = max(cfg.ev_v_ref, 1.0)
        return {
            "progress": w.progress * ((s - self._tv[0]) - gap_before),
            "speed": -w.speed * ((v - cfg.ev_v_ref) / v_scale) ** 2,
            "centering": -w.centering * (d / self._d_max) ** 2,
            "heading": -w.heading * phi * phi,
            "effort": -w.effort * effort,
            "collision": -w.collision if collision else 0.0,
            "off_road": -w.off_road if off_road else 0.0,
            "overtake": w.overtake if overtaken else 0.0,
        }

    def _info(
        self, collision, off_road, overtaken, rewards, action_raw, applied, tv_action
    ) -> dict[str, Any]:
        return {
            "ev_state": np.array(self._ev),
            "tv_state": np.array(self._tv),
            "collision": collision,
            "off_road": off_road,
            "overtaken": overtaken,
            "rewards": rewards,
            "action_raw": action_raw,
            "action_applied": np.array(applied),
            "tv_action": np.array(tv_action),
            "step": self._step,
        }

    # --- rendering -----------------------------------------------------------------------
    def set_overlay(self, overlay: Any) -> None:
        """Drawings an agent hands the renderer for the next frames (see :class:`~gp_overtake_env.rendering.Overlay`).

        ``None`` clears it; ``reset`` clears it too.
        """
        self._overlay = overlay

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        if self._ev is None:
            raise ResetNeeded("Cannot call env.render() before calling env.reset()")
        if self._renderer is None:
            from gp_overtake_env.rendering import Renderer  # lazy: no pygame unless rendering

            self._renderer = Renderer(self.render_mode)
        return self._renderer.render(
            config=self.config,
            ev_state=self._ev,
            tv_state=self._tv,
            history=list(self._history),
            overlay=self._overlay,
            step=self._step,
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # pygame surfaces do not pickle; a new one is made lazily
        return state
