"""Scenario families of the benchmark: named, seeded distributions of episodes.

A family is an env scenario preset (:mod:`gp_overtake_env.scenarios`) plus optional config
overrides: ``gym.make("Overtake-v0", scenario=family.scenario, config=family.config)``. The
preset's randomiser draws each episode's start (gap, speeds, lateral offsets) and opponent
parameters from the env's seeded ``np_random``, so an episode is fully named by
``(family, seed)``: ``env.reset(seed=seed)`` and ``agent.reset(seed=seed)``.

The families are :data:`FAMILIES` (one per env scenario preset, named alike, and described by
it); the README's table of them is generated from it (``python -m experiments.readme``).

Seeds: :func:`episode_seeds` derives the episode seeds of a family from the benchmark seed with
``numpy.random.SeedSequence([seed, crc32(family name)])``: deterministic, independent between
families, the same for every agent (all agents face the same episodes), and prefix-stable
(the first 100 seeds of a 1000-episode run are those of a 100-episode run).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from gp_overtake_env.errors import OvertakeError, UnknownScenarioError
from gp_overtake_env.scenarios import SCENARIOS


class UnknownFamilyError(OvertakeError, ValueError):
    """A family name that is not in :data:`FAMILIES`; the message lists the valid ones."""


@dataclass(frozen=True)
class Family:
    """A scenario family: an env scenario preset plus config overrides."""

    name: str
    scenario: str
    config: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        if self.scenario in SCENARIOS and not self.description:
            object.__setattr__(self, "description", SCENARIOS[self.scenario].description)
        if self.scenario not in SCENARIOS:
            raise UnknownScenarioError(
                f"family {self.name!r}: unknown env scenario {self.scenario!r}; valid: {', '.join(SCENARIOS)}"
            )

    @property
    def deterministic(self) -> bool:
        """All episodes start alike (the scenario has no randomiser)."""
        return SCENARIOS[self.scenario].deterministic

    def make_env(self, **kwargs: Any) -> gym.Env:
        """``gym.make("Overtake-v0", scenario=..., config=...)`` for this family."""
        import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

        return gym.make("Overtake-v0", scenario=self.scenario, config=dict(self.config), **kwargs)


FAMILIES: dict[str, Family] = {}


def register_family(family: Family) -> Family:
    """Add (or replace) a family in :data:`FAMILIES`."""
    FAMILIES[family.name] = family
    return family


DEFAULT_FAMILIES = ("paper", "blocking", "multi_blocker", "late_blocker", "weaver", "passive", "noisy")
"""The benchmark's families: the env's scenario presets (``random`` is an alias of ``blocking``)."""
for _name in DEFAULT_FAMILIES:
    register_family(Family(_name, _name))


def family_table() -> str:
    """The Markdown table of :data:`FAMILIES` (the README's)."""
    lines = ["| family | env scenario | config overrides | episodes |", "|---|---|---|---|"]
    for family in FAMILIES.values():
        overrides = ", ".join(f"`{k}={v!r}`" for k, v in family.config.items()) or "–"
        kind = "one deterministic episode" if family.deterministic else "seeded draws"
        text = family.description.replace("``", "`")  # reST literals to Markdown
        lines.append(f"| `{family.name}` | `{family.scenario}` | {overrides} | {kind}: {text} |")
    return "\n".join(lines) + "\n"


def get_family(name: str | Family) -> Family:
    """The family called ``name`` (a :class:`Family` passes through)."""
    if isinstance(name, Family):
        return name
    try:
        return FAMILIES[name]
    except KeyError:
        raise UnknownFamilyError(
            f"unknown family {name!r}; valid families are: {', '.join(FAMILIES)}"
        ) from None


def episode_seeds(seed: int, family: str | Family, episodes: int) -> list[int]:
    """The ``episodes`` episode seeds of ``family`` for benchmark seed ``seed`` (see the module doc)."""
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    name = get_family(family).name
    if episodes == 0:
        return []
    sequence = np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])
    return [int(s) for s in sequence.generate_state(episodes, dtype=np.uint32)]
