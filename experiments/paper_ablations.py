"""The README's ablation table: GP-SMPC variants on the paper scenario, one deterministic episode each.

    python -m experiments.paper_ablations     # print the table
    python -m experiments.readme --write README.md   # rewrite the README's generated regions

The table holds no timings, so it is the same on every run of the same code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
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
    ("soft rows", {"soft_collision": True}),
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


def main(argv: Sequence[str] | None = None) -> int:
    argparse.ArgumentParser(
        prog="python -m experiments.paper_ablations", description=(__doc__ or "").split("\n\n")[0]
    ).parse_args(argv)  # only --help: the table is the README's (experiments.readme writes it)
    print(ablation_table(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
