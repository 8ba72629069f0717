"""``gp-overtake compare BASE CANDIDATE``: two benchmark runs of the same episodes, episode by episode.

Most changes to a controller are judged this way: the same agents, families and benchmark seed run
twice, once with the change (an agent option, or another checkout), and the question is what it
changed. Episodes are chaotic — a change moves single episodes both ways — so a total alone says
little; this pairs the two runs' records by ``(agent, family, seed)`` and reports, per agent:

* the outcome counts of each run (``overtaken / collision / off_road / timeout``), the episodes run
  step for step alike (same outcome and number of steps), and every episode whose outcome changed;
* two exact McNemar (sign) tests (:mod:`experiments.benchmark.paired`) of the candidate against
  the base: **safe** (neither a collision nor an off-road exit) and **overtaken**;
* the mean time to overtake over the episodes both overtook, and the episodes with a planned
  violation or a near miss in each run.

    gp-overtake compare outputs/bench_base outputs/bench_candidate
    gp-overtake compare base/ cand/ --agents gp_smpc --markdown   # a Markdown table
    gp-overtake compare run/ run/ --versus mpc                    # every agent of one run vs mpc

The runs are read with :func:`~experiments.benchmark.store.read_records` (errors are no trials and
are left out of the pairs); an agent label in only one run, or no common episode, is an error.
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from experiments.benchmark.paired import PairedResult, is_safe, paired_comparison
from experiments.benchmark.rollout import OUTCOMES, EpisodeRecord
from experiments.benchmark.store import read_records

SHOWN_OUTCOMES = tuple(o for o in OUTCOMES if o != "error")
"""The outcomes counted per run (an error is no trial)."""
CANDIDATE, BASE = "candidate", "base"
"""The labels of the two sides while a pair is tested."""


@dataclass(frozen=True)
class RunComparison:
    """One agent's records in the base and the candidate run, paired (see the module doc)."""

    agent: str
    n: int
    base: Counter[str]
    candidate: Counter[str]
    alike: int
    """Pairs with the same outcome and the same number of steps."""
    changed: tuple[tuple[str, int, str, str], ...]
    """``(family, seed, base outcome, candidate outcome)`` of every pair whose outcome differs."""
    safe: PairedResult
    overtaken: PairedResult
    tto: tuple[float, float] | None
    """Mean time to overtake [s], base and candidate, over the pairs both overtook."""
    planned_violations: tuple[int, int]
    near_misses: tuple[int, int]


def compare_runs(
    base: Sequence[EpisodeRecord],
    candidate: Sequence[EpisodeRecord],
    agents: Sequence[str] | None = None,
    versus: str | None = None,
) -> list[RunComparison]:
    """Pair the two runs' records per agent label (``agents``: those only; default every label of
    both). ``versus``: pair each agent of the candidate run with *that* agent of the base run instead
    (the same run twice compares agents: ``versus="mpc"``, ``agents=["gp_smpc"]``)."""
    base_agents = {r.agent for r in base}
    cand_agents = {r.agent for r in candidate}
    if versus is not None:
        chosen = list(agents) if agents else sorted(cand_agents - {versus})
        missing = [a for a in chosen if a not in cand_agents] + (
            [versus] if versus not in base_agents else []
        )
        pairs = [(versus, a) for a in chosen]
    else:
        chosen = list(agents) if agents else sorted(base_agents & cand_agents)
        missing = [a for a in chosen if a not in base_agents or a not in cand_agents]
        pairs = [(a, a) for a in chosen]
    if not chosen:  # (an empty list named as missing read "agents [] are not in the runs")
        raise ValueError(
            f"the runs have no agent in common (base: {sorted(base_agents)}, candidate: "
            f"{sorted(cand_agents)}); pick one with --versus"
        )
    if missing:
        raise ValueError(
            f"agents {missing} are not in the runs (base: {sorted(base_agents)}, "
            f"candidate: {sorted(cand_agents)})"
        )
    out = []
    for base_agent, agent in pairs:
        mine = {(r.family, r.seed): r for r in base if r.agent == base_agent and r.outcome != "error"}
        theirs = {(r.family, r.seed): r for r in candidate if r.agent == agent and r.outcome != "error"}
        keys = sorted(set(mine) & set(theirs))
        if not keys:
            raise ValueError(f"agent {agent!r}: no episode (family, seed) ran without error in both runs")
        a, b = [mine[k] for k in keys], [theirs[k] for k in keys]
        pooled = [*(replace(r, agent=CANDIDATE) for r in b), *(replace(r, agent=BASE) for r in a)]
        both = [
            (x.time_to_overtake, y.time_to_overtake)
            for x, y in zip(a, b, strict=True)
            if x.time_to_overtake is not None and y.time_to_overtake is not None
        ]
        out.append(
            RunComparison(
                agent=agent if agent == base_agent else f"{agent} vs {base_agent}", n=len(keys), base=Counter(r.outcome for r in a), candidate=Counter(r.outcome for r in b),
                alike=sum(x.outcome == y.outcome and x.steps == y.steps for x, y in zip(a, b, strict=True)),
                changed=tuple(
                    (x.family, x.seed, x.outcome, y.outcome) for x, y in zip(a, b, strict=True) if x.outcome != y.outcome
                ),
                safe=paired_comparison(pooled, CANDIDATE, BASE, outcome=is_safe),
                overtaken=paired_comparison(pooled, CANDIDATE, BASE),
                tto=(sum(x for x, _ in both) / len(both), sum(y for _, y in both) / len(both)) if both else None,
                planned_violations=(sum(r.planned_violation for r in a), sum(r.planned_violation for r in b)),
                near_misses=(sum(r.near_miss for r in a), sum(r.near_miss for r in b)),
            )
        )  # fmt: skip
    return out


def _counts(counts: Counter[str]) -> str:
    return " / ".join(str(counts.get(o, 0)) for o in SHOWN_OUTCOMES)


def comparison_text(comparisons: Sequence[RunComparison]) -> str:
    """The report of :func:`compare_runs`, plain text."""
    lines = []
    for c in comparisons:
        tto = "–" if c.tto is None else f"{c.tto[0]:.2f} -> {c.tto[1]:.2f} s"
        lines += [
            f"{c.agent}: {c.n} paired episodes, {c.alike} step for step alike",
            f"  {' / '.join(SHOWN_OUTCOMES)}: {_counts(c.base)} -> {_counts(c.candidate)}",
            f"  safe (no collision, no off-road), candidate vs base: {c.safe.text()}",
            f"  overtaken, candidate vs base: {c.overtaken.text()}",
            f"  time to overtake (both overtook): {tto}; planned violations {c.planned_violations[0]} -> "
            f"{c.planned_violations[1]}; near misses {c.near_misses[0]} -> {c.near_misses[1]}",
        ]
        lines += [f"  changed: {family} {seed}: {a} -> {b}" for family, seed, a, b in c.changed]
    return "\n".join(lines)


def comparison_markdown(comparisons: Sequence[RunComparison]) -> str:
    """One row per agent (the README's tables of options tried)."""
    header = (
        "| agent | n | overtaken / collision / off-road / time limit | safe W/L/T (p) | overtaken W/L/T (p) "
        "| time to overtake [s] | planned violations |"
    )
    rows = [header, "|---|---|---|---|---|---|---|"]
    for c in comparisons:
        tto = "–" if c.tto is None else f"{c.tto[0]:.2f} → {c.tto[1]:.2f}"
        rows.append(
            f"| `{c.agent}` | {c.n} | {_counts(c.base)} → {_counts(c.candidate)} "
            f"| {c.safe.wins}/{c.safe.losses}/{c.safe.ties} ({c.safe.p_value:.2g}) "
            f"| {c.overtaken.wins}/{c.overtaken.losses}/{c.overtaken.ties} ({c.overtaken.p_value:.2g}) "
            f"| {tto} | {c.planned_violations[0]} → {c.planned_violations[1]} |"
        )
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """``gp-overtake compare``; the exit status (2 for runs that cannot be paired)."""
    parser = argparse.ArgumentParser(
        prog=prog, description="Two benchmark runs of the same episodes, compared episode by episode.",
        epilog="Pairs the records by (agent, family, seed); see experiments/benchmark/compare.py.",
    )  # fmt: skip
    parser.add_argument("base", type=Path, help="the base run's output directory (gp-overtake bench --out)")
    parser.add_argument("candidate", type=Path, help="the candidate run's output directory")
    parser.add_argument(
        "--agents", default=None, help="comma-separated agent labels (default: those in both)"
    )
    parser.add_argument(
        "--versus", default=None, metavar="AGENT",
        help="pair each agent of CANDIDATE with this agent of BASE (BASE = CANDIDATE compares agents of one run)",
    )  # fmt: skip
    parser.add_argument("--markdown", action="store_true", help="one Markdown table row per agent")
    args = parser.parse_args(argv)
    runs = []
    for path in (args.base, args.candidate):
        records = read_records(path) if path.is_dir() else []
        if not records:
            parser.exit(2, f"{parser.prog}: error: no benchmark records in {path}\n")
        runs.append(records)
    try:
        comparisons = compare_runs(
            runs[0], runs[1], args.agents.split(",") if args.agents else None, args.versus
        )
    except ValueError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    print(comparison_markdown(comparisons) if args.markdown else comparison_text(comparisons))
    return 0
