"""Typed, validated configuration of the overtaking scenario.

Every physical parameter of the environment lives in one frozen dataclass,
:class:`OvertakeConfig` (with the reward weights nested in :class:`RewardWeights`).
Defaults are the paper's setup (Brüdigam et al. 2021, ``results.tex``), see
``shared/SPEC.md`` §1-3.  The environment knows nothing of any controller: there is
no risk parameter and no horizon here.

Build one from a plain mapping with :meth:`OvertakeConfig.from_dict`; unknown keys
and invalid values raise at construction with the field named::

    cfg = OvertakeConfig.from_dict({"tv_init": [60, 45, 0, 0], "sensor_noise_std": 0.2})
    cfg.replace(dt=0.1)

Vectors are stored as tuples of floats so that configs are hashable and immutable.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

TV_BEHAVIORS = ("paper_blocker", "multi_blocker", "late_blocker", "weaver", "passive")


class ConfigError(ValueError):
    """An unknown key or an invalid value in a configuration mapping."""


def _vector(name: str, value: Any, length: int) -> tuple[float, ...]:
    if (
        isinstance(value, (tuple, list))
        and len(value) == length
        and all(type(v) is float or type(v) is int for v in value)
    ):
        out = tuple(float(v) for v in value)  # the common case, without numpy's overhead
        if all(math.isfinite(v) for v in out):
            return out
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config field {name!r} must be numeric, got {value!r}") from exc
    if arr.shape != (length,):
        raise ConfigError(f"config field {name!r} must have shape ({length},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"config field {name!r} must be finite, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


def _matrix(name: str, value: Any, shape: tuple[int, int]) -> tuple[tuple[float, ...], ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config field {name!r} must be numeric, got {value!r}") from exc
    if arr.shape != shape:
        raise ConfigError(f"config field {name!r} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"config field {name!r} must be finite")
    return tuple(tuple(float(v) for v in row) for row in arr)


def _scalar(
    name: str, value: Any, *, low: float = -math.inf, high: float = math.inf, strict_low: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"config field {name!r} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"config field {name!r} must be finite, got {value}")
    if value < low or (strict_low and value == low) or value > high:
        bound = f"> {low}" if strict_low else f">= {low}"
        raise ConfigError(f"config field {name!r} must be {bound} and <= {high}, got {value}")
    return value


def _integer(name: str, value: Any, *, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"config field {name!r} must be an integer, got {value!r}")
    if value < low:
        raise ConfigError(f"config field {name!r} must be >= {low}, got {value}")
    return int(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"config field {name!r} must be a bool, got {value!r}")
    return bool(value)


def _reject_unknown(cls: type, data: Mapping[str, Any]) -> None:
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(valid), key=str)
    if unknown:
        what = "reward" if cls is RewardWeights else "config"
        raise ConfigError(f"unknown {what} key(s) {unknown}; valid keys are: {', '.join(valid)}")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms (see the env docstring for the formulas)."""

    progress: float = 0.1
    """Per metre of gap closed on the TV (``Δ(s - x)``)."""
    speed: float = 1.0
    """Penalty on ``((v - v_ref) / v_ref)^2`` (at 0.1, RL learned to tailgate a slow TV: too cheap)."""
    centering: float = 0.01
    """Penalty on ``(d / d_max)^2`` (kept small: overtaking needs the road's width)."""
    heading: float = 0.1
    """Penalty on ``phi^2``."""
    effort: float = 0.02
    """Penalty on the squared inputs, each normalised by its bound."""
    collision: float = 100.0
    """Terminal penalty on collision."""
    off_road: float = 100.0
    """Terminal penalty for leaving the road."""
    overtake: float = 100.0
    """Terminal bonus for completing the overtake (at 50 a pass attempt only paid off if it
    collided less than a third of the time, and RL learned not to try)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _scalar(f"reward.{f.name}", getattr(self, f.name), low=0.0))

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
    """Control period ``T`` [s]; the action is held (zero-order hold) over it."""
    substeps: int = 4
    """RK4 substeps of the EV's continuous model per control period."""

    # --- road and vehicles -----------------------------------------------------------
    road_width: float = 12.0
    """Total road width ``w_lane`` [m]; edges at ``±road_width / 2``."""
    lane_count: int = 3
    """Lanes drawn by the renderer (cosmetic; the whole width is drivable)."""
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
    """Opponent: one of ``paper_blocker, multi_blocker, late_blocker, weaver, passive``."""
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
    """``weaver``: period of the lateral reference [s] (the TV follows it if amplitude x (2 pi / period)^2 <= 0.4 m/s^2)."""
    tv_weave_phase: float = 0.0
    """``weaver``: phase [rad] (the random presets draw it)."""

    # --- sensing, reward, episode end -------------------------------------------------
    sensor_noise_std: float | tuple[float, ...] = 0.0
    """Std of zero-mean Gaussian noise on the observed TV state: a scalar or one per ``[x, vx, y, vy]``."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Weights of the named reward terms."""
    terminate_on_collision: bool = True
    terminate_on_off_road: bool = True
    terminate_on_overtake: bool = True

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "dt", _scalar("dt", self.dt, low=0.0, strict_low=True))
        s(self, "substeps", _integer("substeps", self.substeps, low=1))
        s(self, "road_width", _scalar("road_width", self.road_width, low=0.0, strict_low=True))
        s(self, "lane_count", _integer("lane_count", self.lane_count, low=1))
        for name in ("veh_length", "veh_width", "l_f", "l_r"):
            s(self, name, _scalar(name, getattr(self, name), low=0.0, strict_low=True))
        if self.veh_width >= self.road_width:
            raise ConfigError("config field 'veh_width' must be smaller than 'road_width'")
        s(self, "ev_init", _vector("ev_init", self.ev_init, 4))
        if self.ev_init[3] < 0:
            raise ConfigError(f"config field 'ev_init' speed must be >= 0, got {self.ev_init[3]}")
        if not -math.pi <= self.ev_init[2] <= math.pi:
            raise ConfigError(f"config field 'ev_init' heading must be in [-pi, pi], got {self.ev_init[2]}")
        for name in ("ev_u_min", "ev_u_max", "ev_du_max", "tv_u_min", "tv_u_max"):
            s(self, name, _vector(name, getattr(self, name), 2))
        for lo, hi in (("ev_u_min", "ev_u_max"), ("tv_u_min", "tv_u_max")):
            if any(a > b for a, b in zip(getattr(self, lo), getattr(self, hi), strict=False)):
                raise ConfigError(f"config fields {lo!r} must be <= {hi!r} elementwise")
        if any(v <= 0 for v in self.ev_du_max):
            raise ConfigError("config field 'ev_du_max' must be > 0")
        s(self, "enforce_input_rate", _flag("enforce_input_rate", self.enforce_input_rate))
        s(self, "ev_v_ref", _scalar("ev_v_ref", self.ev_v_ref, low=0.0))
        s(self, "ev_d_ref", _scalar("ev_d_ref", self.ev_d_ref, low=-self.d_max, high=self.d_max))
        s(self, "ev_phi_ref", _scalar("ev_phi_ref", self.ev_phi_ref, low=-math.pi, high=math.pi))
        s(self, "tv_init", _vector("tv_init", self.tv_init, 4))
        s(self, "tv_gain", _matrix("tv_gain", self.tv_gain, (2, 4)))
        if self.tv_vx_ref is not None:
            s(self, "tv_vx_ref", _scalar("tv_vx_ref", self.tv_vx_ref, low=0.0))
        if self.tv_behavior not in TV_BEHAVIORS:
            raise ConfigError(
                f"config field 'tv_behavior' must be one of {TV_BEHAVIORS}, got {self.tv_behavior!r}"
            )
        s(self, "tv_road_margin", _scalar("tv_road_margin", self.tv_road_margin, low=0.0, high=self.d_max))
        s(self, "tv_commit_threshold", _scalar("tv_commit_threshold", self.tv_commit_threshold, low=0.0))
        s(self, "tv_max_switches", _integer("tv_max_switches", self.tv_max_switches, low=0))
        s(self, "tv_reaction_delay", _integer("tv_reaction_delay", self.tv_reaction_delay, low=0))
        s(self, "tv_block_gap", _scalar("tv_block_gap", self.tv_block_gap, low=0.0))
        s(self, "tv_weave_amplitude", _scalar("tv_weave_amplitude", self.tv_weave_amplitude, low=0.0))
        s(self, "tv_weave_period", _scalar("tv_weave_period", self.tv_weave_period, low=0.0, strict_low=True))
        s(self, "tv_weave_phase", _scalar("tv_weave_phase", self.tv_weave_phase))
        noise = self.sensor_noise_std
        if np.ndim(noise) == 0:
            noise = _scalar("sensor_noise_std", noise, low=0.0)
        else:
            noise = _vector("sensor_noise_std", noise, 4)
            if any(v < 0 for v in noise):
                raise ConfigError("config field 'sensor_noise_std' must be >= 0")
        s(self, "sensor_noise_std", noise)
        if isinstance(self.reward, Mapping):
            s(self, "reward", RewardWeights.from_dict(self.reward))
        elif not isinstance(self.reward, RewardWeights):
            raise ConfigError(
                f"config field 'reward' must be a mapping or RewardWeights, got {self.reward!r}"
            )
        for name in ("terminate_on_collision", "terminate_on_off_road", "terminate_on_overtake"):
            s(self, name, _flag(name, getattr(self, name)))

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
        return out

    # --- derived quantities ------------------------------------------------------------
    @property
    def d_max(self) -> float:
        """Largest admissible ``|d|`` of a vehicle centre: ``road_width / 2 - veh_width / 2``."""
        return self.road_width / 2.0 - self.veh_width / 2.0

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


def _checked_reward(data: Mapping[str, Any]) -> dict[str, Any]:
    _reject_unknown(RewardWeights, data)
    return dict(data)
