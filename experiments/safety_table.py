"""The README's soft-vs-hard safety table, from a benchmark run's records.

    gp-overtake bench --agents gp_smpc,gp_smpc:soft,smpc_fixed,smpc_fixed:soft,mpc,mpc:soft \\
        --episodes 100 --out outputs/bench_rows
    python -m experiments.safety_table outputs/bench_rows [--readme README.md]

Per family and agent entry (``[soft]``: collision rows with an exact-penalty slack,
``soft_collision=True``; without a variant the default, hard rows; ``[hard]`` names them),
counted over the episodes of the run, from the true states: overtaken, collisions, near misses
(true clearance < 0.25 m without a collision), planned violations (a solved QP needed more than
0.05 m of collision-row slack), off-road, and the episodes with a QP failure (each such step
was a counted recovery or fallback). Soft rows can only hide a violation as slack, which this table
shows; hard rows plan one only where the QP had no solution and the recovery made the plan of
least violation (a QP failure, and a planned violation above 0.05 m).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from experiments.benchmark.rollout import EpisodeRecord
from experiments.benchmark.store import read_records
from experiments.readme import region_problem, write_region
from experiments.usage import as_usage_error

REGION = "safety-rows"


def safety_table(records: Sequence[EpisodeRecord]) -> str:
    """Markdown: one row per family, one cell per agent entry (see the module doc)."""
    labels = list(dict.fromkeys(r.agent for r in records))
    families = list(dict.fromkeys(r.family for r in records))
    head = "| family | " + " | ".join(f"`{a}`" for a in labels) + " |"
    lines = [head, "|---|" + "---|" * len(labels)]
    totals = {a: [0] * 7 for a in labels}
    for family in families:
        cells = []
        for label in labels:
            rs = [r for r in records if r.family == family and r.agent == label and r.outcome != "error"]
            counts = [
                len(rs),
                sum(r.outcome == "overtaken" for r in rs),
                sum(r.outcome == "collision" for r in rs),
                sum(r.near_miss for r in rs),
                sum(r.planned_violation for r in rs),
                sum(r.outcome == "off_road" for r in rs),
                sum(r.qp_failures > 0 for r in rs),
            ]
            totals[label] = [t + c for t, c in zip(totals[label], counts, strict=True)]
            cells.append(_cell(counts))
        lines.append(f"| {family} | " + " | ".join(cells) + " |")
    lines.append("| **all** | " + " | ".join(f"**{_cell(totals[a])}**" for a in labels) + " |")
    legend = (
        "\nPer cell: overtaken / collisions / near misses / planned violations / off-road / "
        "episodes with a QP failure, and `n` the episodes counted (errors are no trials).\n"
    )
    return "\n".join(lines) + "\n" + legend


def _cell(counts: Sequence[int]) -> str:
    n, won, coll, near, planned, off, failed = counts
    return f"{won} / {coll} / {near} / {planned} / {off} / {failed} (n {n})"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m experiments.safety_table", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("out", type=Path, help="a benchmark run's output directory")
    p.add_argument("--readme", type=Path, default=None, help="also write the README's marked region")
    p.add_argument("--region", default=REGION, help=f"the README region to write (default {REGION})")
    args = p.parse_args(argv)
    problem = None if args.readme is None else region_problem(args.readme, args.region)
    if problem:
        p.error(problem)
    records = read_records(args.out) if args.out.is_dir() else []
    if not records:
        p.error(f"{args.out} is no benchmark run with episodes (gp-overtake bench --out DIR writes one)")
    table = safety_table(records)
    print(table)
    if args.readme is not None:
        write_region(args.readme, args.region, table)
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.safety_table"))
