"""The benchmark command line: ``gp-overtake bench`` (also ``python scripts/benchmark.py``).

Benchmark the controllers over the scenario families.

Every agent faces the same seeded episodes of every family; the outputs go to ``--out``:
``episodes.csv``, ``episodes.json``, ``summary.md``, ``summary.json``, ``rates.png``,
``step_time.png``, ``coverage.png`` (see :mod:`experiments.benchmark.report`). The summary table is
printed at the end.

    gp-overtake bench --out outputs/bench                  # make bench: all agents, 100 episodes
    gp-overtake bench --agents rule,idle,mpc --families blocking,passive --episodes 20
    gp-overtake bench --agents gp_smpc,smpc_fixed --agent-options '{"gp_smpc": {"beta": 0.99}}'

``--agents`` defaults to every registered agent that can be built here; one that cannot (e.g.
an RL agent without its trained model) is skipped with a note. An agent named explicitly that
cannot be built is an error.

A large sweep on a Ray cluster (``pip install -e ".[distributed]"`` on every node, same code
and environment)::

    # on the head node
    ray start --head --port=6379
    # on every other node
    ray start --address=HEAD_IP:6379
    # from the head node (or any node of the cluster)
    gp-overtake bench --backend ray --address auto --episodes 1000 --out outputs/bench_1000

Each chunk of episodes is one single-CPU Ray task; the records are identical to a local run
with the same ``--seed`` (only the timings differ). Without ``--address``, ``--backend ray``
starts a local Ray with ``--workers`` CPUs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import agents
from experiments.benchmark.families import FAMILIES
from experiments.benchmark.metrics import summarize
from experiments.benchmark.report import markdown_table, summary_row, write_report
from experiments.benchmark.runner import BACKENDS, available_agents, check_agent, run_benchmark
from experiments.headless import headless_defaults


def _csv_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``gp-overtake bench``."""
    p = argparse.ArgumentParser(
        prog=prog,
        description="Benchmark the controllers over the scenario families.",
        epilog=__doc__.split("\n\n", 2)[2] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--agents", type=_csv_list, default=None, help="comma-separated agent names (default: all buildable)"
    )
    p.add_argument(
        "--families",
        type=_csv_list,
        default=None,
        help=f"comma-separated families (default: all: {','.join(FAMILIES)})",
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes per agent and family (default 100)")
    p.add_argument(
        "--seed", type=int, default=0, help="benchmark seed: the episode seeds derive from it (default 0)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes / local Ray CPUs (default: cpu count; 0: in-process)",
    )
    p.add_argument("--backend", choices=BACKENDS, default="pool", help="pool (local processes) or ray")
    p.add_argument(
        "--address", default=None, help="Ray cluster address (e.g. auto); default: start a local Ray"
    )
    p.add_argument(
        "--out", type=Path, default=Path("outputs/bench"), help="output directory (default outputs/bench)"
    )
    p.add_argument("--agent-options", type=json.loads, default={}, help='JSON: {"agent": {"option": value}}')
    p.add_argument("--chunk-size", type=int, default=None, help="episodes per task (default: automatic)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def parse_args(argv: Sequence[str] | None = None, prog: str | None = None) -> argparse.Namespace:
    """The parsed and checked arguments of ``gp-overtake bench``."""
    p = build_parser(prog)
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error("--episodes must be >= 1")
    if args.seed < 0:
        p.error("--seed must be >= 0")
    if args.workers is not None and args.workers < 0:
        p.error("--workers must be >= 0")
    if not isinstance(args.agent_options, dict) or not all(
        isinstance(v, dict) for v in args.agent_options.values()
    ):
        p.error('--agent-options must be a JSON object of objects, e.g. \'{"gp_smpc": {"beta": 0.99}}\'')
    return args


def select_agents(args: argparse.Namespace) -> list[str]:
    """The agents to run: explicit ones must build; the default skips unbuildable ones with a note."""
    unknown = [n for n in args.agent_options if n not in agents.AGENTS]
    if unknown:
        raise SystemExit(
            f"error: --agent-options names unknown agent(s) {unknown}; registered: {', '.join(agents.AGENTS)}"
        )
    if args.agents is None:
        names, skipped = available_agents()
        for name, reason in skipped.items():
            print(f"note: skipping agent {name!r} (cannot be built here: {reason})", file=sys.stderr)
        if not names:
            raise SystemExit("error: no registered agent can be built")
    else:
        names = args.agents
        for name in names:
            if name not in agents.AGENTS:
                raise SystemExit(
                    f"error: unknown agent {name!r}; registered agents are: {', '.join(agents.AGENTS)}"
                )
    for name in names:
        try:
            check_agent(name, args.agent_options.get(name, {}))
        except Exception as exc:
            raise SystemExit(f"error: agent {name!r} cannot be built: {type(exc).__name__}: {exc}") from exc
    for name in args.agent_options:
        if name not in names:
            print(f"note: --agent-options for {name!r} ignored (agent not selected)", file=sys.stderr)
    return names


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    args = parse_args(argv, prog)
    headless_defaults()
    families = args.families or list(FAMILIES)
    bad = [f for f in families if f not in FAMILIES]
    if bad:
        raise SystemExit(f"error: unknown family {bad}; valid families are: {', '.join(FAMILIES)}")
    names = select_agents(args)
    specs = [(n, args.agent_options.get(n, {})) for n in names]
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    print(
        f"benchmark: agents {names}, families {families}, {args.episodes} episodes each, seed {args.seed}, "
        f"backend {args.backend}, {workers} workers"
    )
    t0 = time.perf_counter()
    records = run_benchmark(
        specs, families, args.episodes, seed=args.seed, workers=workers, backend=args.backend,
        address=args.address, progress=not args.no_progress, chunk_size=args.chunk_size, check=False,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    meta = {
        "agents": ",".join(names), "families": ",".join(families), "episodes": args.episodes,
        "seed": args.seed, "backend": args.backend, "workers": workers, "wall_s": round(wall, 1),
        "agent_options": json.dumps(args.agent_options, sort_keys=True),
    }  # fmt: skip
    paths = write_report(
        records, args.out, meta=meta, plots=not args.no_plots, agents=names, families=families
    )
    summaries = summarize(records, pool_families=len(families) > 1, agents=names, families=families)
    for family in [*families, "all"]:
        rows = [summary_row(s) for s in summaries if s.family == family]
        if rows:
            print(f"\n## {family}\n")
            print(markdown_table(rows))
    errors = sum(r.outcome == "error" for r in records)
    print(
        f"\n{len(records)} episodes in {wall:.1f} s ({errors} errors); wrote {', '.join(str(p) for p in paths.values())}"
    )
    return 0
