"""``Overtake-v0``: an ego race car must pass a leading car that actively blocks it."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import fields
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from gp_overtake_env.circuit import CircuitRoad, circuit_road
from gp_overtake_env.config import ConfigError, OvertakeConfig, RewardWeights
from gp_overtake_env.dynamics import ev_advance, tv_advance, wrap_angle
from gp_overtake_env.frenet import steering_limit_for_grip
from gp_overtake_env.overlay import Overlay
from gp_overtake_env.rewards import RewardTerms, mean_x
from gp_overtake_env.scalars import clip, larger, smaller
from gp_overtake_env.scenarios import Scenario, check_not_drawn, get_scenario
from gp_overtake_env.step_io import check_drawn_start, checked_action, ev_hits_tv, step_info
from gp_overtake_env.traffic import Traffic

if TYPE_CHECKING:
    from gp_overtake_env.rendering import Renderer

OBS_NAMES = ("s", "d", "phi", "v", "x", "vx", "y", "vy")
REWARD_TERMS = tuple(f.name for f in fields(RewardWeights))
"""Names of the reward terms in ``info["rewards"]``: the fields of :class:`RewardWeights`."""

State = tuple[float, float, float, float]
"""A true vehicle state: ``(s, d, phi, v)`` for the EV, ``(x, vx, y, vy)`` for the TV."""


_DEFAULTS = OvertakeConfig()
_FULL_LOCK = 1.5
"""[rad] The grip limit's steering cap (``tan`` is finite below pi/2)."""


def _state(values: tuple[float, ...]) -> State:
    return (values[0], values[1], values[2], values[3])


def render_fps(dt: float) -> int | float:
    """Frames per second of real time, ``1 / dt``: an ``int`` when whole (5 at ``dt = 0.2``).

    At least 1, since ``dt <= 1`` (:data:`~gp_overtake_env.config.MAX_DT`).
    """
    fps = 1.0 / dt
    return int(fps) if fps.is_integer() else fps


class OvertakeEnv(gym.Env[np.ndarray, np.ndarray]):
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

    Several opponents (``config={"opponents": [...]}``, up to 4): each TV's ``[x, vx, y, vy]`` in
    turn, shape ``4 + 4K``. ``obs_curvature_preview`` appends ``κ`` ahead of the EV.

    ## Dynamics

    EV: continuous kinematic bicycle (``l_f = l_r = 2``) integrated with RK4 (``substeps``
    per period) under a zero-order hold; the speed never goes below 0; ``phi`` is wrapped to
    ``[-pi, pi)``. TV: the paper's double integrator ``xi+ = A xi + B u`` with the saturated
    feedback ``u = clip(K (xi - xi_ref))`` of the chosen behaviour (``tv_behavior``, see
    :mod:`gp_overtake_env.opponents`), or any policy (:mod:`gp_overtake_env.policies`). Several
    opponents keep their order and never touch (:mod:`gp_overtake_env.traffic`).

    ## Rewards

    The reward is the sum of the named terms in ``info["rewards"]``, one per field of
    :class:`~gp_overtake_env.config.RewardWeights` (``config.reward``), whose field docstrings give
    each term's formula; ``python -m gp_overtake_env.docs reward`` prints them as a table. The
    event terms (``collision``, ``off_road``, ``overtake``) are paid once per episode, on the
    step the event first happens; with ``terminate_on_*=False`` the episode runs on and the
    ``info`` flags keep reporting the current state, but the term is not paid again.

    ## Starting state

    Set by the scenario preset: ``paper`` is the paper's ``[0, 0, 0, 60]`` (EV) and
    ``[80, 50, -2.5, 0]`` (TV), deterministic; the other presets draw seeded starts
    (:mod:`gp_overtake_env.scenarios`). ``ev_init``/``tv_init`` in ``config`` override them.
    A contradictory start raises :class:`~gp_overtake_env.errors.ConfigError` naming it
    (:meth:`OvertakeConfig.check_start <gp_overtake_env.config.OvertakeConfig.check_start>`): the
    TV overlapping the EV, behind it (``x < s``), or either car off the road (``|d|`` or ``|y| >
    d_max``); at ``gym.make`` for a fixed start, at ``reset`` for a drawn one.

    ## Episode end

    Terminated on: ``collision`` (the EV's and TV's oriented 5 x 2 m rectangles overlap at the
    end of the step, or at a pose in between when the closing speed is high enough to drive
    through the TV within one step; the TV's heading is that of its velocity), ``off_road`` (``|d| > road_width/2 - veh_width/2``),
    ``overtaken`` (the EV is fully ahead of every TV: ``s - x >= veh_length``; ``collision`` is
    with any). Each can be disabled with
    ``terminate_on_*``. Truncated by the registered step limit (150 steps = 30 s).

    ## Info

    ``ev_state``, ``tv_state`` (true 4-vectors; the first TV's), ``tv_states`` ``(K, 4)``,
    ``collision``, ``collided_with`` (TV indices), ``off_road``, ``overtaken``, ``overtaken_count``,
    ``rewards`` (dict of the terms), ``action_raw``, ``action_applied``, ``tv_action``, ``tv_actions``
    ``(K, 2)``, ``step``; ``lap_time`` on a circuit once a lap completes.

    ## Arguments

    ``gym.make("Overtake-v0", scenario="paper", config=None, render_mode=None)``

    * ``scenario``: a preset name (:data:`gp_overtake_env.scenarios.SCENARIOS`); an unknown name
      raises :class:`~gp_overtake_env.errors.UnknownScenarioError` (a ``ValueError``).
    * ``config``: a mapping of :class:`gp_overtake_env.config.OvertakeConfig` fields overrides
      exactly the keys it names (even one set to its default); the preset fixes or draws the
      rest. An unknown key or an invalid value raises ``ValueError`` naming it. An
      ``OvertakeConfig`` object is a whole config, the same in every episode: the preset's
      randomiser is off for it, and only the preset's fixed fields (its opponent, ``noisy``'s
      noise) apply, where the object keeps their default.
    * ``dt`` (in ``config``) is at most 1 s; ``metadata["render_fps"]`` is ``1 / dt`` (so at
      least 1), an ``int`` when whole.
    * ``render_mode``: ``"rgb_array"`` or ``"human"`` (highway-env's road and vehicle drawing:
      the ``render`` extra, pygame and highway-env, imported at the first ``render()``). Without
      a render mode the env needs neither.

    ``reset(seed=None, options=None)``: ``options`` must be ``None`` or empty (``{}``); any key
    raises :class:`~gp_overtake_env.errors.ConfigError` (a ``ValueError``) naming it. The config
    is set at ``gym.make``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scenario: str = "paper",
        config: Mapping[str, Any] | OvertakeConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.scenario: Scenario = get_scenario(scenario)
        overrides = self.scenario.overrides
        if isinstance(config, OvertakeConfig):
            # A whole config: nothing is drawn. Only the preset's fixed fields apply, where the
            # object keeps their default (an object cannot tell a default from an unset field).
            fixed = {k: v for k, v in overrides.items() if getattr(config, k) == getattr(_DEFAULTS, k)}
            self.base_config = config.replace(**fixed) if fixed else config
            self._user_keys = frozenset(f.name for f in fields(OvertakeConfig))
        elif config is None or isinstance(config, Mapping):
            user = dict(config or {})
            # Validates the user's keys and values now, at construction.
            self.base_config = OvertakeConfig.from_dict({**overrides, **user})
            self._user_keys = frozenset(user)
        else:
            raise ConfigError(
                f"config must be a mapping of OvertakeConfig fields, got {type(config).__name__}"
            )
        # The preset's randomiser; off for an OvertakeConfig object.
        self._randomizer = None if isinstance(config, OvertakeConfig) else self.scenario.randomizer
        check_not_drawn(self._randomizer, self.base_config, self._user_keys, self.scenario.name)
        fixed_start = self._randomizer is None or {"ev_init", "tv_init"} <= self._user_keys
        if fixed_start and not self.base_config.on_circuit:
            self.base_config.check_start()  # a fixed start: checked once, here; drawn ones at reset
        self.config = self.base_config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": render_fps(self.config.dt)}

        cfg = self.config
        self.action_space = spaces.Box(
            low=np.array(cfg.ev_u_min), high=np.array(cfg.ev_u_max), dtype=np.float64
        )
        drawn_field = self._randomizer is not None and cfg.opponents is None  # the preset's count
        count = self.scenario.opponents if drawn_field else cfg.opponent_count
        self.opponent_count: int = count
        """How many opponents every episode races (the observation holds ``4 + 4 K`` numbers)."""
        inf, preview = np.inf, cfg.obs_curvature_preview
        self.observation_space = spaces.Box(
            low=np.array([-inf, -inf, -np.pi, 0.0] + [-inf] * (4 * count + preview)),
            high=np.array([inf, inf, np.pi, inf] + [inf] * (4 * count + preview)),
            dtype=np.float64,
        )
        self.road: CircuitRoad | None = None
        """The circuit's look-ups (:mod:`gp_overtake_env.circuit`); ``None`` on the straight road."""
        self._lap_start = 0.0
        self._lap_time: float | None = None
        self._ev: State | None = None
        self._tvs: tuple[State, ...] = ((0.0, 0.0, 0.0, 0.0),) * count
        self.traffic = Traffic()
        """The opponents: their policies and the rules on their inputs (:mod:`gp_overtake_env.traffic`)."""
        self._opponent_seeds: np.random.Generator | None = None
        self._last_action = (0.0, 0.0)
        self._seen = (False, False)  # collision, off_road happened this episode (the overtake: _passed)
        self._passed = [False] * count  # each opponent passed this episode (its share of the reward paid)
        self._u_lo, self._u_hi, self._d_max = cfg.ev_u_min, cfg.ev_u_max, cfg.d_max
        self._rewards = RewardTerms(cfg, self._d_max)
        self._noise_std: float | tuple[float, ...] | None = None
        self._step = 0
        self._history: deque[tuple[State, tuple[State, ...]]] = deque(maxlen=30)
        self._overlay: Overlay | None = None
        self._renderer: Renderer | None = None

    # ------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be None or an empty mapping, got {options!r}")
        if options:
            raise ConfigError(
                f"unknown reset option(s) {', '.join(sorted(map(repr, options)))}: Overtake-v0's reset "
                "accepts options=None or {} only (set the config at gym.make)"
            )
        cfg = self.base_config
        if self._randomizer is not None:
            drawn = self._randomizer(self.np_random, cfg)
            cfg = cfg.replace(**{k: v for k, v in drawn.items() if k not in self._user_keys})
        road = self.road = circuit_road(cfg)
        if road is not None and cfg.track_start is None:
            # Drawn after the preset's draws, so the straight presets' streams are unchanged.
            cfg = cfg.replace(track_start=float(self.np_random.uniform(0.0, road.length)))
        if self._randomizer is not None or road is not None:
            check_drawn_start(cfg, road, self.scenario.name, self._user_keys)
        self.config = cfg
        # Per-episode constants of step(), read once here instead of from the config each step.
        self._u_lo, self._u_hi, self._d_max = cfg.ev_u_min, cfg.ev_u_max, cfg.d_max
        self._rewards = RewardTerms(cfg, self._d_max)
        self._noise_std = cfg.sensor_noise_std if np.any(np.asarray(cfg.sensor_noise_std) > 0.0) else None
        count = cfg.opponent_count
        if count != self.opponent_count:  # the spaces are sized at gym.make
            raise ConfigError(f"the episode races {count} opponents, the env is for {self.opponent_count}")
        if self._noise_std is not None and count > 1 and np.ndim(self._noise_std) == 1:
            self._noise_std = tuple(np.tile(self._noise_std, count))
        ev = _state(cfg.ev_init)
        tvs = tuple(_state(opponent.tv_init) for opponent in cfg.opponent_configs)
        if road is not None:
            start = cfg.track_start or 0.0  # the EV's s and the TVs' x count from the start
            ev = (ev[0] + start, *ev[1:])
            tvs = tuple((tv[0] + start, *tv[1:]) for tv in tvs)
        self._ev, self._tvs = ev, tvs
        self._lap_start, self._lap_time = ev[0], None
        if seed is not None or self._opponent_seeds is None:
            # The opponents' own seeds: a stream apart from np_random, whose draws stay the env's.
            self._opponent_seeds = np.random.default_rng(None if seed is None else [seed, 1])
        seeds = [int(v) for v in self._opponent_seeds.integers(0, 2**31 - 1, size=count)]
        self.traffic.reset(cfg, road, tvs, seeds)
        self._last_action = (0.0, 0.0)
        self._seen = (False, False)
        self._passed = [False] * count
        self._step = 0
        self._history.clear()
        self._history.append((ev, tvs))
        self._overlay = None
        obs = self._observe()
        rewards = dict.fromkeys(REWARD_TERMS, 0.0)
        no_input = [(0.0, 0.0)] * count
        info = self._info((), [False] * count, False, rewards, np.zeros(2), (0.0, 0.0), no_input)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return self.joint_step(action)

    def joint_step(
        self, action: np.ndarray, tv_actions: Any = None
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """:meth:`step`, with ``tv_actions`` (one ``[ux, uy]`` per opponent) replacing the opponents'
        policies when given (the multi-agent API, :mod:`gp_overtake_env.multiagent`); the rules of
        :mod:`gp_overtake_env.traffic` apply to them as to any policy's."""
        ev_before, tvs_before = self._ev, self._tvs
        if ev_before is None:
            raise ResetNeeded("Cannot call env.step() before calling env.reset()")
        cfg = self.config
        action_raw, a_raw, delta_raw = checked_action(action)
        if tv_actions is not None and len(tv_actions) != len(tvs_before):
            raise ValueError(
                f"tv_actions must hold one [ux, uy] per opponent ({len(tvs_before)}), got {len(tv_actions)}"
            )
        (a_lo, delta_lo), (a_hi, delta_hi) = self._u_lo, self._u_hi
        a = clip(a_raw, a_lo, a_hi)
        delta = clip(delta_raw, delta_lo, delta_hi)
        if cfg.enforce_input_rate:
            (a_prev, delta_prev), (da, ddelta) = self._last_action, cfg.ev_du_max
            a = clip(a, a_prev - da, a_prev + da)
            delta = clip(delta, delta_prev - ddelta, delta_prev + ddelta)

        if cfg.ev_a_lat_max is not None:  # grip: the car understeers, it does not turn tighter
            lock = smaller(larger(-delta_lo, delta_hi), _FULL_LOCK)
            grip = steering_limit_for_grip(ev_before[3], cfg.ev_a_lat_max, cfg.l_f, cfg.l_r, lock)
            delta = clip(delta, -grip, grip)

        # The TVs react to the current states; then every car moves over one period.
        road, dt = self.road, cfg.dt
        tv_inputs = self.traffic.inputs(ev_before, tvs_before, tv_actions)
        advance = ev_advance if road is None else road.ev_advance  # the straight road, or Frenet with κ(s)
        s, d, phi, v = advance(*ev_before, a, delta, dt, cfg.substeps, cfg.l_f, cfg.l_r)
        ev = self._ev = (s, d, wrap_angle(phi), v)
        # (List comprehensions, not generators, in this hot path: the same values, half the overhead.)
        moved = [tv_advance(*tv, ux, uy, dt) for tv, (ux, uy) in zip(tvs_before, tv_inputs, strict=True)]
        tvs = self._tvs = tuple(moved)
        self._last_action = (a, delta)
        self._step += 1
        self._history.append((ev, tvs))

        ev_pose = (s, d, phi)  # phi as integrated (unwrapped), as the collision check always took it
        pairs = zip(tvs_before, tvs, strict=True)
        hits = [ev_hits_tv(cfg, road, ev_before, ev, ev_pose, was, now) for was, now in pairs]
        collided_with = tuple([i for i, hit in enumerate(hits) if hit])
        if road is None:
            off_road = abs(d) > self._d_max
        else:
            d_lo, d_hi = road.ev_limits(s)
            off_road = d < d_lo or d > d_hi
            if self._lap_time is None and s - self._lap_start >= road.length:
                # The step's crossing time, by linear interpolation of s over the step.
                before = ev_before[0] - self._lap_start
                self._lap_time = cfg.dt * (self._step - 1 + (road.length - before) / (s - ev_before[0]))
        passed = [s - tv[0] >= cfg.veh_length for tv in tvs]
        collision, overtaken = bool(collided_with), all(passed)
        # Each event's term is paid on the first step of the episode on which it holds; the
        # overtake term in shares, 1/K for each opponent the first time it is passed.
        seen = self._seen
        newly = sum(1 for i, p in enumerate(passed) if p and not self._passed[i]) if True in passed else 0
        if newly:
            self._passed = [p or q for p, q in zip(self._passed, passed, strict=True)]
        first = (collision and not seen[0], off_road and not seen[1], newly / len(tvs))
        if collision or off_road:
            self._seen = (seen[0] or collision, seen[1] or off_road)
        x_now, x_before = mean_x(tvs), mean_x(tvs_before)
        rewards = self._rewards(ev, x_now, ev_before[0] - x_before, a, delta, *first)
        terminated = (
            (collision and cfg.terminate_on_collision)
            or (off_road and cfg.terminate_on_off_road)
            or (overtaken and cfg.terminate_on_overtake)
        )
        obs = self._observe()
        info = self._info(collided_with, passed, off_road, rewards, action_raw, (a, delta), tv_inputs)
        if self.render_mode == "human":
            self.render()
        return obs, sum(rewards.values()), terminated, False, info

    def _observe(self) -> np.ndarray:
        """The observation of the current states (TV parts noisy if ``sensor_noise_std`` > 0)."""
        ev = self._ev
        assert ev is not None, "reset() first"
        cfg, road, count, tvs = self.config, self.road, self.config.obs_curvature_preview, self._tvs
        cars = ev + sum(tvs, ())
        if not count:
            obs = np.array(cars)
        else:
            obs = np.zeros(len(cars) + count)
            obs[: len(cars)] = cars
            if road is not None:  # on the straight road the preview is all zeros
                obs[len(cars) :] = road.track.curvature_preview(ev[0], count, cfg.obs_preview_spacing)
        if self._noise_std is not None:
            obs[4 : len(cars)] += self.np_random.normal(0.0, self._noise_std, size=len(cars) - 4)
        return obs

    def _info(
        self,
        collided_with: tuple[int, ...],
        passed: list[bool],
        off_road: bool,
        rewards: dict[str, float],
        action_raw: np.ndarray,
        applied: tuple[float, float],
        tv_actions: list[tuple[float, float]],
    ) -> dict[str, Any]:
        """:func:`~gp_overtake_env.step_io.step_info` of the current states."""
        assert self._ev is not None
        events = (collided_with, passed, off_road, rewards, action_raw, applied, tv_actions)
        return step_info(self._ev, self._tvs, *events, self._step, self._lap_time)

    # --- rendering -----------------------------------------------------------------------
    def set_overlay(self, overlay: Overlay | None) -> None:
        """Drawings an agent hands the renderer for the next frames (a :class:`~gp_overtake_env.overlay.Overlay`).

        ``None`` clears it; ``reset`` clears it too. A mapping of the overlay's fields is
        converted with :meth:`Overlay.coerce <gp_overtake_env.overlay.Overlay.coerce>`; a bad
        field raises ``ValueError`` here. Needs no render mode (nothing is drawn without one).
        """
        self._overlay = Overlay.coerce(overlay)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        if self._ev is None:
            raise ResetNeeded("Cannot call env.render() before calling env.reset()")
        if self._renderer is None:
            from gp_overtake_env.rendering import Renderer  # lazy: the render extra only when rendering

            self._renderer = Renderer(self.render_mode)
        return self._renderer.render(
            config=self.config,
            ev_state=self._ev,
            tv_states=self._tvs,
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
