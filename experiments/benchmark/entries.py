"""Agent entries of a benchmark: a registered agent, optionally in a named variant (``gp_smpc:soft``).

``--agents gp_smpc,gp_smpc:soft,mpc:soft`` runs ``gp_smpc`` as configured (hard collision rows,
the default and the paper's rule, with the recovery of :mod:`agents.smpc.recovery` for a step
without solution) next to ``gp_smpc`` with soft rows (``soft_collision=True``: an exact-penalty
slack), and ``mpc`` with soft rows. A variant is a fixed set of options (:data:`VARIANTS`); its
entry's records are labelled ``name[variant]`` (``gp_smpc[soft]``), and a row of the report says
which collision rows it used (the record's ``collision_rows``).

* ``hard`` — ``soft_collision=False`` (the default since 0.13.0, named); ``soft`` —
  ``soft_collision=True`` (until 0.13.0 the default against one opponent on the straight road).

Both only for agents with a ``soft_collision`` option (the MPC agents ``gp_smpc``,
``smpc_fixed``, ``mpc``). Options from ``--agent-options`` keyed by the agent's name apply to all
its entries, keyed by the entry (``"gp_smpc:hard"``) to that one; an option that contradicts the
entry's variant is an error, not silently overridden.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from gp_overtake_env.errors import OvertakeError

VARIANTS: dict[str, dict[str, Any]] = {
    "hard": {"soft_collision": False},
    "soft": {"soft_collision": True},
}
"""Variant name -> the options it sets."""
SEPARATOR = ":"


class AgentEntryError(OvertakeError, ValueError):
    """A malformed agent entry, an unknown variant, or one the agent cannot take; the message says which."""


@dataclass(frozen=True)
class AgentEntry:
    """One agent of a run: registered ``name``, ``variant`` (or None) and the resolved ``options``."""

    name: str
    variant: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    """All options: the user's and the variant's."""

    @property
    def spec(self) -> str:
        """As written on the command line: ``gp_smpc:hard``."""
        return self.name if self.variant is None else f"{self.name}{SEPARATOR}{self.variant}"

    @property
    def label(self) -> str:
        """The records' label: ``gp_smpc[hard]`` (the bare name without a variant)."""
        return self.name if self.variant is None else f"{self.name}[{self.variant}]"

    def user_options(self) -> dict[str, Any]:
        """The options beyond the variant's (what ``--agent-options`` gave)."""
        fixed = VARIANTS.get(self.variant or "", {})
        return {k: v for k, v in self.options.items() if k not in fixed}


def split_entry(text: str) -> tuple[str, str | None]:
    """``"gp_smpc:hard"`` -> ``("gp_smpc", "hard")``; ``"rule"`` -> ``("rule", None)``; checks the syntax and variant."""
    text = text.strip()
    name, sep, variant = text.partition(SEPARATOR)
    if not name or (sep and not variant) or SEPARATOR in variant:
        raise AgentEntryError(
            f"bad agent entry {text!r}: write NAME or NAME{SEPARATOR}VARIANT (variants: {', '.join(VARIANTS)}), "
            f"e.g. gp_smpc{SEPARATOR}hard"
        )
    if sep and variant not in VARIANTS:
        raise AgentEntryError(
            f"unknown variant {variant!r} in agent entry {text!r}; valid variants are: "
            + ", ".join(
                f"{v} ({', '.join(f'{k}={o!r}' for k, o in opts.items())})" for v, opts in VARIANTS.items()
            )
        )
    return name, (variant if sep else None)


def _agent_option_names(name: str) -> list[str] | None:
    """The flat option names of a registered agent; None if it is not registered or does not import."""
    import agents
    from agents.base import option_names

    if name not in agents.AGENTS:
        return None
    try:
        return option_names(agents.agent_class(name).Options)
    except Exception:  # an agent whose module does not import: building it reports why
        return None


def parse_entry(text: str, options: Mapping[str, Any] | None = None) -> AgentEntry:
    """The :class:`AgentEntry` of ``text`` (``NAME`` or ``NAME:VARIANT``) with the user's ``options``.

    Raises :class:`AgentEntryError` for bad syntax, an unknown variant, a variant the agent has no
    option for (e.g. ``rule:hard``), or ``options`` that contradict the variant. An unknown agent
    name passes (the caller reports it with the registry).
    """
    name, variant = split_entry(text)
    user = dict(options or {})
    if variant is None:
        return AgentEntry(name, None, user)
    fixed = VARIANTS[variant]
    valid = _agent_option_names(name)
    missing = [k for k in fixed if valid is not None and k not in valid]
    if missing:
        raise AgentEntryError(
            f"agent entry {text!r}: agent {name!r} has no option {', '.join(missing)}, so no {variant!r} "
            "variant (it is for the MPC agents gp_smpc, smpc_fixed, mpc)"
        )
    clash = {k: user[k] for k in fixed if k in user and user[k] != fixed[k]}
    if clash:
        raise AgentEntryError(
            f"agent entry {text!r} sets {', '.join(f'{k}={fixed[k]!r}' for k in clash)}, but its options say "
            f"{', '.join(f'{k}={v!r}' for k, v in clash.items())}"
        )
    return AgentEntry(name, variant, {**user, **fixed})


def resolve_entries(
    texts: Sequence[str], agent_options: Mapping[str, Mapping[str, Any]] | None = None
) -> list[AgentEntry]:
    """The entries of ``texts``; ``agent_options`` keyed by agent name (all its entries) or by entry (that one, on top).

    Raises :class:`AgentEntryError` for a bad entry, an entry listed twice, or an ``agent_options``
    key that names no listed agent or entry.
    """
    options = dict(agent_options or {})
    entries: list[AgentEntry] = []
    for text in texts:
        name, variant = split_entry(text)
        spec = name if variant is None else f"{name}{SEPARATOR}{variant}"
        merged = {**options.get(name, {}), **(options.get(spec, {}) if spec != name else {})}
        entries.append(parse_entry(spec, merged))
    specs = [e.spec for e in entries]
    twice = sorted({s for s in specs if specs.count(s) > 1})
    if twice:
        raise AgentEntryError(f"agent entries listed more than once: {', '.join(twice)}")
    known = set(specs) | {e.name for e in entries}
    stray = [k for k in options if k not in known and SEPARATOR in k]
    if stray:
        raise AgentEntryError(f"--agent-options names entries that are not run: {', '.join(stray)}")
    return entries
