"""Named scenario presets: a base configuration plus an optional seeded randomiser.

``gym.make("Overtake-v0", scenario=NAME, config={...})``. At each ``reset`` a randomised
preset draws the fields it varies from the env's ``np_random``; a field that the user set
explicitly in ``config`` is never re-drawn (the user's value wins).

===================  ====================================================================
scenario             what it is
===================  ====================================================================
``paper``            The paper's exact setup (``results.tex``); deterministic.
``random``           Seeded starts around the paper (gap, speeds, lateral offsets) against
                     the paper blocker. ``blocking`` is the same preset.
``multi_blocker``    Random starts; a blocker that may switch side 1-3 times, reaction
                     delay 1-5 steps.
``late_blocker``     Random starts; starts blocking at a gap of 10-30 m.
``weaver``           Random starts; seeded sinusoidal weaving (amplitude 1-3 m, period
                     12-20 s) that ignores the EV.
``passive``          Random starts; the TV holds its line and speed.
``noisy``            ``random`` with 0.2 (SI units) sensor noise on the observed TV state.
===================  ====================================================================

Random starts: EV ``d ~ U(-1.5, 1.5)``, ``v ~ U(55, 65)``; TV gap ``x ~ U(40, 110)``,
``vx ~ U(40, 54)``, ``y ~ U(-4, 4)``, at rest laterally.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Randomizer = Callable[[np.random.Generator], dict[str, Any]]


@dataclass(frozen=True)
class Scenario:
    """A preset: fixed config overrides and an optional randomiser of further fields."""

    name: str
    description: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    randomizer: Randomizer | None = None

    @property
    def deterministic(self) -> bool:
        return self.randomizer is None


def random_start(rng: np.random.Generator) -> dict[str, Any]:
    """Seeded initial states around the paper's (see module docstring)."""
    ev_d = rng.uniform(-1.5, 1.5)
    ev_v = rng.uniform(55.0, 65.0)
    gap = rng.uniform(40.0, 110.0)
    tv_vx = rng.uniform(40.0, 54.0)
    tv_y = rng.uniform(-4.0, 4.0)
    return {"ev_init": (0.0, ev_d, 0.0, ev_v), "tv_init": (gap, tv_vx, tv_y, 0.0)}


def _multi_blocker(rng: np.random.Generator) -> dict[str, Any]:
    out = random_start(rng)
    out["tv_max_switches"] = int(rng.integers(1, 4))
    out["tv_reaction_delay"] = int(rng.integers(1, 6))
    return out


def _late_blocker(rng: np.random.Generator) -> dict[str, Any]:
    out = random_start(rng)
    out["tv_block_gap"] = float(rng.uniform(10.0, 30.0))
    return out


def _weaver(rng: np.random.Generator) -> dict[str, Any]:
    out = random_start(rng)
    # The TV's lateral acceleration is capped at 0.4 m/s^2: a sinusoid of amplitude A and
    # period P needs A (2 pi / P)^2 of it, so these stay followable (A <= 3 m needs P >= 17 s).
    out["tv_weave_amplitude"] = float(rng.uniform(1.0, 3.0))
    out["tv_weave_period"] = float(rng.uniform(12.0, 20.0))
    out["tv_weave_phase"] = float(rng.uniform(0.0, 2.0 * math.pi))
    return out


_random = Scenario(
    "random",
    "Seeded starts around the paper against the paper blocker.",
    {"tv_behavior": "paper_blocker"},
    random_start,
)

SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario("paper", "The paper's exact, deterministic setup."),
    "random": _random,
    "blocking": _random,
    "multi_blocker": Scenario(
        "multi_blocker",
        "Random starts; switches side up to 1-3 times with a delay.",
        {"tv_behavior": "multi_blocker"},
        _multi_blocker,
    ),
    "late_blocker": Scenario(
        "late_blocker",
        "Random starts; blocks only below a gap of 10-30 m.",
        {"tv_behavior": "late_blocker"},
        _late_blocker,
    ),
    "weaver": Scenario(
        "weaver", "Random starts; seeded sinusoidal weaving.", {"tv_behavior": "weaver"}, _weaver
    ),
    "passive": Scenario(
        "passive", "Random starts; holds its line and speed.", {"tv_behavior": "passive"}, random_start
    ),
    "noisy": Scenario(
        "noisy",
        "Random paper-blocker starts with 0.2 sensor noise on the TV state.",
        {"tv_behavior": "paper_blocker", "sensor_noise_std": 0.2},
        random_start,
    ),
}


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; valid scenarios are: {', '.join(SCENARIOS)}") from None
