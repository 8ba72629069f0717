"""The calibration study (SPEC §8): is the TV prediction calibrated, per family and horizon step?

    gp-overtake calibrate --episodes 100 --workers 2 --out outputs/calibration --readme README.md
    python -m experiments.calibration --episodes 10 --workers 1        # a quick look

Runs ``gp_smpc`` and, for contrast, ``smpc_fixed`` (a fixed Gaussian model, no learning) on the
families ``blocking, multi_blocker, late_blocker, weaver, noisy, passive, paper`` with the
**held-out benchmark seed 2026** (the benchmark's default is 0; the episode seeds derive from
``(seed, family)``, so these are other episodes than the ones the defaults were tuned on). The
episodes are ordinary benchmark episodes (:func:`experiments.benchmark.study.run_study`: the
runner, the journal, ``--resume``); each record carries its calibration table
(:mod:`experiments.benchmark.calibration`).

Outputs in ``--out``: the benchmark's files (``episodes.jsonl``, ``summary.md``, …,
``calibration.csv``, and with plots ``calibration.png`` — violation share vs ``k`` per family
with the target bands — and ``calibration_z.png`` — RMS ``z`` vs ``k`` per axis), plus
``calibration.md``: per family the per-``k`` table at ``β`` = 0.9 / 0.95 / 0.99 with RMS ``z``
per axis, and the verdict against "within ``1 - β ± 3`` points at every ``k``" (2–8 % at 0.95).
With ``--readme README.md`` the overview table goes into README's ``calibration`` region.

Exit status: 0 done; 1 some episodes errored; 2 bad flags or an unusable ``--out``; 130 interrupted.
The verdicts are results, not errors: a failing one does not change the exit status.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from experiments.benchmark.calibration import CALIBRATION_BETAS, MIN_GP_POINTS, TOLERANCE
from experiments.benchmark.calibration_report import (
    calibrated,
    calibration_markdown,
    overview_markdown,
    verdicts,
)
from experiments.benchmark.cli import csv_list, select_entries
from experiments.benchmark.entries import AgentEntryError
from experiments.benchmark.errors import SetupError
from experiments.benchmark.families import FAMILIES
from experiments.benchmark.metrics import Summary, summarize
from experiments.benchmark.report import write_report
from experiments.benchmark.runner import agent_labels
from experiments.benchmark.study import (
    RunOptions,
    add_run_flags,
    check_run_flags,
    finish_study,
    run_code,
    run_study,
)
from experiments.headless import headless_defaults

DEFAULT_AGENTS = ("gp_smpc", "smpc_fixed")
DEFAULT_FAMILIES = ("blocking", "multi_blocker", "late_blocker", "weaver", "noisy", "passive", "paper")
HELD_OUT_SEED = 2026
"""The study's benchmark seed: not the benchmark's default 0."""
DEFAULT_EPISODES = 100
REGION = "calibration"


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog or "gp-overtake calibrate",
        description="Calibration of the TV prediction per family and horizon step (SPEC §8).",
        epilog=(__doc__ or "").split("\n\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--agents", type=csv_list, default=list(DEFAULT_AGENTS),
                   help=f"agents, NAME or NAME:VARIANT (default {','.join(DEFAULT_AGENTS)})")  # fmt: skip
    p.add_argument("--families", type=csv_list, default=list(DEFAULT_FAMILIES),
                   help=f"families (default {','.join(DEFAULT_FAMILIES)})")  # fmt: skip
    add_run_flags(p, "outputs/calibration", DEFAULT_EPISODES, HELD_OUT_SEED)
    return p


def parse_args(argv: Sequence[str] | None = None, prog: str | None = None) -> argparse.Namespace:
    p = build_parser(prog)
    args = p.parse_args(argv)
    check_run_flags(p, args, REGION)
    if not args.agents or not args.families:
        p.error("--agents and --families must name at least one each")
    unknown = [f for f in args.families if f not in FAMILIES]
    if unknown:
        p.error(f"unknown family {', '.join(unknown)}; valid families are: {', '.join(FAMILIES)}")
    return args


def region_text(summaries: Sequence[Summary], meta: Mapping[str, Any]) -> str:
    """The README region: how it was made, the overview table, how to read it."""
    bands = ", ".join(
        f"{100 * max(0.0, 1 - b - TOLERANCE):g}–{100 * (1 - b + TOLERANCE):g} % at β = {b:g}"
        for b in CALIBRATION_BETAS
    )
    return "\n".join(
        [
            f"**Calibration of the TV prediction per family and horizon step** (SPEC §8, `gp-overtake calibrate`): "
            f"agents {meta['agents']}, {meta['episodes']} episodes per family, held-out "
            f"seed {meta['seed']} (the benchmark's default is 0), code `{meta['code']}`.",
            "",
            overview_markdown(summaries),
            "",
            f"Share of true TV positions at t+k outside the predicted β-ellipse over the control steps whose GP "
            f"holds ≥ {MIN_GP_POINTS} points (`smpc_fixed` has no GP: all its steps); n: entries at k = 1. "
            f"Verdict ✓: within 1 − β ± {100 * TOLERANCE:g} points at every k ({bands}); ✗: outside at some k "
            "(above: overconfident, below: over-cautious); –: no data. RMS z = 1 when calibrated. The per-k "
            "tables with 95 % intervals are in `calibration.md` of the run.",
        ]
    )


def study_markdown(summaries: Sequence[Summary], meta: Mapping[str, Any]) -> str:
    """``calibration.md``: the region's text, then the per-``k`` tables with the verdicts."""
    return "\n".join(
        ["# Calibration study", "", region_text(summaries, meta), "", calibration_markdown(summaries)]
    )


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """``gp-overtake calibrate``; the exit status (see the module doc)."""
    args = parse_args(argv, prog)
    name = prog or "gp-overtake calibrate"
    headless_defaults()
    try:
        entries = select_entries(args)  # names and --agent-options checked
        records, wall = run_study(entries, args.families, RunOptions.from_args(args), name)
    except (SetupError, AgentEntryError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    labels = agent_labels(entries)
    meta = {
        "agents": ",".join(labels), "families": ",".join(args.families), "episodes": args.episodes,
        "seed": args.seed, "code": run_code(args.out),
        **({} if args.report_only else {"wall_s": round(wall, 1)}),
    }  # fmt: skip
    write_report(records, args.out, meta=meta, plots=not args.no_plots, agents=labels, families=args.families)
    summaries = summarize(records, agents=labels, families=args.families)
    (args.out / "calibration.md").write_text(study_markdown(summaries, meta) + "\n")
    print("\n" + overview_markdown(summaries) + "\n")
    for s in calibrated(summaries):
        print(f"{s.family} / {s.agent}: " + "; ".join(f"β = {v.beta:g}: {v.text()}" for v in verdicts(s)))
    return finish_study(
        name, args.readme, REGION, lambda: region_text(summaries, meta), records, wall,
        args.out / 'calibration.md', args.out / "summary.md",
    )  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
