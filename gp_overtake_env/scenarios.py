"""Named scenario presets: a base configuration plus an optional seeded randomiser.

``gym.make("Overtake-v0", scenario=NAME, config={...})``. At each ``reset`` a randomised
preset draws the fields it varies from the env's ``np_random``; a field that the user set
explicitly in ``config`` is never re-drawn (the user's value wins), and for an
:class:`~gp_overtake_env.config.OvertakeConfig` object nothing is drawn. A drawn start that
contradicts itself (:meth:`~gp_overtake_env.config.OvertakeConfig.check_start`) raises at
``reset``; the presets never draw one on their own.

:data:`SCENARIOS` maps each name to its :class:`Scenario`, whose ``description`` says what it
is (``python -m gp_overtake_env.docs scenarios`` prints them as a table). ``blocking`` is
another name for ``random``.

A randomised preset also takes parameters in its name, ``NAME[key=value,...]``
(:data:`SCENARIO_PARAMETERS`): ``blocking[speed_advantage=4]`` is ``blocking`` with the TV's
speed set to ``ev_v_ref - 4`` (:func:`with_speed_advantage`). Every other draw is the preset's
own, in the same order, so episode ``seed`` of the variant starts like episode ``seed`` of the
preset but for that speed; the presets themselves are unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.errors import ConfigError, UnknownScenarioError
from gp_overtake_env.traffic_presets import blocker_draws, opponent_train

Randomizer = Callable[[np.random.Generator, OvertakeConfig], dict[str, Any]]
"""Draws config fields from the env's generator, given the episode's base config."""


@dataclass(frozen=True)
class Scenario:
    """A preset: fixed config overrides and an optional randomiser of further fields."""

    name: str
    description: str
    """One line for the docs: what the preset is (the README's scenario table)."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    randomizer: Randomizer | None = None
    opponents: int = 1
    """How many opponents its episodes race (fixed, so the observation space is; ``NAME[opponents=K]``
    changes it for the presets that draw ``opponents``)."""

    @property
    def deterministic(self) -> bool:
        return self.randomizer is None


def random_start(rng: np.random.Generator, config: OvertakeConfig | None = None) -> dict[str, Any]:
    """Seeded initial states around the paper's: EV ``d ~ U(-1.5, 1.5)``, ``v ~ U(55, 65)``;
    TV gap ``x ~ U(40, 110)``, ``vx ~ U(40, 54)``, ``y ~ U(-4, 4)``, at rest laterally.

    On a road narrower than these ranges (``config.d_max`` below 1.5 or 4 m) the lateral draws
    are confined to it, ``U(-d_max, d_max)``, so that no car starts off the road; on the default
    road (``d_max = 5``) the draws are exactly the ranges above.
    """
    d_max = math.inf if config is None else config.d_max
    ev_lim, tv_lim = min(1.5, d_max), min(4.0, d_max)
    ev_d = rng.uniform(-ev_lim, ev_lim)
    ev_v = rng.uniform(55.0, 65.0)
    gap = rng.uniform(40.0, 110.0)
    tv_vx = rng.uniform(40.0, 54.0)
    tv_y = rng.uniform(-tv_lim, tv_lim)
    return {"ev_init": (0.0, ev_d, 0.0, ev_v), "tv_init": (gap, tv_vx, tv_y, 0.0)}


def _multi_blocker(rng: np.random.Generator, config: OvertakeConfig) -> dict[str, Any]:
    out = random_start(rng, config)
    out["tv_max_switches"] = int(rng.integers(1, 4))
    out["tv_reaction_delay"] = int(rng.integers(1, 6))
    return out


def _late_blocker(rng: np.random.Generator, config: OvertakeConfig) -> dict[str, Any]:
    out = random_start(rng, config)
    out["tv_block_gap"] = float(rng.uniform(10.0, 30.0))
    return out


WEAVE_AMPLITUDE = (1.0, 3.0)
"""Range [m] of the ``weaver`` preset's drawn amplitude ``A``."""
WEAVE_PERIOD = (12.0, 20.0)
"""Range [s] of its drawn period ``P``, cut at the shortest one the TV can follow (see :func:`weave_draw`)."""


def min_weave_period(amplitude: float, lateral_limit: float) -> float:
    """Shortest period [s] of a sinusoid of ``amplitude`` whose peak acceleration ``A (2 pi / P)^2``
    stays within ``lateral_limit`` [m/s^2] (the TV's ``tv_u_max[1]``); ``inf`` if none does."""
    if amplitude <= 0.0:
        return 0.0
    if lateral_limit <= 0.0:
        return math.inf
    # A hair longer than the exact bound, so that rounding never puts the product above the limit.
    return 2.0 * math.pi * math.sqrt(amplitude / lateral_limit) * (1.0 + 1e-12)


def weave_draw(rng: np.random.Generator, lateral_limit: float) -> tuple[float, float, float]:
    """Seeded ``(amplitude, period, phase)`` of a weave the TV can follow.

    A sinusoid of amplitude ``A`` and period ``P`` needs a peak lateral acceleration of
    ``A (2 pi / P)^2``, and the TV's is capped at ``lateral_limit`` (``tv_u_max[1]``), so the
    draws keep ``A (2 pi / P)^2 <= lateral_limit``: ``A ~ U(1, 3)`` m, then ``P`` uniform on
    ``[max(12, P_min(A)), 20]`` s with ``P_min`` from :func:`min_weave_period` (at the default
    limit of 0.4 m/s^2 a 3 m weave needs ``P >= 17.2`` s); the phase is ``U(0, 2 pi)``. Only a
    limit below about 0.3 m/s^2, where even 20 s cannot carry 3 m, also caps ``A``.
    """
    (a_lo, a_hi), (p_lo, p_hi) = WEAVE_AMPLITUDE, WEAVE_PERIOD
    amplitude = float(rng.uniform(a_lo, a_hi))
    # The largest amplitude the longest period carries, a hair smaller so its P_min stays below p_hi.
    a_max = max(lateral_limit, 0.0) * (p_hi / (2.0 * math.pi)) ** 2 / (1.0 + 1e-11)
    amplitude = min(amplitude, a_max)
    p_min = min(max(p_lo, min_weave_period(amplitude, lateral_limit)), p_hi)
    period = float(rng.uniform(p_min, p_hi))
    phase = float(rng.uniform(0.0, 2.0 * math.pi))
    return amplitude, period, phase


def _weaver(rng: np.random.Generator, config: OvertakeConfig) -> dict[str, Any]:
    out = random_start(rng, config)
    amplitude, period, phase = weave_draw(rng, config.tv_u_max[1])
    out.update(tv_weave_amplitude=amplitude, tv_weave_period=period, tv_weave_phase=phase)
    return out


CIRCUIT_OVERRIDES: dict[str, Any] = {
    "tv_behavior": "circuit_blocker",
    "ev_u_min": (-15.0, -0.6),
    "ev_u_max": (10.0, 0.6),
    "ev_du_max": (5.0, 0.2),
    "ev_a_lat_max": 15.0,
    "tv_a_lat_max": 11.0,
}
"""The ``circuit`` preset's car: steering to ±0.6 rad (the tightest shipped corners, ~7 m radius,
need ``atan(4 / 7) = 0.52``), 15 m/s² of grip; the TV corners on 11 m/s², so the EV is the faster
car in corners as well as on the straights."""


def circuit_names() -> tuple[str, ...]:
    """The shipped real circuits the ``circuit`` preset draws from (all of them)."""
    from gp_overtake_env import tracks  # lazy: the track data only for a circuit

    return tuple(name for name in tracks.available() if name != "straight")


def _circuit(rng: np.random.Generator, config: OvertakeConfig) -> dict[str, Any]:
    """A seeded circuit race: the circuit (unless ``config`` names one), the start on the lap, a
    gap ``U(30, 90)`` m, the TV's top speed ``U(40, 54)`` m/s, the EV's ``U(50, 60)``, both capped
    at the TV's grip-limited speed where they start (so neither starts too fast for the next
    corner), the EV's ``d ~ U(−1, 1)``, the TV's ``y`` within ±3 m of the centre line and inside
    its lateral limit, and the circuit blocker's switches (1–3) and reaction delay (1–5 steps)."""
    from gp_overtake_env.circuit import CircuitRoad

    names = circuit_names()
    track = config.track if config.on_circuit else names[int(rng.integers(len(names)))]
    road = CircuitRoad.build(
        track, config.veh_width, config.tv_a_lat_max, config.tv_a_brake, config.tv_corner_lookahead
    )  # the drawn track, not necessarily config's
    start = float(rng.uniform(0.0, road.length)) if config.track_start is None else config.track_start
    gap = float(rng.uniform(30.0, 90.0))
    tv_top = float(rng.uniform(40.0, 54.0))
    ev_v = min(float(rng.uniform(50.0, 60.0)), road.tv_speed(start))
    ev_lo, ev_hi = road.ev_limits(start)
    ev_d = min(max(float(rng.uniform(-1.0, 1.0)), ev_lo + 0.5), ev_hi - 0.5)
    tv_lim = max(min(3.0, road.tv_half_width(start + gap) - config.tv_road_margin), 0.0)
    tv_y = float(rng.uniform(-tv_lim, tv_lim))
    return {
        "track": track,
        "track_start": start,
        "ev_init": (0.0, ev_d, 0.0, ev_v),
        "tv_init": (gap, min(tv_top, road.tv_speed(start + gap)), tv_y, 0.0),
        "tv_vx_ref": tv_top,
        "tv_max_switches": int(rng.integers(1, 4)),
        "tv_reaction_delay": int(rng.integers(1, 6)),
    }


def _train(
    rng: np.random.Generator, config: OvertakeConfig, count: int = 3, mixed: bool = False
) -> dict[str, Any]:
    """A train of ``count`` blockers: the ``random`` start for the EV and the first TV (gap ``U(30, 70)``),
    the others ``U(20, 35)`` m apart at the same speed."""
    out = random_start(rng, config)
    x, vx, y, vy = out.pop("tv_init")
    gap = 30.0 + (x - 40.0) * (40.0 / 70.0)  # the drawn U(40, 110) gap, mapped to U(30, 70)
    first = {"init": (gap, vx, y, vy), **blocker_draws(rng, config, mixed)}
    out["opponents"] = opponent_train(rng, config, first, count, mixed)
    return out


def _circuit_train(
    rng: np.random.Generator, config: OvertakeConfig, count: int = 3, mixed: bool = False
) -> dict[str, Any]:
    """The ``circuit`` draw for the EV and the first TV, then a train of ``count`` circuit blockers."""
    from gp_overtake_env.circuit import CircuitRoad

    out = _circuit(rng, config)
    road = CircuitRoad.build(
        out["track"], config.veh_width, config.tv_a_lat_max, config.tv_a_brake, config.tv_corner_lookahead
    )
    first = {
        "init": out.pop("tv_init"),
        "vx_ref": out.pop("tv_vx_ref"),
        "max_switches": out.pop("tv_max_switches"),
        "reaction_delay": out.pop("tv_reaction_delay"),
    }
    with_start = config.replace(track_start=out["track_start"])
    out["opponents"] = opponent_train(rng, with_start, first, count, mixed, road)
    return out


_random = Scenario(
    "random",
    "random starts (EV ``d ~ U(−1.5, 1.5)``, ``v ~ U(55, 65)``; gap ``U(40, 110)``, TV ``vx ~ U(40, 54)``, "
    "``y ~ U(−4, 4)``) vs the paper blocker",
    {"tv_behavior": "paper_blocker"},
    random_start,
)

SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario(
        "paper",
        "the paper's exact setup: EV ``[0, 0, 0, 60]``, TV ``[80, 50, −2.5, 0]``, paper blocker; deterministic",
    ),
    "random": _random,
    "blocking": _random,
    "multi_blocker": Scenario(
        "multi_blocker",
        "random starts; switches side 1–3 times, reacting 1–5 steps late",
        {"tv_behavior": "multi_blocker"},
        _multi_blocker,
    ),
    "late_blocker": Scenario(
        "late_blocker",
        "random starts; starts blocking at a gap of 10–30 m",
        {"tv_behavior": "late_blocker"},
        _late_blocker,
    ),
    "weaver": Scenario(
        "weaver",
        "random starts; seeded sinusoidal weaving (1–3 m, 12–20 s, slow enough for the TV's lateral "
        "input limit) that ignores the EV",
        {"tv_behavior": "weaver"},
        _weaver,
    ),
    "passive": Scenario(
        "passive", "random starts; holds its line and speed", {"tv_behavior": "passive"}, random_start
    ),
    "noisy": Scenario(
        "noisy",
        "``random`` with 0.2 sensor noise on the observed TV state",
        {"tv_behavior": "paper_blocker", "sensor_noise_std": 0.2},
        random_start,
    ),
    "circuit": Scenario(
        "circuit",
        "a seeded real circuit (``config={'track': name}`` fixes it), start on the lap, gap 30–90 m, "
        "vs the circuit blocker (defends the inside into corners); the car of ``CIRCUIT_OVERRIDES``",
        CIRCUIT_OVERRIDES,
        _circuit,
    ),
    "train": Scenario(
        "train",
        "a train of 3 multi-blockers (``opponents``; ``train[opponents=2]`` for 2), 20–35 m apart at one "
        "speed, the first 30–70 m ahead",
        {"tv_behavior": "multi_blocker"},
        partial(_train, count=3),
        opponents=3,
    ),
    "mixed_traffic": Scenario(
        "mixed_traffic",
        "``train`` with each opponent's behaviour drawn (paper, multi, late blocker, weaver, passive)",
        {"tv_behavior": "multi_blocker"},
        partial(_train, count=3, mixed=True),
        opponents=3,
    ),
    "circuit_train": Scenario(
        "circuit_train",
        "``circuit`` with a train of 3 circuit blockers, 20–35 m apart (further where speeds differ)",
        CIRCUIT_OVERRIDES,
        partial(_circuit_train, count=3),
        opponents=3,
    ),
}
"""Every preset by name; ``blocking`` is the same preset as ``random``."""


SCENARIO_PARAMETERS: dict[str, str] = {
    "speed_advantage": "the EV's reference speed minus the TV's speed [m/s]: the TV starts at "
    "``ev_v_ref - speed_advantage`` (and, with ``tv_vx_ref`` unset, keeps it); the rest is drawn as the preset draws it",
    "opponents": "how many opponents (1 to 4) a traffic preset (``train``, ``mixed_traffic``, ``circuit_train``) draws",
}
"""The parameters a randomised preset takes in its name (``blocking[speed_advantage=4]``)."""


def _speed_advantage_start(
    base: Randomizer, speed_advantage: float, rng: np.random.Generator, config: OvertakeConfig
) -> dict[str, Any]:
    out = base(rng, config)  # all of the preset's draws, in its order: the same stream of numbers
    speed = config.ev_v_ref - speed_advantage
    if speed < 0.0:
        raise ConfigError(
            f"speed_advantage={speed_advantage:g} puts the TV at {speed:g} m/s (ev_v_ref {config.ev_v_ref:g}): "
            "it must leave a TV speed >= 0"
        )
    if "opponents" in out:  # every opponent of a traffic preset
        for entry in out["opponents"]:
            x, _, y, vy = entry["init"]
            entry["init"] = (x, speed, y, vy)
        return out
    x, _, y, vy = out["tv_init"]
    out["tv_init"] = (x, speed, y, vy)
    return out


def with_speed_advantage(base: Scenario, speed_advantage: float) -> Scenario:
    """``base`` with the TV's start speed ``ev_v_ref - speed_advantage`` (see :data:`SCENARIO_PARAMETERS`).

    Only for a randomised preset whose randomiser draws ``tv_init`` (all of them do); a
    ``tv_init`` set in the env's config still wins over the draw, and with it over this speed.
    """
    if base.randomizer is None:
        raise UnknownScenarioError(
            f"scenario {base.name!r} is deterministic and takes no parameters: set tv_init in the config instead"
        )
    if not math.isfinite(speed_advantage):
        raise UnknownScenarioError(f"speed_advantage must be finite, got {speed_advantage!r}")
    return replace(  # keeps the preset's opponent count (a fresh Scenario raced one: a traffic preset broke)
        base,
        name=f"{base.name}[speed_advantage={speed_advantage:g}]",
        description=f"{base.description}; TV speed ``ev_v_ref − {speed_advantage:g}``",
        randomizer=partial(_speed_advantage_start, base.randomizer, float(speed_advantage)),
    )


def with_opponent_count(base: Scenario, count: float) -> Scenario:
    """A traffic preset (one whose randomiser draws ``opponents``) racing ``count`` opponents."""
    randomizer = base.randomizer
    if not (isinstance(randomizer, partial) and "count" in randomizer.keywords):
        raise UnknownScenarioError(
            f"scenario {base.name!r} draws one opponent and takes no 'opponents' parameter"
        )
    from gp_overtake_env.traffic import MAX_OPPONENTS

    if count != int(count) or not 1 <= count <= MAX_OPPONENTS:
        raise UnknownScenarioError(
            f"opponents must be a whole number from 1 to {MAX_OPPONENTS}, got {count:g}"
        )
    keywords = {**randomizer.keywords, "count": int(count)}
    return replace(base, randomizer=partial(randomizer.func, **keywords), opponents=int(count))


def _parametrised(name: str) -> Scenario:
    """``NAME[key=value,...]`` -> the preset with those parameters; UnknownScenarioError naming the problem."""
    base_name, _, rest = name.partition("[")
    if not rest.endswith("]") or base_name not in SCENARIOS:
        valid = ", ".join(SCENARIOS)
        raise UnknownScenarioError(
            f"unknown scenario {name!r}; valid scenarios are: {valid} "
            f"(a randomised one may take parameters: NAME[{'=..., '.join(SCENARIO_PARAMETERS)}=...])"
        )
    params: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in rest[:-1].split(","))):
        key, sep, value = (s.strip() for s in item.partition("="))
        if key not in SCENARIO_PARAMETERS or not sep:
            raise UnknownScenarioError(
                f"scenario {name!r}: unknown parameter {item!r}; valid: {', '.join(SCENARIO_PARAMETERS)} (key=value)"
            )
        try:
            params[key] = float(value)
        except ValueError:
            raise UnknownScenarioError(f"scenario {name!r}: {key} must be a number, got {value!r}") from None
    scenario = SCENARIOS[base_name]
    if "opponents" in params:
        scenario = with_opponent_count(scenario, params["opponents"])
    if "speed_advantage" in params:
        scenario = with_speed_advantage(scenario, params["speed_advantage"])
    return replace(scenario, name=name)  # as asked for (``blocking``'s own preset is called ``random``)


def check_not_drawn(
    randomizer: Randomizer | None, config: OvertakeConfig, user_keys: frozenset[str], name: str
) -> None:
    """ConfigError if the preset draws ``opponents`` and every drawn opponent sets a ``tv_*`` field the
    user set flat: the draw would override it, and a key the user sets is never re-drawn. Checked
    with one draw of a throwaway generator (the preset's keys do not depend on the numbers)."""
    if randomizer is None or "opponents" in user_keys or not any(k.startswith("tv_") for k in user_keys):
        return  # nothing the draw could override: no draw
    drawn = randomizer(np.random.default_rng(0), config).get("opponents")
    if not drawn:
        return
    per_opponent = set.intersection(*(set(entry) for entry in drawn))
    overridden = sorted(k for k in (f"tv_{key}" for key in per_opponent) if k in user_keys)
    if overridden:
        raise ConfigError(
            f"scenario {name!r} draws every opponent's {', '.join(overridden)}: the flat tv_* keys are "
            "the one-opponent shortcut; set config['opponents'] to choose them"
        )


def get_scenario(name: str) -> Scenario:
    """The preset called ``name``, or a parametrised one (``blocking[speed_advantage=4]``, see the
    module doc); :class:`UnknownScenarioError` (listing the valid ones) otherwise."""
    if not isinstance(name, str):
        raise UnknownScenarioError(
            f"scenario must be a preset's name (a str), got {name!r}; valid: {', '.join(SCENARIOS)}"
        )
    if name in SCENARIOS:
        return SCENARIOS[name]
    return _parametrised(name)
