"""Typed, validated configuration of the overtaking scenario.

Every physical parameter of the environment lives in one frozen dataclass,
:class:`OvertakeConfig` (with the reward weights nested in :class:`RewardWeights`).
Defaults are the paper's simulation setup (Brüdigam et al. 2021, its results section). The environment
knows nothing of any controller: there is no risk parameter and no horizon here.

Each field's docstring (its first paragraph) is its documentation:
``python -m gp_overtake_env.docs config`` and ``... reward`` print them as tables.

Build one from a plain mapping with :meth:`OvertakeConfig.from_dict`; unknown keys
and invalid values raise at construction with the field named::

    cfg = OvertakeConfig.from_dict({"tv_init": [60, 45, 0, 0], "sensor_noise_std": 0.2})
    cfg.replace(dt=0.1)

Vectors are stored as tuples of floats so that configs are hashable and immutable.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gp_overtake_env import policies
from gp_overtake_env.config_fields import flag, integer, matrix, opponent_configs, scalar, track_name, vector
from gp_overtake_env.errors import ConfigError
from gp_overtake_env.geometry import rectangles_overlap, tv_pose
from gp_overtake_env.opponents import BEHAVIORS
from gp_overtake_env.traffic import MAX_OPPONENTS, SPACING_MARGIN, spacing_problems

MAX_DT = 1.0
"""Longest accepted control period ``dt`` [s]."""

TV_BEHAVIORS = tuple(BEHAVIORS)
"""The built-in ``tv_behavior`` names: the keys of :data:`gp_overtake_env.opponents.BEHAVIORS`
(``tv_behavior`` also takes a user's registered policy or ``"sb3:<path.zip>"``, see
:mod:`gp_overtake_env.policies`)."""


def _reject_unknown(cls: type, data: Mapping[str, Any]) -> None:
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(valid), key=str)
    if unknown:
        what = "reward" if cls is RewardWeights else "config"
        raise ConfigError(f"unknown {what} key(s) {unknown}; valid keys are: {', '.join(valid)}")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms; the reward is the sum of the terms.

    Each field's docstring gives its term's value (``w`` is the weight); the env reports the
    terms in ``info["rewards"]``.
    """

    progress: float = 0.1
    """``+w · Δ(s − x)``: metres of gap closed this step."""
    speed: float = 1.0
    """``−w · ((v − v_ref)/v_ref)²``

    At 0.1, RL learned to tailgate a slow TV: following it was too cheap.
    """
    centering: float = 0.01
    """``−w · (d / d_max)²``

    Kept small: overtaking needs the road's width.
    """
    heading: float = 0.1
    """``−w · φ²``"""
    effort: float = 0.02
    """``−w · ((a/a_bound)² + (δ/δ_max)²)``, each input normalised by its bound."""
    collision: float = 100.0
    """``−w`` on the first collision of the episode (paid once)."""
    off_road: float = 100.0
    """``−w`` on first leaving the road in the episode (paid once)."""
    overtake: float = 100.0
    """``+w`` when the overtake first completes in the episode (paid once).

    At 50, a pass attempt only paid off if it collided less than a third of the time, and RL
    learned not to try.
    """

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, scalar(f"reward.{f.name}", getattr(self, f.name), low=0.0))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RewardWeights:
        _reject_unknown(cls, data)
        return cls(**data)


@dataclass(frozen=True)
class OvertakeConfig:
    """All parameters of ``Overtake-v0``. Defaults reproduce the paper exactly.

    Conventions: SI units, straight road, ``s``/``x`` longitudinal (EV/TV), ``d``/``y``
    lateral and positive to the left, 0 on the centre line; headings relative to the road.
    """

    # --- time -----------------------------------------------------------------------
    dt: float = 0.2
    """Control period ``T`` [s], at most 1 s; the action is held (zero-order hold) over it.

    Above 1 s a car at race speed moves many car lengths per step, which no controller of
    this env (0.2 s in the paper) uses; the render frame rate is ``1 / dt``.
    """
    substeps: int = 4
    """RK4 substeps of the EV's continuous model per control period."""

    # --- road and vehicles -----------------------------------------------------------
    road_width: float = 12.0
    """Total road width ``w_lane`` [m]; edges at ``±road_width / 2``."""
    lane_count: int = 3
    """Lanes drawn by the renderer (cosmetic; the whole width is drivable)."""
    track: str = "straight"
    """The road: ``"straight"`` (the paper's, ``road_width`` wide), a shipped circuit
    (``gp_overtake_env.tracks.available()``, any case) or the path of a CSV in that format.

    On a circuit ``s``/``x`` are arc lengths along its centre line and ``d``/``y`` offsets from
    it; the local widths ``w_left(s)``, ``w_right(s)`` replace ``road_width``.
    """
    track_start: float | None = None
    """Arc length [m] of the lap at which the episode starts: ``ev_init``'s ``s`` and ``tv_init``'s
    ``x`` are counted from it. ``None``: 0 on the straight road, drawn uniformly over the lap at
    every reset on a circuit."""
    veh_length: float = 5.0
    """Length ``l_veh`` of both vehicles [m]."""
    veh_width: float = 2.0
    """Width ``w_veh`` of both vehicles [m]."""
    l_f: float = 2.0
    """Centre of gravity to front axle [m]."""
    l_r: float = 2.0
    """Centre of gravity to rear axle [m]."""

    # --- ego vehicle ------------------------------------------------------------------
    ev_init: tuple[float, ...] = (0.0, 0.0, 0.0, 60.0)
    """Initial EV state ``[s, d, phi, v]``."""
    ev_u_min: tuple[float, ...] = (-15.0, -0.2)
    """Lower input bounds ``[a, delta]``."""
    ev_u_max: tuple[float, ...] = (10.0, 0.2)
    """Upper input bounds ``[a, delta]``."""
    ev_du_max: tuple[float, ...] = (5.0, 0.1)
    """Input rate bounds ``|Δa|, |Δdelta|`` per step (the paper gives none; used by controllers)."""
    ev_a_lat_max: float | None = None
    """Grip [m/s²]: the env limits the steering so that ``v² tan(δ) / (l_f + l_r) <= ev_a_lat_max``
    (the car understeers rather than turn tighter). ``None``: no limit (the paper)."""
    enforce_input_rate: bool = False
    """If true the env also clips the applied input's change per step to ``ev_du_max``."""
    ev_v_ref: float = 60.0
    """EV reference speed [m/s] (reward and controllers)."""
    ev_d_ref: float = 0.0
    """EV reference lateral position [m]."""
    ev_phi_ref: float = 0.0
    """EV reference heading [rad]."""

    # --- target vehicle ---------------------------------------------------------------
    tv_init: tuple[float, ...] = (80.0, 50.0, -2.5, 0.0)
    """Initial TV state ``[x, vx, y, vy]``."""
    tv_gain: tuple[tuple[float, ...], ...] = ((0.0, -0.55, 0.0, 0.0), (0.0, 0.0, -0.63, -1.15))
    """TV feedback gain ``K`` in ``u = K (xi - xi_ref)``, shape (2, 4)."""
    tv_u_min: tuple[float, ...] = (-15.0, -0.4)
    """Lower TV input bounds ``[ux, uy]``."""
    tv_u_max: tuple[float, ...] = (10.0, 0.4)
    """Upper TV input bounds ``[ux, uy]``."""
    tv_vx_ref: float | None = None
    """TV reference speed; ``None`` means its initial speed (the paper)."""
    tv_behavior: str = "paper_blocker"
    """Opponent: a built-in behaviour (the behaviours table), a policy registered with
    :func:`gp_overtake_env.policies.register`, or ``"sb3:<path.zip>"`` (a trained policy)."""
    tv_a_lat_max: float = 10.0
    """Circuits: the TV's grip [m/s²]; its speed reference is at most ``sqrt(tv_a_lat_max / |κ|)``."""
    tv_a_brake: float = 6.0
    """Circuits: the TV's braking [m/s²] ahead of corners in its speed profile."""
    tv_corner_lookahead: float = 80.0
    """``circuit_blocker``: how far ahead [m] a corner makes it defend the inside line."""
    tv_road_margin: float = 0.5
    """The TV's lateral reference keeps this far inside the road limit, so its overshoot stays on the road."""
    tv_commit_threshold: float = 0.05
    """A blocker commits to a side once its lateral reference moves this far from its line [m]."""
    tv_max_switches: int = 2
    """``multi_blocker``: how often it may change its blocking side."""
    tv_reaction_delay: int = 3
    """``multi_blocker``: it reacts to the EV's lateral position this many steps ago."""
    tv_block_gap: float = 25.0
    """``late_blocker``: starts blocking once the gap ``x - s`` is below this [m]."""
    tv_weave_amplitude: float = 2.0
    """``weaver``: amplitude of the lateral reference [m]."""
    tv_weave_period: float = 15.0
    """``weaver``: period of the lateral reference [s].

    The TV can follow the weave only if ``tv_weave_amplitude * (2 pi / period)^2`` is within its
    lateral input limit ``tv_u_max[1]``; the ``weaver`` preset draws only such pairs, values
    set here are not checked.
    """
    tv_weave_phase: float = 0.0
    """``weaver``: phase [rad] (the ``weaver`` preset draws it)."""
    opponents: tuple[tuple[tuple[str, Any], ...], ...] | None = None
    """Several opponents (up to 4): a list of mappings, one per TV, of its ``tv_*`` fields without
    the prefix (``{"init": [60, 45, 2, 0], "behavior": "passive"}``); a key it leaves out takes the
    flat ``tv_*`` value. ``None``: one opponent, the flat ``tv_*`` fields (the paper)."""

    # --- sensing, observation, reward, episode end ------------------------------------
    obs_curvature_preview: int = 0
    """Append ``κ`` at this many points ahead of the EV (every ``obs_preview_spacing`` m) to the
    observation; 0: the 8-vector observation."""
    obs_preview_spacing: float = 10.0
    """Spacing [m] of the curvature preview points."""
    sensor_noise_std: float | tuple[float, ...] = 0.0
    """Std of zero-mean Gaussian noise on the observed TV state: a scalar or one per ``[x, vx, y, vy]``."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Weights of the reward terms (the reward table): a mapping of them, unknown keys rejected."""
    terminate_on_collision: bool = True
    """End the episode on a collision."""
    terminate_on_off_road: bool = True
    """End the episode when the EV leaves the road."""
    terminate_on_overtake: bool = True
    """End the episode when the overtake completes."""

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "dt", scalar("dt", self.dt, low=0.0, high=MAX_DT, strict_low=True))
        if not math.isfinite(1.0 / self.dt):
            raise ConfigError(f"config field 'dt' is too small for a frame rate 1 / dt, got {self.dt}")
        s(self, "substeps", integer("substeps", self.substeps, low=1))
        s(self, "road_width", scalar("road_width", self.road_width, low=0.0, strict_low=True))
        s(self, "lane_count", integer("lane_count", self.lane_count, low=1))
        for name in ("veh_length", "veh_width", "l_f", "l_r"):
            s(self, name, scalar(name, getattr(self, name), low=0.0, strict_low=True))
        if self.veh_width >= self.road_width:
            raise ConfigError("config field 'veh_width' must be smaller than 'road_width'")
        s(self, "ev_init", vector("ev_init", self.ev_init, 4))
        if self.ev_init[3] < 0:
            raise ConfigError(f"config field 'ev_init' speed must be >= 0, got {self.ev_init[3]}")
        if not -math.pi <= self.ev_init[2] <= math.pi:
            raise ConfigError(f"config field 'ev_init' heading must be in [-pi, pi], got {self.ev_init[2]}")
        for name in ("ev_u_min", "ev_u_max", "ev_du_max", "tv_u_min", "tv_u_max"):
            s(self, name, vector(name, getattr(self, name), 2))
        for lo, hi in (("ev_u_min", "ev_u_max"), ("tv_u_min", "tv_u_max")):
            if any(a > b for a, b in zip(getattr(self, lo), getattr(self, hi), strict=False)):
                raise ConfigError(f"config fields {lo!r} must be <= {hi!r} elementwise")
        if any(v <= 0 for v in self.ev_du_max):
            raise ConfigError("config field 'ev_du_max' must be > 0")
        s(self, "enforce_input_rate", flag("enforce_input_rate", self.enforce_input_rate))
        if self.ev_a_lat_max is not None:
            s(self, "ev_a_lat_max", scalar("ev_a_lat_max", self.ev_a_lat_max, low=0.0, strict_low=True))
        s(self, "ev_v_ref", scalar("ev_v_ref", self.ev_v_ref, low=0.0))
        s(self, "ev_d_ref", scalar("ev_d_ref", self.ev_d_ref, low=-self.d_max, high=self.d_max))
        s(self, "ev_phi_ref", scalar("ev_phi_ref", self.ev_phi_ref, low=-math.pi, high=math.pi))
        s(self, "tv_init", vector("tv_init", self.tv_init, 4))
        s(self, "tv_gain", matrix("tv_gain", self.tv_gain, (2, 4)))
        if self.tv_vx_ref is not None:
            s(self, "tv_vx_ref", scalar("tv_vx_ref", self.tv_vx_ref, low=0.0))
        if self.tv_behavior not in TV_BEHAVIORS:
            s(self, "tv_behavior", policies.check_name(self.tv_behavior))
        for name in ("tv_a_lat_max", "tv_a_brake", "tv_corner_lookahead"):
            s(
                self,
                name,
                scalar(name, getattr(self, name), low=0.0, strict_low=name != "tv_corner_lookahead"),
            )
        s(self, "tv_road_margin", scalar("tv_road_margin", self.tv_road_margin, low=0.0, high=self.d_max))
        s(self, "tv_commit_threshold", scalar("tv_commit_threshold", self.tv_commit_threshold, low=0.0))
        s(self, "tv_max_switches", integer("tv_max_switches", self.tv_max_switches, low=0))
        s(self, "tv_reaction_delay", integer("tv_reaction_delay", self.tv_reaction_delay, low=0))
        s(self, "tv_block_gap", scalar("tv_block_gap", self.tv_block_gap, low=0.0))
        s(self, "tv_weave_amplitude", scalar("tv_weave_amplitude", self.tv_weave_amplitude, low=0.0))
        s(self, "tv_weave_period", scalar("tv_weave_period", self.tv_weave_period, low=0.0, strict_low=True))
        s(self, "tv_weave_phase", scalar("tv_weave_phase", self.tv_weave_phase))
        noise = self.sensor_noise_std
        if np.ndim(noise) == 0:
            noise = scalar("sensor_noise_std", noise, low=0.0)
        else:
            noise = vector("sensor_noise_std", noise, 4)
            if any(v < 0 for v in noise):
                raise ConfigError("config field 'sensor_noise_std' must be >= 0")
        s(self, "sensor_noise_std", noise)
        if isinstance(self.reward, Mapping):
            s(self, "reward", RewardWeights.from_dict(self.reward))
        elif not isinstance(self.reward, RewardWeights):
            raise ConfigError(
                f"config field 'reward' must be a mapping or RewardWeights, got {self.reward!r}"
            )
        s(self, "track", track_name(self.track))
        if self.track_start is not None:
            s(self, "track_start", scalar("track_start", self.track_start))
        s(self, "obs_curvature_preview", integer("obs_curvature_preview", self.obs_curvature_preview))
        s(
            self,
            "obs_preview_spacing",
            scalar("obs_preview_spacing", self.obs_preview_spacing, low=0.0, strict_low=True),
        )
        for name in ("terminate_on_collision", "terminate_on_off_road", "terminate_on_overtake"):
            s(self, name, flag(name, getattr(self, name)))
        configs, normalised = opponent_configs(self, OPPONENT_KEYS, MAX_OPPONENTS)
        s(self, "opponents", normalised)
        s(self, "_opponent_configs", configs)

    # --- construction ------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None = None) -> OvertakeConfig:
        """Build a config from a mapping; unknown keys raise :class:`ConfigError`."""
        data = dict(data or {})
        _reject_unknown(cls, data)
        return cls(**data)

    def replace(self, **changes: Any) -> OvertakeConfig:
        """A copy with ``changes`` applied (validated like :meth:`from_dict`)."""
        _reject_unknown(type(self), changes)
        if isinstance(changes.get("reward"), Mapping):
            changes["reward"] = dataclasses.replace(self.reward, **_checked_reward(changes["reward"]))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """A plain mapping (JSON-friendly) that :meth:`from_dict` accepts."""
        out = dataclasses.asdict(self)
        if self.opponents is not None:
            out["opponents"] = [dict(entry) for entry in self.opponents]
        return out

    def check_start(
        self,
        limits: Callable[[float], tuple[float, float]] | None = None,
        bodies_overlap: Callable[[tuple[float, ...], tuple[float, ...]], bool] | None = None,
        kappa: Callable[[float], float] | None = None,
    ) -> None:
        """Raise :class:`ConfigError` naming every contradiction of the start state.

        The EV (``ev_init``) and every TV (``tv_init``, or each ``opponents`` entry's ``init``) must
        start on the road (``|d|, |y| <= d_max``; on a circuit ``limits(s) = (d_lo, d_hi)`` at their
        arc length from ``track_start``), no TV behind the EV (``x >= s``: the env is about
        overtaking a leader), no TV overlapping the EV (touching is fine), and several opponents
        spaced as order keeping needs (:func:`gp_overtake_env.traffic.spacing_problems`, with the
        road's curvature ``kappa`` on a circuit).
        """
        s, d, _, _ = self.ev_init
        start = self.track_start or 0.0
        problems = self._off_road("ev_init", "d", s, d, limits)
        several = self.opponents is not None
        for i, opponent in enumerate(self.opponent_configs):
            label = f"opponents[{i}] init" if several else "tv_init"
            problems += opponent._tv_start_problems(label, limits, bodies_overlap)
        if several and not problems:
            states = [(start + o.tv_init[0], *o.tv_init[1:]) for o in self.opponent_configs]
            brakes = [max(-o.tv_u_min[0], 1e-9) for o in self.opponent_configs]
            problems += spacing_problems(states, brakes, self.veh_length + SPACING_MARGIN, kappa)
        if problems:
            raise ConfigError("contradictory start: " + "; ".join(problems))

    def _off_road(
        self, name: str, lat: str, at: float, v: float, limits: Callable[[float], tuple[float, float]] | None
    ) -> list[str]:
        if limits is None:
            bad = abs(v) > self.d_max
            return (
                [f"{name} starts off the road: |{lat}| = {abs(v):g} > d_max = {self.d_max:g}"] if bad else []
            )
        start = self.track_start or 0.0
        lo, hi = limits(start + at)
        if lo <= v <= hi:
            return []
        return [
            f"{name} starts off the road: {lat} = {v:g} outside [{lo:g}, {hi:g}] at {start + at:g} m of {self.track}"
        ]

    def _tv_start_problems(
        self,
        name: str,
        limits: Callable[[float], tuple[float, float]] | None,
        bodies_overlap: Callable[[tuple[float, ...], tuple[float, ...]], bool] | None,
    ) -> list[str]:
        """This config's TV (``tv_init``) against its EV: on the road, not behind, not overlapping."""
        (s, d, phi, _), (x, _, y, _) = self.ev_init, self.tv_init
        problems = self._off_road(name, "y", x, y, limits)
        what = "the TV" if name == "tv_init" else name.replace(" init", "")
        if x < s:
            problems.append(f"{what} starts behind the EV: {name} x = {x:g} < ev_init s = {s:g}")
        if bodies_overlap is None:  # the straight road: the rectangles in (s, d)
            overlap = rectangles_overlap((s, d, phi), tv_pose(self.tv_init), self.veh_length, self.veh_width)
        else:  # a circuit: the bodies where they are (EV pose, TV state at their arc lengths)
            start = self.track_start or 0.0
            overlap = bodies_overlap((start + s, d, phi), (start + x, *self.tv_init[1:]))
        if overlap:
            problems.append(
                f"{what} overlaps the EV at the start: ev_init (s, d, phi) = ({s:g}, {d:g}, {phi:g}), "
                f"{name} (x, y) = ({x:g}, {y:g}), vehicles {self.veh_length:g} x {self.veh_width:g} m"
            )
        return problems

    # --- derived quantities ------------------------------------------------------------
    @property
    def d_max(self) -> float:
        """Largest admissible ``|d|`` of a vehicle centre: ``road_width / 2 - veh_width / 2``."""
        return self.road_width / 2.0 - self.veh_width / 2.0

    @property
    def opponent_configs(self) -> tuple[OvertakeConfig, ...]:
        """Each opponent's own config: this one with its ``opponents`` entry as the ``tv_*`` fields
        (``(self,)`` for the flat one-opponent config)."""
        configs: tuple[OvertakeConfig, ...] = self._opponent_configs  # type: ignore[attr-defined]
        return configs

    @property
    def opponent_count(self) -> int:
        """How many opponents race: ``len(opponents)``, 1 without it."""
        return 1 if self.opponents is None else len(self.opponents)

    @property
    def on_circuit(self) -> bool:
        """Is the road a circuit (anything but the straight road)?"""
        return self.track != "straight"

    @property
    def tv_y_limit(self) -> float:
        """Largest ``|y_ref|`` a TV behaviour may request."""
        return self.d_max - self.tv_road_margin

    @property
    def tv_noise_std(self) -> np.ndarray:
        """``sensor_noise_std`` as a 4-vector."""
        return np.broadcast_to(np.asarray(self.sensor_noise_std, dtype=float), (4,)).copy()

    @property
    def tv_reference_speed(self) -> float:
        return self.tv_init[1] if self.tv_vx_ref is None else float(self.tv_vx_ref)


OPPONENT_KEYS = tuple(f.name[3:] for f in dataclasses.fields(OvertakeConfig) if f.name.startswith("tv_"))
"""The keys of an ``opponents`` entry: the ``tv_*`` fields without the prefix."""


def _checked_reward(data: Mapping[str, Any]) -> dict[str, Any]:
    _reject_unknown(RewardWeights, data)
    return dict(data)
