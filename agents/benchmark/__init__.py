"""Benchmark of the ``Overtake-v0`` controllers (SPEC §7): families, rollouts, metrics, reports.

One job per module:

* :mod:`~agents.benchmark.families` — the scenario families, seeded distributions of episodes;
* :mod:`~agents.benchmark.rollout` — one episode of one agent -> an :class:`EpisodeRecord`;
* :mod:`~agents.benchmark.runner` — many episodes in parallel (process pool or Ray);
* :mod:`~agents.benchmark.metrics` — aggregation per (agent, family) with confidence intervals;
* :mod:`~agents.benchmark.report` — CSV / JSON / Markdown tables and plots.

    from agents.benchmark import run_benchmark, summarize, write_report
    records = run_benchmark([("rule", {}), ("mpc", {})], ["blocking", "passive"], episodes=100, seed=0)
    write_report(records, "outputs/bench")

The command line is ``scripts/benchmark.py`` (``make bench``).
"""

from agents.benchmark.families import FAMILIES, Family, episode_seeds, get_family, register_family
from agents.benchmark.metrics import RateCI, Summary, rate_ci, summarize, wilson_interval
from agents.benchmark.report import write_report
from agents.benchmark.rollout import OUTCOMES, TIMING_FIELDS, EpisodeRecord, run_episode
from agents.benchmark.runner import available_agents, run_benchmark

__all__ = [
    "FAMILIES",
    "OUTCOMES",
    "TIMING_FIELDS",
    "EpisodeRecord",
    "Family",
    "RateCI",
    "Summary",
    "available_agents",
    "episode_seeds",
    "get_family",
    "rate_ci",
    "register_family",
    "run_benchmark",
    "run_episode",
    "summarize",
    "wilson_interval",
    "write_report",
]
