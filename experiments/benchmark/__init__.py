"""Benchmark of the ``Overtake-v0`` controllers: families, episode records, metrics, reports.

One job per module:

* :mod:`~experiments.benchmark.families` — the scenario families, seeded distributions of episodes;
* :mod:`~experiments.benchmark.rollout` — one episode of one agent (:func:`agents.episode.run_episode`)
  -> an :class:`EpisodeRecord`;
* :mod:`~experiments.benchmark.runner` — many episodes in parallel (process pool or Ray), with
  :mod:`~experiments.benchmark.supervisor` (timeouts, retries of dead workers),
  :mod:`~experiments.benchmark.pool` and :mod:`~experiments.benchmark.ray_backend`;
* :mod:`~experiments.benchmark.entries` — agent entries with variants (``gp_smpc:hard``: hard collision rows);
* :mod:`~experiments.benchmark.calibration` — the per-``k`` calibration table of one episode (SPEC §8,
  pure numpy), :mod:`~experiments.benchmark.calibration_report` — its tables, verdicts and figures;
* :mod:`~experiments.benchmark.metrics` — aggregation per (agent, family) with confidence intervals;
* :mod:`~experiments.benchmark.paired` — two agents on the same seeds: wins/losses/ties, exact McNemar;
* :mod:`~experiments.benchmark.study` — a fixed, resumable set of episodes for a study
  (:mod:`experiments.calibration`, :mod:`experiments.difficulty`);
* :mod:`~experiments.benchmark.store` — the output directory: ``run.json``, the ``episodes.jsonl``
  journal, resume, comparison of two runs;
* :mod:`~experiments.benchmark.report` — JSONL / CSV / Markdown tables and plots;
* :mod:`~experiments.benchmark.cli` and :mod:`~experiments.benchmark.sweep` — the command line,
  ``gp-overtake bench``.

    from experiments.benchmark import run_benchmark, write_report
    records = run_benchmark([("rule", {}), ("mpc", {})], ["blocking", "passive"], episodes=100, seed=0)
    write_report(records, "outputs/bench")
"""

from experiments.benchmark.calibration import CALIBRATION_BETAS, calibration_counts
from experiments.benchmark.entries import AgentEntry, AgentEntryError, parse_entry
from experiments.benchmark.families import (
    FAMILIES,
    Family,
    UnknownFamilyError,
    episode_seeds,
    get_family,
    register_family,
)
from experiments.benchmark.metrics import RateCI, Summary, rate_ci, summarize, wilson_interval
from experiments.benchmark.paired import PairedResult, paired_comparison
from experiments.benchmark.report import write_report
from experiments.benchmark.rollout import (
    OUTCOMES,
    TIMING_FIELDS,
    EpisodeRecord,
    RecordOutcome,
    record_episode,
)
from experiments.benchmark.runner import (
    BACKENDS,
    DEFAULT_EPISODE_TIMEOUT,
    Backend,
    Task,
    available_agents,
    run_benchmark,
)
from experiments.benchmark.store import compare_runs, read_records

__all__ = [
    "BACKENDS",
    "CALIBRATION_BETAS",
    "DEFAULT_EPISODE_TIMEOUT",
    "FAMILIES",
    "OUTCOMES",
    "TIMING_FIELDS",
    "AgentEntry",
    "AgentEntryError",
    "Backend",
    "EpisodeRecord",
    "Family",
    "PairedResult",
    "RateCI",
    "RecordOutcome",
    "Summary",
    "Task",
    "UnknownFamilyError",
    "available_agents",
    "calibration_counts",
    "compare_runs",
    "episode_seeds",
    "get_family",
    "paired_comparison",
    "parse_entry",
    "rate_ci",
    "read_records",
    "record_episode",
    "register_family",
    "run_benchmark",
    "summarize",
    "wilson_interval",
    "write_report",
]
