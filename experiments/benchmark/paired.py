"""Paired comparison of two agents on the same episodes: wins, losses, ties and an exact test.

Every agent of a run faces the same seeded episodes (:func:`~experiments.benchmark.families.episode_seeds`),
so two agents' records pair up by ``(family, seed)``. For a binary outcome (by default success,
``outcome == "overtaken"``) a pair is a **win** of ``a`` when ``a`` succeeds and ``b`` does not,
a **loss** when the reverse, a **tie** otherwise. Under the null hypothesis that both agents are
equally good, each discordant pair is a win or a loss with probability 1/2, so the two-sided
exact **McNemar test** is the binomial (sign) test of ``wins`` out of ``wins + losses`` at 1/2
(:func:`scipy.stats.binomtest`); without discordant pairs the p-value is 1. Pairs in which either
episode errored are left out (an error is no trial), as are episodes only one agent has.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from scipy.stats import binomtest

from experiments.benchmark.rollout import EpisodeRecord

Outcome = Callable[[EpisodeRecord], bool]


def succeeded(record: EpisodeRecord) -> bool:
    """The default outcome: the episode ended overtaken."""
    return record.outcome == "overtaken"


def is_safe(record: EpisodeRecord) -> bool:
    """Neither a collision nor an off-road exit (a time limit is safe)."""
    return record.outcome not in ("collision", "off_road")


@dataclass(frozen=True)
class PairedResult:
    """``a`` against ``b`` over ``n`` paired episodes (see the module doc)."""

    a: str
    b: str
    n: int
    wins: int
    losses: int
    ties: int
    p_value: float
    """Two-sided exact McNemar (sign) test; 1.0 without discordant pairs."""

    def text(self) -> str:
        """``W/L/T 5/1/14, p = 0.22``."""
        return f"W/L/T {self.wins}/{self.losses}/{self.ties}, p = {self.p_value:.2g}"


def mcnemar_exact(wins: int, losses: int) -> float:
    """Two-sided exact McNemar p-value of ``wins`` vs ``losses`` discordant pairs."""
    if wins < 0 or losses < 0:
        raise ValueError(f"counts must be >= 0, got wins={wins}, losses={losses}")
    discordant = wins + losses
    return 1.0 if discordant == 0 else float(binomtest(wins, discordant, 0.5).pvalue)


def paired_comparison(
    records: Iterable[EpisodeRecord], a: str, b: str, outcome: Outcome = succeeded, family: str | None = None
) -> PairedResult:
    """Agent label ``a`` vs ``b`` on the episodes both ran without error (``family``: only that one)."""
    mine: dict[str, dict[tuple[str, int], EpisodeRecord]] = {a: {}, b: {}}
    for rec in records:
        if rec.agent in mine and rec.outcome != "error" and (family is None or rec.family == family):
            mine[rec.agent][(rec.family, rec.seed)] = rec
    keys = sorted(set(mine[a]) & set(mine[b]))
    wins = losses = 0
    for key in keys:
        x, y = outcome(mine[a][key]), outcome(mine[b][key])
        wins += x and not y
        losses += y and not x
    n = len(keys)
    return PairedResult(a, b, n, wins, losses, n - wins - losses, mcnemar_exact(wins, losses))
