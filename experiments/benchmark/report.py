"""Benchmark output: the episodes (JSONL, CSV), their timings apart, ``summary.md``/``.json`` and plots.

:func:`write_report` writes to a directory:

* ``episodes.jsonl`` / ``timings.jsonl`` — the records without / only with their timing fields,
  sorted (:mod:`experiments.benchmark.store`, which also appends to them during a run);
* ``episodes.csv`` — one row per episode, a column per :class:`EpisodeRecord` field except the
  timings (:data:`CSV_COLUMNS`; ``coverage`` as ``"c1/t1 c2/t2 ..."`` per horizon step,
  ``agent_options``, ``calibration`` and ``calibration_ahead`` as JSON): identical between two runs of the same parameters;
* ``timings.csv`` — ``agent, family, seed`` and the timing fields (:data:`TIMING_COLUMNS`);
* ``summary.md`` — a Markdown table per family (agents as rows) with the metrics of
  :mod:`experiments.benchmark.metrics`, and
  one over all families; ``summary.json`` — the same numbers (and ``meta``) as JSON;
* ``rates.png`` — success and collision rate per family and agent with their 95 % intervals;
* ``step_time.png`` — the per-episode median controller step time per agent (box plot, log y);
* ``coverage.png`` — empirical coverage of the predicted ``beta``-ellipse per horizon step vs ``beta``;
* ``calibration.csv`` (always), ``calibration.png`` and ``calibration_z.png`` — the per-family,
  per-``k`` calibration of SPEC §8 (:mod:`experiments.benchmark.calibration_report`), whose
  table and verdicts also close ``summary.md``; ``calibration_ahead.csv`` — the same over the opponents
  not yet passed, where that differs (several opponents).

Without plots, plots left by an earlier write are removed (none of another run's survives).
Plain Python ``csv``/``json`` and matplotlib's object API (Agg canvas, no pyplot state).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from experiments.benchmark.calibration_report import (
    calibration_markdown,
    not_yet_passed,
    overview_markdown,
    plot_calibration,
    plot_rms_z,
    write_calibration_csv,
)
from experiments.benchmark.metrics import RateCI, Summary, summarize
from experiments.benchmark.rollout import RECORD_FIELDS, TIMING_FIELDS, EpisodeRecord
from experiments.benchmark.store import PLOTS, read_records, sort_records, write_journals

__all__ = [
    "CSV_COLUMNS", "PLOTS", "TIMING_COLUMNS", "markdown_table", "read_records", "summary_markdown",
    "summary_row", "write_episodes_csv", "write_report", "write_timings_csv",
]  # fmt: skip

CSV_COLUMNS = tuple(f for f in RECORD_FIELDS if f not in TIMING_FIELDS)
"""The columns of ``episodes.csv``: the fields of :class:`EpisodeRecord` but the timings, in order."""
TIMING_COLUMNS = ("agent", "family", "seed", *TIMING_FIELDS)
"""The columns of ``timings.csv``."""


# --- episodes --------------------------------------------------------------------------------
def _cell(name: str, value: Any) -> str:
    if value is None:
        return ""
    if name == "coverage":
        return " ".join(f"{c}/{t}" for c, t in value)
    if name in ("agent_options", "calibration", "calibration_ahead"):
        return json.dumps(value, sort_keys=True, default=repr)
    return repr(value) if isinstance(value, float) else str(value)


def _write_csv(records: Sequence[EpisodeRecord], path: str | Path, columns: Sequence[str]) -> Path:
    path = Path(path)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for rec in records:
            data = rec.to_dict()
            writer.writerow([_cell(c, data.get(c)) for c in columns])
    return path


def write_episodes_csv(records: Sequence[EpisodeRecord], path: str | Path) -> Path:
    return _write_csv(records, path, CSV_COLUMNS)


def write_timings_csv(records: Sequence[EpisodeRecord], path: str | Path) -> Path:
    return _write_csv(records, path, TIMING_COLUMNS)


# --- summary table ---------------------------------------------------------------------------
def _num(value: float | None, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def _pair(a: float | None, b: float | None, digits: int = 2) -> str:
    return f"{_num(a, digits)} / {_num(b, digits)}"


SUMMARY_HEADER = (
    "agent", "n", "episodes", "success", "collision", "near miss", "planned viol.", "off-road",
    "timeout", "errors", "TTO mean / med [s]",
    "min clear. [m]", "rows", "fallback /step (eps.)", "QP fail /step (eps.)", "CC viol. (1-β)", "mean \\|Δa\\|",
    "mean \\|Δδ\\|", "step ms med / p95", "GP / QP ms",
)  # fmt: skip


def _per_step(rate: float | None, episodes: RateCI) -> str:
    """``0.012 (3/20)``: events per step and the episodes with at least one."""
    return f"{_num(rate, 3)} ({episodes.fraction()})"


def summary_row(s: Summary) -> list[str]:
    if s.violation is not None and s.violation.rate is not None:
        nominal = f" ({100 * s.nominal_violation:.1f}%)" if s.nominal_violation is not None else ""
        violation = f"{100 * s.violation.rate:.1f}%{nominal}"
    else:
        violation = "–"
    return [
        s.agent, str(s.n), str(s.episodes), s.success.percent(), s.collision.with_upper(),
        s.near_miss.with_upper(), s.planned_violation.with_upper(), s.off_road.with_upper(),
        s.timeout.percent(), str(s.errors), _pair(s.time_to_overtake_mean, s.time_to_overtake_median, 1),
        _num(s.min_clearance), s.collision_rows or "–", _per_step(s.fallbacks_per_step, s.fallback_episodes),
        _per_step(s.qp_failures_per_step, s.qp_failure_episodes), violation,
        _num(s.mean_abs_da), _num(s.mean_abs_ddelta, 4), _pair(s.act_ms_median, s.act_ms_p95, 3),
        _pair(s.gp_ms_median, s.qp_ms_median, 3),
    ]  # fmt: skip


def markdown_table(rows: Sequence[Sequence[str]], header: Sequence[str] = SUMMARY_HEADER) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def summary_markdown(summaries: Sequence[Summary], meta: Mapping[str, Any] | None = None) -> str:
    """The Markdown report: a table per family, one over all families, notes and errors."""
    out = ["# Benchmark summary", ""]
    if meta:
        out += [", ".join(f"{k}: `{v}`" for k, v in meta.items()), ""]
    families = []
    for s in summaries:
        if s.family not in families:
            families.append(s.family)
    for family in families:
        out += [
            f"## {family}",
            "",
            markdown_table([summary_row(s) for s in summaries if s.family == family]),
            "",
        ]
    out += [
        "Rates over the n distinct trials with 95 % intervals (Wilson; 0 of n: rule of three, ≤ 3/n). "
        "errors (the agent raised, the episode ran over --episode-timeout, or its worker died twice) are "
        "not trials: counted apart, never as failures. On a deterministic family (paper) episodes whose "
        "records are identical apart from the seed are one trial; episodes: all records. "
        "collision / near miss / planned viol. / off-road: k/n (≤ 95 % upper bound); a near miss is a "
        "true body clearance below 0.25 m without a collision, a planned violation an episode in which a "
        "solved QP needed collision-row slack above 0.05 m. TTO: time to overtake over the successes. "
        "min clear.: least body clearance over all episodes. rows: the MPC's collision rows, hard (the "
        "default, the paper's rule: a step whose QP has no solution is recovered — fall in behind, else the "
        "plan of least violation, counted — before the fallback chain) or soft (`soft_collision=True`, an "
        "exact-penalty slack), – for agents without. fallback / QP fail: per step, and in brackets "
        "the episodes with at least one. CC viol.: empirical rate at which the true "
        "TV position left the agent's own β-ellipse, pooled over all steps and the horizon (nominal 1-β in "
        "brackets); the per-k calibration of SPEC §8 is below. Step time: median of per-episode medians / "
        "median of per-episode p95 of `agent.act`.",
        "",
    ]
    calibration = calibration_markdown(summaries)
    if calibration:
        out += [calibration, ""]
    ahead = not_yet_passed(summaries)
    if ahead:
        out += [
            "## Calibration, opponents not yet passed",
            "",
            "The per-k calibration above counted over the predictions made while their opponent was still "
            "ahead of the EV (`s - x < veh_length`): the opponents a plan must clear. A passed opponent is "
            "still predicted, and brakes behind the EV to keep its distance (`calibration_ahead.csv`).",
            "",
            overview_markdown(ahead),
            "",
        ]
    errors = [s for s in summaries if s.error_messages and s.family != "all"]
    if errors:
        out += ["## Errors", ""]
        for s in errors:
            for msg in s.error_messages:
                out.append(f"- `{s.agent}` / `{s.family}` ({s.errors}): {msg}")
        out.append("")
    return "\n".join(out)


# --- plots -----------------------------------------------------------------------------------
def _figure(width: float, height: float, rows: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def _order(summaries: Sequence[Summary]) -> tuple[list[str], list[str]]:
    agents, families = [], []
    for s in summaries:
        if s.agent not in agents:
            agents.append(s.agent)
        if s.family not in families and s.family != "all":
            families.append(s.family)
    return agents, families


def plot_rates(summaries: Sequence[Summary], path: str | Path) -> Path:
    agents, families = _order(summaries)
    table = {(s.agent, s.family): s for s in summaries}
    fig, axes = _figure(max(6.0, 1.2 * len(families) * max(len(agents), 1) * 0.45 + 2), 6.0, rows=2)
    width = 0.8 / max(len(agents), 1)
    for ax, metric, title in zip(
        axes, ("success", "collision"), ("success rate", "collision rate"), strict=True
    ):
        for i, agent in enumerate(agents):
            xs, ys, lo, hi = [], [], [], []
            for j, family in enumerate(families):
                s = table.get((agent, family))
                rate = getattr(s, metric) if s is not None else None
                if rate is None or rate.rate is None:
                    continue
                xs.append(j - 0.4 + width * (i + 0.5))
                ys.append(rate.rate)
                lo.append(rate.rate - rate.lo)
                hi.append(rate.hi - rate.rate)
            ax.bar(xs, ys, width=width * 0.95, yerr=[lo, hi], capsize=2, label=agent)
        ax.set_xticks(range(len(families)), families)
        ax.set_ylim(0.0, 1.05)
        ax.set_ylabel(title)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncols=min(len(agents), 6), fontsize="small")
    axes[1].set_xlabel("family (error bars: 95 % intervals; Wilson, 0 or n events: rule of three)")
    fig.savefig(path, dpi=110)
    return Path(path)


def plot_step_time(
    records: Sequence[EpisodeRecord], path: str | Path, order: Sequence[str] | None = None
) -> Path:
    agents: list[str] = list(order or [])
    for r in records:
        if r.agent not in agents:
            agents.append(r.agent)
    data = [[r.act_ms_median for r in records if r.agent == a and r.act_ms_median] for a in agents]
    fig, (ax,) = _figure(max(5.0, 1.0 * len(agents) + 2), 4.0)
    keep = [(a, d) for a, d in zip(agents, data, strict=True) if d]
    if keep:
        ax.boxplot([d for _, d in keep], tick_labels=[a for a, _ in keep], showfliers=True)
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no timings", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("controller step time [ms] (per-episode median)")
    ax.grid(axis="y", which="both", alpha=0.3)
    fig.savefig(path, dpi=110)
    return Path(path)


def _pooled_counts(per_k: Sequence[Sequence[Sequence[int]]]) -> list[list[int]]:
    counts: list[list[int]] = []
    for rows in per_k:
        for k, (c, t) in enumerate(rows):
            while len(counts) <= k:
                counts.append([0, 0])
            counts[k][0] += c
            counts[k][1] += t
    return counts


def plot_coverage(summaries: Sequence[Summary], path: str | Path) -> Path:
    fig, (ax,) = _figure(6.5, 4.0)
    curves: list[tuple[str, list[list[int]], float | None]] = [
        (s.agent, s.coverage_per_k, s.beta) for s in summaries if s.family == "all" and s.coverage_per_k
    ]
    if not curves:  # no pooled rows given: pool per agent here
        for a in _order(summaries)[0]:
            rows = [s for s in summaries if s.agent == a and s.coverage_per_k]
            if rows:
                curves.append((a, _pooled_counts([s.coverage_per_k for s in rows]), rows[0].beta))
    betas: set[float] = set()
    for agent, counts, beta in curves:
        ks = [k + 1 for k, (_, t) in enumerate(counts) if t > 0]
        cov = [c / t for c, t in counts if t > 0]
        ax.plot(ks, cov, marker="o", label=agent)
        if beta is not None:
            betas.add(beta)
    for beta in sorted(betas):
        ax.axhline(beta, color="gray", linestyle="--", linewidth=1.0, label=f"β = {beta:g}")
    if not curves:
        ax.text(0.5, 0.5, "no agent with stochastic TV predictions", ha="center", va="center",
                transform=ax.transAxes)  # fmt: skip
    else:
        ax.legend(fontsize="small")
    ax.set_xlabel("horizon step k")
    ax.set_ylabel("coverage of the β-ellipse")
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    return Path(path)


# --- all of it ---------------------------------------------------------------------------------
def write_report(
    records: Sequence[EpisodeRecord],
    out_dir: str | Path,
    meta: Mapping[str, Any] | None = None,
    plots: bool = True,
    agents: Sequence[str] | None = None,
    families: Sequence[str] | None = None,
) -> dict[str, Path]:
    """Write every output file to ``out_dir`` (created); returns ``{name: path}``.

    ``agents`` / ``families``: the order of the tables and plots (default: first seen).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = sort_records(records)
    summaries = summarize(records, pool_families=True, agents=agents, families=families)
    paths = write_journals(records, out)
    paths["episodes.csv"] = write_episodes_csv(records, out / "episodes.csv")
    paths["timings.csv"] = write_timings_csv(records, out / "timings.csv")
    (out / "episodes.json").unlink(missing_ok=True)  # the former full-record file: not kept stale
    per_family = [s for s in summaries if s.family != "all"]
    shown = summaries if len({s.family for s in per_family}) > 1 else per_family
    (out / "summary.md").write_text(summary_markdown(shown, meta))
    paths["summary.md"] = out / "summary.md"
    payload = {"meta": dict(meta or {}), "summaries": [s.to_dict() for s in summaries]}
    (out / "summary.json").write_text(json.dumps(payload, indent=1, default=repr) + "\n")
    paths["summary.json"] = out / "summary.json"
    paths["calibration.csv"] = write_calibration_csv(per_family, out / "calibration.csv")
    ahead = not_yet_passed(per_family)
    if ahead:
        paths["calibration_ahead.csv"] = write_calibration_csv(ahead, out / "calibration_ahead.csv")
    else:
        (out / "calibration_ahead.csv").unlink(missing_ok=True)  # not kept stale from an earlier run
    if plots:
        paths["rates.png"] = plot_rates(per_family, out / "rates.png")
        paths["step_time.png"] = plot_step_time(records, out / "step_time.png", agents)
        paths["coverage.png"] = plot_coverage(summaries, out / "coverage.png")
        paths["calibration.png"] = plot_calibration(per_family, out / "calibration.png")
        paths["calibration_z.png"] = plot_rms_z(per_family, out / "calibration_z.png")
    else:
        for name in PLOTS:
            (out / name).unlink(missing_ok=True)
    return paths
