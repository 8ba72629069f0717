"""Validators of config field values: each returns the normalised value or raises
:class:`~gp_overtake_env.errors.ConfigError` naming the field (used by :mod:`gp_overtake_env.config`)."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from gp_overtake_env.errors import ConfigError


def vector(name: str, value: Any, length: int) -> tuple[float, ...]:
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


def matrix(name: str, value: Any, shape: tuple[int, int]) -> tuple[tuple[float, ...], ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config field {name!r} must be numeric, got {value!r}") from exc
    if arr.shape != shape:
        raise ConfigError(f"config field {name!r} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"config field {name!r} must be finite")
    return tuple(tuple(float(v) for v in row) for row in arr)


def scalar(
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


def integer(name: str, value: Any, *, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"config field {name!r} must be an integer, got {value!r}")
    if value < low:
        raise ConfigError(f"config field {name!r} must be >= {low}, got {value}")
    return int(value)


def track_name(value: Any) -> str:
    """``"straight"``, a shipped circuit's name as :func:`gp_overtake_env.tracks.available` spells
    it, ``"procedural:SEED"``, or the path of an existing CSV file (checked here; a shipped or user
    circuit is built by the env)."""
    if value == "straight":
        return value  # the common case, without loading the track list
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str):
        raise ConfigError(f"config field 'track' must be a track name or a CSV path, got {value!r}")
    from gp_overtake_env import tracks  # lazy: only a circuit needs the track data

    names = {name.lower(): name for name in tracks.available()}
    if value.lower() in names:
        return names[value.lower()]
    if tracks.is_procedural(value):
        return tracks.load(value).name  # checks the seed (and builds the cached circuit)
    if value.lower().endswith(".csv"):
        if not os.path.isfile(value):
            raise ConfigError(f"config field 'track': no CSV file at {value!r}")
        return value
    raise ConfigError(
        f"config field 'track' must be one of {', '.join(tracks.available())}, 'procedural:SEED' "
        f"or a .csv path, got {value!r}"
    )


def flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"config field {name!r} must be a bool, got {value!r}")
    return bool(value)


def opponent_entries(value: Any, keys: tuple[str, ...], most: int) -> list[dict[str, Any]]:
    """The ``opponents`` field as a list of ``{key: value}`` (1 to ``most`` entries, known keys only).

    Accepts a sequence of mappings, or the normalised form (a sequence of ``(key, value)`` pairs).
    """
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"config field 'opponents' must be a list of mappings (one per TV), got {value!r}")
    if not 1 <= len(value) <= most:
        raise ConfigError(f"config field 'opponents' takes 1 to {most} opponents, got {len(value)}")
    entries = []
    for i, entry in enumerate(value):
        pairs = isinstance(entry, (list, tuple)) and all(isinstance(p, tuple) and len(p) == 2 for p in entry)
        if isinstance(entry, Mapping) or pairs:
            entry = dict(entry)
        else:
            raise ConfigError(f"config field 'opponents'[{i}] must be a mapping of TV keys, got {entry!r}")
        unknown = sorted(set(entry) - set(keys), key=str)
        if unknown:
            raise ConfigError(
                f"config field 'opponents'[{i}]: unknown key(s) {unknown}; valid keys are the tv_* fields "
                f"without the prefix: {', '.join(keys)}"
            )
        entries.append(entry)
    return entries


def opponent_configs(config: Any, keys: tuple[str, ...], most: int) -> tuple[tuple[Any, ...], Any]:
    """Each opponent's own config (``config`` with its entry as the ``tv_*`` fields, validated) and
    the normalised ``opponents`` (sorted ``(key, value)`` pairs); ``((config,), None)`` without it."""
    if config.opponents is None:
        return (config,), None
    configs, normalised = [], []
    for i, entry in enumerate(opponent_entries(config.opponents, keys, most)):
        try:
            sub = dataclasses.replace(config, opponents=None, **{f"tv_{k}": v for k, v in entry.items()})
        except ConfigError as exc:
            raise ConfigError(f"config field 'opponents'[{i}]: {exc}") from None
        configs.append(sub)
        normalised.append(tuple((k, getattr(sub, f"tv_{k}")) for k in sorted(entry)))
    return tuple(configs), tuple(normalised)
