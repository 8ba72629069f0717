"""The difficulty sweep's outputs (:mod:`experiments.difficulty`): tables, CSVs and a figure per metric.

From the records of a sweep, per cell (:class:`~experiments.difficulty.Cell`) and agent, the
benchmark's :class:`~experiments.benchmark.metrics.Summary` (success, collision, near miss,
planned violation, each a :class:`~experiments.benchmark.metrics.RateCI` over the cell's trials)
and, per cell, the first agent paired against each other one on success
(:func:`~experiments.benchmark.paired.paired_comparison`):

* ``difficulty.md`` — :func:`sweep_table` (success % per agent and the paired results per cell,
  the README's table) and :func:`detail_table` (every metric with its interval);
* ``difficulty.csv`` — one row per cell × agent × metric: ``k, n, rate, lo, hi``;
* ``paired.csv`` — one row per cell × compared agent: ``n, wins, losses, ties, p_value``;
* ``difficulty_<metric>.png`` — x = Δv, one panel per opponent × |u_y|max, one line per agent
  with its 95 % interval (Wilson; 0 or n events: rule of three).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from experiments.benchmark.metrics import RateCI, Summary, summarize
from experiments.benchmark.paired import PairedResult, paired_comparison
from experiments.benchmark.rollout import EpisodeRecord

if TYPE_CHECKING:
    from experiments.difficulty import Cell

METRICS = ("success", "collision", "near_miss", "planned_violation")
"""The rates shown per cell (fields of :class:`~experiments.benchmark.metrics.Summary`)."""


def applies(metric: str, summary: Summary) -> bool:
    """Planned violations exist only for agents with collision rows (a QP); the other metrics for all."""
    return metric != "planned_violation" or summary.collision_rows is not None


TITLES = {
    "success": "success",
    "collision": "collision",
    "near_miss": "near miss",
    "planned_violation": "planned violation",
}


def cell_summaries(
    records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str]
) -> dict[tuple[str, str], Summary]:
    """``{(cell name, agent label): Summary}`` of the cells' records."""
    summaries = summarize(records, agents=labels, families=[c.name for c in cells], deterministic=())
    return {(s.family, s.agent): s for s in summaries}


def paired_results(
    records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str]
) -> dict[tuple[str, str], PairedResult]:
    """``{(cell name, other agent): labels[0] vs other}`` on success, per cell."""
    return {
        (c.name, other): paired_comparison(records, labels[0], other, family=c.name)
        for c in cells
        for other in labels[1:]
    }


def _pct(rate: RateCI | None) -> str:
    return "–" if rate is None or rate.rate is None else f"{100 * rate.rate:.0f}"


def sweep_table(records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str]) -> str:
    """Per cell: n, success % per agent, and ``labels[0]`` vs each other agent (W/L/T, p)."""
    summaries = cell_summaries(records, cells, labels)
    paired = paired_results(records, cells, labels)
    header = ["opponent", "Δv [m/s]", "\\|u_y\\|max [m/s²]", "n", *(f"{a} success %" for a in labels)]
    header += [f"{labels[0]} vs {b}: W/L/T (p)" for b in labels[1:]]
    rows = []
    for c in cells:
        ns = {summaries[(c.name, a)].n for a in labels if (c.name, a) in summaries}
        row = [
            c.opponent,
            f"{c.speed_advantage:g}",
            f"{c.lateral_limit:g}",
            "/".join(map(str, sorted(ns))) or "0",
        ]
        row += [_pct(summaries[(c.name, a)].success if (c.name, a) in summaries else None) for a in labels]
        for b in labels[1:]:
            r = paired[(c.name, b)]
            row.append(f"{r.wins}/{r.losses}/{r.ties} ({r.p_value:.2g})")
        rows.append(row)
    return _markdown(header, rows)


def detail_table(records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str]) -> str:
    """Per cell × agent: n, each of :data:`METRICS` with its interval, the collision rows, QP failures per step."""
    summaries = cell_summaries(records, cells, labels)
    header = [
        "cell",
        "agent",
        "rows",
        "n",
        "success",
        "collision",
        "near miss",
        "planned viol.",
        "QP fail /step",
    ]
    rows = []
    for c in cells:
        for a in labels:
            s = summaries.get((c.name, a))
            if s is None:
                continue
            qp = "–" if s.qp_failures_per_step is None else f"{s.qp_failures_per_step:.3f}"
            planned = s.planned_violation.with_upper() if applies("planned_violation", s) else "–"
            rows.append(
                [c.name, a, s.collision_rows or "–", str(s.n), s.success.percent(0), s.collision.with_upper(),
                 s.near_miss.with_upper(), planned, qp]
            )  # fmt: skip
    return _markdown(header, rows)


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join([*lines, *("| " + " | ".join(r) + " |" for r in rows)])


def legend(labels: Sequence[str]) -> str:
    return (
        f"n: trials per agent (errors aside). W/L/T: paired on the same seeds, episodes where {labels[0]} "
        "overtook and the other did not / the reverse / both alike; p: two-sided exact McNemar (sign) test of "
        "W against L (no correction for the many cells: read single p-values with care)."
    )


def region_text(
    records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str], meta: Mapping[str, Any]
) -> str:
    """The README region: how it was made, the sweep table, how to read it."""
    return "\n".join(
        [
            f"**Difficulty as a dial** (`gp-overtake difficulty`): the TV drives at ev_v_ref − Δv with lateral input "
            f"limit ±|u_y|max; opponents {meta['opponents']}, Δv ∈ {{{meta['dv']}}} m/s, "
            f"|u_y|max ∈ {{{meta['uy']}}} m/s², agents {meta['agents']}, {meta['episodes']} episodes per cell "
            f"(the same seeds in every cell, benchmark seed {meta['seed']}), code `{meta['code']}`.",
            "",
            sweep_table(records, cells, labels),
            "",
            legend(labels)
            + " Collisions, near misses and planned violations per cell with 95 % intervals are "
            "in `difficulty.md` and the figures of the run.",
        ]
    )


_CELL_COLUMNS = ["opponent", "speed_advantage", "lateral_limit"]


def _write_table(path: Path, header: Sequence[str], rows: Iterable[Sequence[object]]) -> Path:
    """A CSV with ``header`` and ``rows`` (each cell's own three columns first)."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*_CELL_COLUMNS, *header])
        w.writerows(rows)
    return path


def write_csv(
    records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str], path: Path
) -> Path:
    summaries = cell_summaries(records, cells, labels)

    def rows() -> Iterator[list[object]]:
        for c in cells:
            for a in labels:
                s = summaries.get((c.name, a))
                if s is None:
                    continue
                for metric in (m for m in METRICS if applies(m, s)):
                    r: RateCI = getattr(s, metric)
                    yield [c.opponent, c.speed_advantage, c.lateral_limit, a, s.collision_rows or "", metric,
                           r.k, r.n, *("" if v is None else repr(v) for v in (r.rate, r.lo, r.hi))]  # fmt: skip

    return _write_table(path, ["agent", "collision_rows", "metric", "k", "n", "rate", "lo", "hi"], rows())


def write_paired_csv(
    records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str], path: Path
) -> Path:
    paired = paired_results(records, cells, labels)
    rows = (
        [
            c.opponent,
            c.speed_advantage,
            c.lateral_limit,
            r.a,
            r.b,
            r.n,
            r.wins,
            r.losses,
            r.ties,
            repr(r.p_value),
        ]
        for c in cells
        for b in labels[1:]
        for r in (paired[(c.name, b)],)
    )
    return _write_table(path, ["a", "b", "n", "wins", "losses", "ties", "p_value"], rows)


def plot_metric(
    metric: str,
    summaries: Mapping[tuple[str, str], Summary],
    cells: Sequence[Cell],
    labels: Sequence[str],
    path: Path,
) -> Path:
    """``metric`` vs Δv: a panel per opponent × |u_y|max, a line per agent with its 95 % interval."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    opponents = list(dict.fromkeys(c.opponent for c in cells))
    limits = list(dict.fromkeys(c.lateral_limit for c in cells))
    fig = Figure(figsize=(3.4 * len(limits), 2.9 * len(opponents) + 0.7), layout="constrained")
    FigureCanvasAgg(fig)
    dvs = sorted({c.speed_advantage for c in cells})
    step = min((b - a for a, b in zip(dvs, dvs[1:], strict=False)), default=1.0)
    for i, opponent in enumerate(opponents):
        for j, uy in enumerate(limits):
            ax = fig.add_subplot(len(opponents), len(limits), i * len(limits) + j + 1)
            mine = sorted(
                (c for c in cells if c.opponent == opponent and c.lateral_limit == uy),
                key=lambda c: c.speed_advantage,
            )
            for n_agent, agent in enumerate(labels):
                xs, ys, lo, hi = [], [], [], []
                for c in mine:
                    s = summaries.get((c.name, agent))
                    r: RateCI | None = getattr(s, metric) if s is not None and applies(metric, s) else None
                    if r is None or r.rate is None or r.lo is None or r.hi is None:
                        continue
                    # A small offset per agent keeps the intervals apart.
                    xs.append(c.speed_advantage + step * 0.08 * (n_agent - (len(labels) - 1) / 2))
                    ys.append(100 * r.rate)
                    lo.append(100 * (r.rate - r.lo))
                    hi.append(100 * (r.hi - r.rate))
                if xs:  # an agent without collision rows has no planned violations: no line
                    ax.errorbar(
                        xs, ys, yerr=[lo, hi], marker="o", ms=3, capsize=2, label=agent, color=f"C{n_agent}"
                    )
            ax.set_title(f"{opponent}, |u_y|max = {uy:g} m/s²", fontsize="medium")
            ax.set_xlabel("speed advantage Δv [m/s]")
            ax.set_ylabel(f"{TITLES.get(metric, metric)} [%]")
            ax.set_ylim(-3, 103)
            ax.grid(alpha=0.3)
    handles, names = fig.axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="outside upper center", ncols=min(len(names), 6), fontsize="small")
    fig.savefig(path, dpi=110)
    return path


def write_outputs(
    records: Sequence[EpisodeRecord], cells: Sequence[Cell], labels: Sequence[str], out: Path,
    meta: Mapping[str, Any], plots: bool = True,
) -> str:  # fmt: skip
    """Write the sweep's own files to ``out`` (see the module doc); returns the sweep table."""
    table = sweep_table(records, cells, labels)
    text = [
        "# Difficulty sweep", "", ", ".join(f"{k}: `{v}`" for k, v in meta.items()), "", "## Success and paired comparison",
        "", table, "", legend(labels), "", "## Every metric", "", detail_table(records, cells, labels), "",
        "Rates with 95 % intervals (Wilson; 0 of n: rule of three, ≤ 3/n). rows: collision rows (soft / hard; – "
        "for agents without a QP, which have no planned violations).", "",
    ]  # fmt: skip
    (out / "difficulty.md").write_text("\n".join(text))
    write_csv(records, cells, labels, out / "difficulty.csv")
    write_paired_csv(records, cells, labels, out / "paired.csv")
    summaries = cell_summaries(records, cells, labels)
    for metric in METRICS:
        path = out / f"difficulty_{metric}.png"
        if plots:
            plot_metric(metric, summaries, cells, labels, path)
        else:
            path.unlink(missing_ok=True)
    return table
