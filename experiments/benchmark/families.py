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

import json
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from gp_overtake_env.errors import OvertakeError, UnknownScenarioError
from gp_overtake_env.scenarios import get_scenario


class UnknownFamilyError(OvertakeError, ValueError):
    """A family name that is not in :data:`FAMILIES`; the message lists the valid ones."""


@dataclass(frozen=True)
class Family:
    """A scenario family: an env scenario preset (possibly parametrised, ``blocking[speed_advantage=4]``)
    plus config overrides."""

    name: str
    scenario: str
    config: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    seeds_from: str | None = None
    """The family name its episode seeds derive from (default: its own, :func:`episode_seeds`).
    Families that share it face the same seeds: with a parametrised preset, the same starts but
    for the parameter (common random numbers along a sweep)."""
    max_episode_steps: int | None = None
    """The episode's step limit (default: the registered one, 150)."""

    def __post_init__(self) -> None:
        try:
            scenario = get_scenario(self.scenario)
        except UnknownScenarioError as exc:
            raise UnknownScenarioError(f"family {self.name!r}: {exc}") from None
        if not self.description:
            object.__setattr__(self, "description", scenario.description)
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(
                f"family {self.name!r}: max_episode_steps must be >= 1, got {self.max_episode_steps}"
            )

    @property
    def deterministic(self) -> bool:
        """All episodes start alike (the scenario has no randomiser)."""
        return get_scenario(self.scenario).deterministic

    def key(self) -> str:
        """A canonical string of everything that makes the family's episodes (cache key)."""
        return json.dumps(
            [self.name, self.scenario, dict(self.config), self.max_episode_steps],
            sort_keys=True,
            default=repr,
        )

    def make_env(self, **kwargs: Any) -> gym.Env:
        """``gym.make("Overtake-v0", scenario=..., config=...)`` for this family."""
        import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

        if self.max_episode_steps is not None:
            kwargs.setdefault("max_episode_steps", self.max_episode_steps)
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


CIRCUIT_STEPS = 300
"""Step limit of the circuit families (60 s: corners slow the overtake down)."""
CIRCUIT_TRACKS = ("Monza", "Spa", "Silverstone", "Shanghai", "Melbourne", "Norisring")
"""Real circuits with a family of their own: fast (Monza, Spa, Silverstone), the two tightest
hairpins of the data (Shanghai 6.4 m, Melbourne 6.8 m) and the shortest lap (Norisring)."""
PROCEDURAL_SEEDS = (1, 2)
"""Procedural circuits with a family of their own (``procedural:SEED``)."""
CIRCUIT_FAMILIES = (
    "circuit",
    *(f"circuit_{name.lower()}" for name in CIRCUIT_TRACKS),
    *(f"circuit_proc{seed}" for seed in PROCEDURAL_SEEDS),
)
"""The circuit families (SPEC §9): ``circuit`` draws one of the 25 shipped circuits per episode,
the others fix one; every one races the circuit blocker from a seeded start on the lap."""
register_family(Family("circuit", "circuit", max_episode_steps=CIRCUIT_STEPS))
for _track in CIRCUIT_TRACKS:
    register_family(
        Family(f"circuit_{_track.lower()}", "circuit", {"track": _track}, max_episode_steps=CIRCUIT_STEPS)
    )
for _seed in PROCEDURAL_SEEDS:
    register_family(
        Family(
            f"circuit_proc{_seed}",
            "circuit",
            {"track": f"procedural:{_seed}"},
            description=f"the seeded procedural circuit `procedural:{_seed}` (straights, arcs, chicanes), "
            "start on the lap, gap 30–90 m, vs the circuit blocker",
            max_episode_steps=CIRCUIT_STEPS,
        )
    )

CIRCUIT_OPPONENTS = ("paper_blocker", "multi_blocker", "late_blocker", "weaver", "passive")
"""The straight road's opponents raced on circuits: family ``circuit_vs_<behaviour>`` is ``circuit``
(its seeds, so its tracks and starts) with the TV's behaviour swapped for that one. The circuit
families race only the circuit blocker, which every circuit change was traced on."""
for _behavior in CIRCUIT_OPPONENTS:
    register_family(
        Family(
            f"circuit_vs_{_behavior}",
            "circuit",
            {"tv_behavior": _behavior},
            description=f"``circuit``'s tracks and starts (its seeds), the TV a `{_behavior}` instead of the circuit blocker",
            seeds_from="circuit",
            max_episode_steps=CIRCUIT_STEPS,
        )
    )


TRAFFIC_STEPS = 300
"""Step limit of the traffic families (60 s: three blockers take a while to pass)."""
TRAFFIC_FAMILIES = ("train", "mixed_traffic", "circuit_train")
"""The traffic families (SPEC §10): a train of three opponents, on the straight road or a circuit."""
for _name in TRAFFIC_FAMILIES:
    register_family(Family(_name, _name, max_episode_steps=TRAFFIC_STEPS))


register_family(
    Family(
        "learned_defender",
        "blocking",
        {"tv_behavior": "learned_defender"},
        description="``blocking`` starts vs the shipped defender trained with PPO against ``rule`` and ``mpc`` "
        "(``gp_overtake_env/opponent_models/learned_defender.json``)",
    )
)
"""The trained defender's family (SPEC §10; needs stable-baselines3)."""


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
    """The ``episodes`` episode seeds of ``family`` for benchmark seed ``seed`` (see the module doc;
    a family with :attr:`~Family.seeds_from` gets the seeds of that name)."""
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    fam = get_family(family)
    name = fam.seeds_from or fam.name
    if episodes == 0:
        return []
    sequence = np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])
    return [int(s) for s in sequence.generate_state(episodes, dtype=np.uint32)]
