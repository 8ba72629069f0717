"""The README's experiment tables, generated: the benchmark families and the paper ablations.

    python -m experiments.readme                      # print them
    python -m experiments.readme --write README.md    # rewrite the marked regions in place
    python -m experiments.readme --check README.md    # exit 1 if a region is stale

A region is marked ``<!-- BEGIN generated:NAME -->`` / ``<!-- END generated:NAME -->`` (the env's
tables use the same markers, :mod:`gp_overtake_env.docs`). ``--skip-slow`` leaves the ablation
table (twelve paper episodes) alone.

Two more regions hold the results of studies too long to rerun here (:data:`RESULT_REGIONS`):
the study writes them with :func:`write_region` when given ``--readme README.md``, and this
command leaves them alone.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from experiments.benchmark.families import family_table
from gp_overtake_env.docs import find_region, markers, replace_region


def _ablations() -> str:
    from experiments.paper_ablations import ablation_table

    return ablation_table()


REGIONS: dict[str, Callable[[], str]] = {"families": family_table, "paper-ablations": _ablations}
SLOW = ("paper-ablations",)
__all__ = [
    "REGEN_COMMAND",
    "REGIONS",
    "RESULT_REGIONS",
    "main",
    "region_problem",
    "replace_region",
    "write_region",
]
REGEN_COMMAND = "python -m experiments.readme --write README.md"
RESULT_REGIONS: dict[str, str] = {
    "calibration": "gp-overtake calibrate --readme README.md",
    "difficulty": (
        "gp-overtake difficulty --dv 2,6,10 --uy 0.4,1,1.6 --opponents multi_blocker --episodes 40 --readme README.md"
    ),
    "safety-rows": "python -m experiments.safety_table outputs/bench_rows --readme README.md",
    "gp-ablation": "python -m experiments.gp_ablation --corpus outputs/gp/heldout.npz --readme README.md",
    "circuit-bench": "python -m experiments.safety_table outputs/bench_circuits --region circuit-bench --readme README.md",
    "lap-times": "python -m experiments.lap_time --readme README.md",
    "traffic-bench": "python -m experiments.safety_table outputs/bench_traffic --region traffic-bench --readme README.md",
    "traffic-heldout": (
        "python -m experiments.safety_table outputs/bench_traffic_seed2 --region traffic-heldout --readme README.md"
    ),
}
"""Regions written by a study's run (name -> the command that writes them), not by this module."""


def region_problem(path: Path, name: str) -> str | None:
    """Why the file ``path`` cannot take the marked region ``name`` (unreadable, or without the
    markers), or None. The studies check their ``--readme`` with it before they run, so that a bad
    one fails in a second, not after minutes of episodes."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return f"--readme {path} cannot be read: {exc}"
    if find_region(text, name) is None:
        begin, end = markers(name)
        return f"--readme {path} has no marked region {begin} ... {end}; add the markers first"
    return None


def write_region(path: Path, name: str, content: str) -> None:
    """Replace the marked region ``name`` of the file ``path`` with ``content``; ValueError without markers."""
    text = path.read_text(encoding="utf-8")
    path.write_text(replace_region(text, name, content), encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.readme",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--write", type=Path, metavar="README", help="rewrite the marked regions of this file")
    mode.add_argument("--check", type=Path, metavar="README", help="exit 1 if a marked region is stale")
    parser.add_argument("--skip-slow", action="store_true", help="leave the ablation table alone")
    args = parser.parse_args(argv)
    names = [n for n in REGIONS if not (args.skip_slow and n in SLOW)]
    tables = {name: REGIONS[name]() for name in names}
    path = args.write or args.check
    if path is None:
        print("\n".join(tables.values()), end="")
        return 0
    text = path.read_text(encoding="utf-8")
    updated = text
    for name, table in tables.items():
        updated = replace_region(updated, name, table)
    if args.write:
        path.write_text(updated, encoding="utf-8")
        return 0
    if updated != text:
        print(f"{path}: generated tables are stale; run {REGEN_COMMAND}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
