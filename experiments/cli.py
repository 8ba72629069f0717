"""The ``gp-overtake`` command: one entry point for the experiments.

    gp-overtake paper  [...]   reproduce the paper's overtake      (experiments.paper)
    gp-overtake bench  [...]   benchmark the controllers           (experiments.benchmark.cli)
    gp-overtake compare A B    two runs of the same episodes, paired (experiments.benchmark.compare)
    gp-overtake calibrate [...]  calibration study of the TV prediction (experiments.calibration)
    gp-overtake difficulty [...] sweep speed advantage x lateral authority (experiments.difficulty)
    gp-overtake train  [...]   train / evaluate the RL baselines   (experiments.train_cli)
    gp-overtake render [...]   render a frame with a demo overlay  (experiments.render)

``gp-overtake <command> --help`` lists a command's options; ``python -m experiments`` is the
same command. The dispatcher only forwards: each command's parser and logic live in its module
(imported when the command runs, so ``--help`` of one does not load the others' dependencies).
Rendering is headless unless ``SDL_VIDEODRIVER`` is set.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from experiments.headless import headless_defaults
from experiments.usage import as_usage_error

COMMANDS: dict[str, tuple[str, str]] = {
    "paper": ("experiments.paper", "reproduce the paper's overtake (GP-SMPC on the paper scenario)"),
    "bench": ("experiments.benchmark.cli", "benchmark the controllers over the scenario families"),
    "compare": ("experiments.benchmark.compare", "compare two benchmark runs of the same episodes, paired"),
    "calibrate": (
        "experiments.calibration",
        "calibration study of the TV prediction per family and horizon step",
    ),
    "difficulty": (
        "experiments.difficulty",
        "sweep the speed advantage and the TV's lateral authority, paired",
    ),
    "train": ("experiments.train_cli", "train and evaluate the RL baselines (stable-baselines3)"),
    "render": ("experiments.render", "render one frame of the paper scenario with a demo overlay"),
}
"""``command -> (module with main(argv, prog), summary)``."""
PROG = "gp-overtake"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Experiments with Overtake-v0 and its controllers.",
        epilog=f"Run '{PROG} <command> --help' for the options of a command.",
    )
    sub = parser.add_subparsers(dest="command", metavar="<command>", required=True)
    for name, (_, summary) in COMMANDS.items():
        sub.add_parser(name, help=summary, add_help=False)  # the command parses its own arguments
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gp-overtake`` with ``argv`` (default ``sys.argv[1:]``); the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args or args[0] not in COMMANDS:
        parser.parse_args(args[:1])  # prints the usage (and --help), exits 2 for an unknown command
        return 2  # pragma: no cover - parse_args exits
    headless_defaults()
    module = importlib.import_module(COMMANDS[args[0]][0])
    prog = f"{PROG} {args[0]}"
    return as_usage_error(lambda: module.main(args[1:], prog=prog), prog)
