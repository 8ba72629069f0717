"""Race tracks (SPEC §9): real circuits, procedural circuits and the straight road.

    from gp_overtake_env import tracks
    tracks.available()              # ('Austin', ..., 'Zandvoort', 'straight')
    spa = tracks.load("spa")        # a shipped circuit, case-insensitive (cached)
    own = tracks.load("my.csv")     # a CSV in the same format (not cached)
    gen = tracks.procedural(7)      # a seeded random closed circuit
    road = tracks.straight()        # κ ≡ 0, ±6 m: the env's original road

Every track is a :class:`Track` (conventions in :mod:`gp_overtake_env.tracks.track`). The
shipped circuits are ``data/*.csv`` from TUMFTM/racetrack-database, LGPL-3.0 (``data/LICENSE``),
map data © OpenStreetMap contributors (ODbL); see ``data/README.md``.
"""

from __future__ import annotations

import functools
import os
from importlib import resources
from pathlib import Path

from gp_overtake_env.errors import ConfigError
from gp_overtake_env.tracks.procedural import procedural
from gp_overtake_env.tracks.smoothing import (
    DEFAULT_DS,
    DEFAULT_SMOOTHING,
    DEFAULT_WIDTH_SMOOTHING,
    SmoothedTrack,
    build_track,
    read_track_csv,
)
from gp_overtake_env.tracks.straight import StraightTrack
from gp_overtake_env.tracks.track import Track

__all__ = [
    "SmoothedTrack",
    "StraightTrack",
    "Track",
    "available",
    "data_dir",
    "is_procedural",
    "load",
    "procedural",
    "read_track_csv",
    "straight",
]

STRAIGHT = "straight"


def data_dir() -> Path:
    """Directory of the shipped circuit CSVs (and their LICENSE and README)."""
    return Path(str(resources.files(__name__).joinpath("data")))


@functools.lru_cache(maxsize=1)
def _shipped() -> dict[str, Path]:
    return {p.stem: p for p in sorted(data_dir().glob("*.csv"))}


def available() -> tuple[str, ...]:
    """The shipped circuit names, sorted, followed by ``"straight"``."""
    return (*_shipped(), STRAIGHT)


PROCEDURAL_PREFIX = "procedural:"
"""``"procedural:SEED"`` names the seeded circuit :func:`procedural` ``(SEED)`` in :func:`load`."""


def _procedural_seed(name: str) -> int:
    text = name.strip()[len(PROCEDURAL_PREFIX) :]
    if not text.isdigit():
        raise ConfigError(
            f"track {name!r}: a procedural circuit is 'procedural:SEED' with SEED an integer >= 0"
        )
    return int(text)


def is_procedural(name: str) -> bool:
    """Does ``name`` name a procedural circuit (``"procedural:SEED"``)?"""
    return name.strip().lower().startswith(PROCEDURAL_PREFIX)


@functools.lru_cache(maxsize=64)
def _load_procedural(seed: int, ds: float) -> Track:
    return procedural(seed, ds=ds, name=f"{PROCEDURAL_PREFIX}{seed}")


def straight(
    width_left: float = 6.0, width_right: float = 6.0, length: float = 1.0e4, ds: float = 0.5
) -> Track:
    """The straight road: ``κ ≡ 0``, ``to_world(s, d, φ) == (s, d, φ)``, open, nominal ``length``."""
    try:
        return StraightTrack(width_left=width_left, width_right=width_right, length=length, ds=ds)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


@functools.lru_cache(maxsize=64)
def _load_shipped(name: str, ds: float, smoothing: float, width_smoothing: float) -> Track:
    path = _shipped()[name]
    return build_track(
        name, read_track_csv(path), ds=ds, smoothing=smoothing, width_smoothing=width_smoothing
    )


def load(
    name_or_path: str | os.PathLike[str],
    *,
    ds: float = DEFAULT_DS,
    smoothing: float = DEFAULT_SMOOTHING,
    width_smoothing: float = DEFAULT_WIDTH_SMOOTHING,
) -> Track:
    """A track by shipped name (case-insensitive), ``"straight"``, ``"procedural:SEED"`` or a CSV path.

    Options (ignored for ``"straight"``): ``ds`` grid spacing [m], ``smoothing`` the spline's
    RMS residual [m], ``width_smoothing`` [m] (see :mod:`gp_overtake_env.tracks.smoothing`).
    Shipped circuits are cached per option set: repeated loads return the same object (treat
    it as immutable). Raises :class:`ConfigError` for an unknown name (listing
    :func:`available`) or a bad file (naming it and the problem).
    """
    if isinstance(name_or_path, str):
        key = name_or_path.strip().lower()
        if key == STRAIGHT:
            return straight(ds=ds)
        if key.startswith(PROCEDURAL_PREFIX):
            return _load_procedural(_procedural_seed(name_or_path), float(ds))
        by_lower = {n.lower(): n for n in _shipped()}
        if key in by_lower:
            return _load_shipped(by_lower[key], float(ds), float(smoothing), float(width_smoothing))
        looks_like_path = (
            name_or_path.lower().endswith(".csv") or os.sep in name_or_path or "/" in name_or_path
        )
        if not looks_like_path:
            raise ConfigError(
                f"unknown track {name_or_path!r}: choose one of {', '.join(available())} or a CSV path"
            )
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ConfigError(
            f"a track is a name or a CSV path, got {name_or_path!r}; choose one of {', '.join(available())}"
        )
    path = Path(name_or_path)
    if not path.is_file():
        what = "is not a file" if path.exists() else "does not exist"
        raise ConfigError(f"track file {str(path)!r} {what} (shipped tracks: {', '.join(available())})")
    raw = read_track_csv(path)
    return build_track(path.stem, raw, ds=ds, smoothing=smoothing, width_smoothing=width_smoothing)
