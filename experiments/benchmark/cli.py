"""The benchmark command line: ``gp-overtake bench`` (also ``python scripts/benchmark.py``).

Benchmark the controllers over the scenario families.

Every agent faces the same seeded episodes of every family. Outputs in ``--out``:
``episodes.jsonl`` (one record per line, appended as each episode ends), ``timings.jsonl``
(their wall times, apart), ``episodes.csv``, ``timings.csv``, ``summary.md``, ``summary.json``,
``rates.png``, ``step_time.png``, ``coverage.png`` and ``run.json`` (the run's parameters). The
summary table is printed at the end.

    gp-overtake bench --out outputs/bench                  # make bench: all agents, 100 episodes
    gp-overtake bench --agents rule,idle,mpc --families blocking,passive --episodes 20
    gp-overtake bench --agents gp_smpc,smpc_fixed --agent-options '{"gp_smpc": {"beta": 0.99}}'
    gp-overtake bench --agents gp_smpc,gp_smpc:soft,mpc,mpc:soft   # hard (default) vs soft collision rows
    gp-overtake bench --out outputs/bench --resume         # continue an interrupted run
    gp-overtake bench --out outputs/bench --compare outputs/bench_again   # same results?

``--agents`` defaults to every registered agent that can be built here; one that cannot (e.g.
an RL agent without its trained model) is skipped with a note. An agent named explicitly that
cannot be built is an error. An entry ``NAME:VARIANT`` runs the agent in a variant
(:mod:`experiments.benchmark.entries`): ``gp_smpc:soft`` is ``gp_smpc`` with soft collision rows
(``soft_collision=True``, an exact-penalty slack), labelled ``gp_smpc[soft]``; ``:hard`` names the
default (the paper's hard rows). ``--agent-options`` keys are agent names (all their entries) or
entries (``"gp_smpc:soft"``, that one). Every row of the summary says which collision rows it used.

Faults: an episode running over ``--episode-timeout`` seconds (default 300) has its worker
killed and becomes an ``error`` record; a worker that dies has its episode retried once; errors
are counted apart from the trials. Ctrl-C stops the workers, keeps every finished episode,
writes the summary of those and prints the command that resumes the run. An ``--out`` that
holds another run is refused unless ``--resume`` (same parameters: read from its ``run.json``
when not given) or ``--overwrite`` (its old outputs are removed first).

Exit status: 0 all episodes ran without error; 1 some episodes errored (their count is printed)
or ``--compare`` found differences; 2 a usage or setup error (bad flags, unusable ``--out``, a
run that cannot be resumed, a Ray cluster that does not answer), nothing run; 130 interrupted.

A large sweep on a Ray cluster (``pip install -e ".[distributed]"`` on every node, same code
and environment)::

    # on the head node
    ray start --head --port=6379
    # on every other node
    ray start --address=HEAD_IP:6379
    # from the head node (or any node of the cluster)
    gp-overtake bench --backend ray --address auto --episodes 1000 --out outputs/bench_1000

Each worker is a single-CPU Ray actor (default: one per CPU of the cluster); the records are
identical to a local run with the same ``--seed`` (only the timings differ). Without
``--address``, ``--backend ray`` starts a local Ray with ``--workers`` CPUs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import agents
from experiments.benchmark.entries import AgentEntry, AgentEntryError, resolve_entries, split_entry
from experiments.benchmark.errors import SetupError
from experiments.benchmark.families import FAMILIES
from experiments.benchmark.runner import BACKENDS, DEFAULT_EPISODE_TIMEOUT, available_agents, check_agent
from experiments.headless import headless_defaults

DEFAULTS: dict[str, Any] = {"episodes": 100, "seed": 0, "agent_options": {}}
"""Defaults of the run parameters a resumed run takes from its ``run.json`` instead."""


class UsageError(SetupError):
    """A bad combination of flags or names found after parsing (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line on stderr, exit status 2
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def csv_list(text: str) -> list[str]:
    """``'a, b,,c'`` -> ``['a', 'b', 'c']`` (argparse ``type`` of the comma-separated flags)."""
    return [item.strip() for item in text.split(",") if item.strip()]


def json_value(text: str) -> Any:
    """argparse ``type=``: the JSON of a flag such as ``--agent-options``."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc.msg} at character {exc.pos})") from None


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``gp-overtake bench``."""
    p = _Parser(
        prog=prog,
        description="Benchmark the controllers over the scenario families.",
        epilog=__doc__.split("\n\n", 2)[2] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--agents",
        type=csv_list,
        default=None,
        help="comma-separated agents, NAME or NAME:VARIANT (hard, soft: collision rows), e.g. gp_smpc,gp_smpc:soft "
        "(default: all buildable)",
    )
    p.add_argument(
        "--families",
        type=csv_list,
        default=None,
        help=f"comma-separated families (default: all: {','.join(FAMILIES)})",
    )
    p.add_argument("--episodes", type=int, default=None, help="episodes per agent and family (default 100)")
    p.add_argument(
        "--seed", type=int, default=None, help="benchmark seed: the episode seeds derive from it (default 0)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes / Ray actors (default: cpu count, a cluster's CPUs; 0: in-process, no timeout)",
    )
    p.add_argument("--backend", choices=BACKENDS, default="pool", help="pool (local processes) or ray")
    p.add_argument(
        "--address", default=None, help="Ray cluster address (e.g. auto); default: start a local Ray"
    )
    p.add_argument(
        "--out", type=Path, default=Path("outputs/bench"), help="output directory (default outputs/bench)"
    )
    p.add_argument(
        "--agent-options", type=json_value, default=None, help='JSON: {"agent": {"option": value}}'
    )
    p.add_argument("--chunk-size", type=int, default=None, help="episodes per task (default: automatic)")
    p.add_argument(
        "--episode-timeout",
        type=float,
        default=DEFAULT_EPISODE_TIMEOUT,
        help=f"seconds one episode may run before it is an error (default {DEFAULT_EPISODE_TIMEOUT:g})",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the run in --out (skips finished episodes)"
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace the run in --out (its outputs are removed)"
    )
    p.add_argument("--retry-errors", action="store_true", help="with --resume: run the error episodes again")
    p.add_argument(
        "--compare", type=Path, default=None, metavar="OTHER_OUT",
        help="only compare the results in --out with those in OTHER_OUT (timings aside); exit 1 if they differ",
    )  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _duplicates(items: Sequence[str]) -> list[str]:
    return sorted({x for x in items if items.count(x) > 1})


def parse_args(argv: Sequence[str] | None = None, prog: str | None = None) -> argparse.Namespace:
    """The parsed and checked arguments of ``gp-overtake bench`` (a bad flag: one line, exit status 2)."""
    p = build_parser(prog)
    args = p.parse_args(argv)
    checks = [
        (args.episodes is not None and args.episodes < 1, "--episodes must be >= 1"),
        (args.seed is not None and args.seed < 0, "--seed must be >= 0"),
        (args.workers is not None and args.workers < 0, "--workers must be >= 0"),
        (args.chunk_size is not None and args.chunk_size < 1, "--chunk-size must be >= 1"),
        (not args.episode_timeout > 0, "--episode-timeout must be > 0 seconds"),
        (args.address is not None and args.backend != "ray", "--address is for --backend ray"),
        (args.resume and args.overwrite, "--resume and --overwrite exclude each other"),
        (args.retry_errors and not args.resume, "--retry-errors goes with --resume"),
        (args.agents == [], "--agents is empty: name at least one agent"),
        (args.families == [], "--families is empty: name at least one family"),
    ]
    for bad, message in checks:
        if bad:
            p.error(message)
    for flag, items in (("--agents", args.agents), ("--families", args.families)):
        if items and _duplicates(items):
            p.error(f"{flag} lists {', '.join(_duplicates(items))} more than once")
    bad_families = [f for f in args.families or [] if f not in FAMILIES]
    if bad_families:
        p.error(f"unknown family {', '.join(bad_families)}; valid families are: {', '.join(FAMILIES)}")
    check_agent_options(p, args.agent_options)
    return args


def check_agent_options(p: argparse.ArgumentParser, options: Any) -> None:
    """``p.error`` unless ``--agent-options`` (parsed JSON, or None) is an object of objects."""
    if options is not None and (
        not isinstance(options, dict) or not all(isinstance(v, dict) for v in options.values())
    ):
        p.error('--agent-options must be a JSON object of objects, e.g. \'{"gp_smpc": {"beta": 0.99}}\'')


def select_entries(args: argparse.Namespace) -> list[AgentEntry]:
    """The agent entries to run (:mod:`~experiments.benchmark.entries`): explicit ones must build;
    the default (every registered agent) skips unbuildable ones with a note."""
    options = args.agent_options or {}
    unknown = [k for k in options if split_option_key(k) not in agents.AGENTS]
    if unknown:
        raise UsageError(
            f"--agent-options names unknown agent(s) {unknown}; registered: {', '.join(agents.AGENTS)}"
        )
    if args.agents is None:
        texts, skipped = available_agents()
        for name, reason in skipped.items():
            print(f"note: skipping agent {name!r} (cannot be built here: {reason})", file=sys.stderr)
        if not texts:
            raise UsageError("no registered agent can be built")
    else:
        texts = args.agents
    try:
        for text in texts:
            name, _ = split_entry(text)
            if name not in agents.AGENTS:
                raise UsageError(f"unknown agent {name!r}; registered agents are: {', '.join(agents.AGENTS)}")
        entries = resolve_entries(texts, options)
    except AgentEntryError as exc:
        raise UsageError(str(exc)) from None
    for entry in entries:
        try:
            check_agent(entry.name, entry.options)
        except Exception as exc:
            raise UsageError(f"agent {entry.spec!r} cannot be built: {type(exc).__name__}: {exc}") from exc
    selected = {e.name for e in entries} | {e.spec for e in entries}
    for key in options:
        if key not in selected:
            print(f"note: --agent-options for {key!r} ignored (agent not selected)", file=sys.stderr)
    return entries


def split_option_key(key: str) -> str:
    """The agent name of an ``--agent-options`` key (``gp_smpc`` or ``gp_smpc:hard``)."""
    return key.partition(":")[0]


def select_agents(args: argparse.Namespace) -> list[str]:
    """The entries of :func:`select_entries` as written (``gp_smpc``, ``gp_smpc:hard``)."""
    return [e.spec for e in select_entries(args)]


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """``gp-overtake bench``; the exit status (see the module doc)."""
    args = parse_args(argv, prog)
    headless_defaults()
    from experiments.benchmark import sweep

    name = prog or "gp-overtake bench"
    try:
        if args.compare is not None:
            return sweep.compare(args.out, args.compare)
        return sweep.run(args, name)
    except SetupError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the first episode or while writing the report
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
