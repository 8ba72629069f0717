"""The README's ablation table: GP-SMPC variants on the paper scenario, one deterministic episode each.

    python -m experiments.paper_ablations                 # print the table
    python -m experiments.paper_ablations --write README.md   # rewrite its generated region
    python -m experiments.paper_ablations --check README.md   # exit 1 if the README's is stale

The region is marked ``<!-- BEGIN generated:paper-ablations -->`` / ``<!-- END ... -->``.
The table holds no timings, so it is the same on every run of the same code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from experiments.paper import run_paper_episode, summarize

VARIANTS: tuple[tuple[str, Mapping[str, Any]], ...] = (
    ("default", {}),
    ("beta 0.9", {"beta": 0.9}),
    ("beta 0.99", {"beta": 0.99}),
    ("prior_mean zero (paper)", {"prior_mean": "zero"}),
    ("ev_input constant", {"ev_input": "constant"}),
    ("no side memory", {"side_memory": False}),
    ("no tightening", {"tighten": False}),
    ("hard rows (paper)", {"soft_collision": False}),
    ("M = 5", {"n_samples": 5}),
    ("M = 200", {"n_samples": 200}),
    ("pathwise sampler", {"sampler": "pathwise"}),
    ("fit every 20 steps", {"fit_every": 20}),
)
"""``(label, gp_smpc options)`` of each row."""
HEADER = (
    "variant", "outcome", "first side", "switch step", "pass side", "overtaken at",
    "min clearance [m]", "QP failures", "max slack [m]",
)  # fmt: skip
REGION = "paper-ablations"


def ablation_rows(variants: Sequence[tuple[str, Mapping[str, Any]]] = VARIANTS) -> list[list[str]]:
    """One row per variant, measured now."""
    rows = []
    for label, options in variants:
        episode, config = run_paper_episode("gp_smpc", options, seed=0, render=False)
        s = summarize(episode, config)
        rows.append(
            [
                label, s["outcome"], str(s["first_attempt_side"]), str(s["switch_step"]), str(s["pass_side"]),
                str(s["overtaken_step"]), f"{s['min_clearance_m']:.2f}", str(s["qp_failures"]),
                f"{s['max_slack_m']:.2f}",
            ]
        )  # fmt: skip
    return rows


def ablation_table(rows: Sequence[Sequence[str]] | None = None) -> str:
    rows = ablation_rows() if rows is None else rows
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def replace_region(text: str, name: str, content: str) -> str:
    """``text`` with the marked region ``name`` replaced by ``content`` (ValueError if unmarked)."""
    begin, end = f"<!-- BEGIN generated:{name} -->", f"<!-- END generated:{name} -->"
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"no region {begin} ... {end} in the file")
    return text[: i + len(begin)] + "\n\n" + content + "\n" + text[j:]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--write", type=Path, metavar="README", help="rewrite the marked region of this file")
    group.add_argument("--check", type=Path, metavar="README", help="exit 1 if the marked region is stale")
    args = parser.parse_args(argv)
    table = ablation_table()
    path = args.write or args.check
    if path is None:
        print(table, end="")
        return 0
    text = path.read_text()
    updated = replace_region(text, REGION, table)
    if args.write:
        path.write_text(updated)
        return 0
    if updated != text:
        print(
            f"{path}: the ablation table is stale; run python -m experiments.paper_ablations --write {path}"
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
