"""A study = a benchmark run with fixed agents and families, resumable in its own output directory.

The calibration study (:mod:`experiments.calibration`) and the difficulty sweep
(:mod:`experiments.difficulty`) run their episodes with :func:`run_study`: the benchmark's runner
(process pool, timeouts, :func:`~experiments.benchmark.runner.run_benchmark`) and its store
(``run.json``, the ``episodes.jsonl`` journal appended as each episode ends, resume with the same
parameters, :mod:`experiments.benchmark.store`). What it adds is only the orchestration a
command line needs; :func:`add_run_flags` gives the studies the same flags.

Families may be :class:`~experiments.benchmark.families.Family` objects that are not registered
(a sweep's cells): ``run.json`` records each family's full definition, so a resume with other
cells is refused like one with other agents. ``--report-only`` runs nothing and rewrites the
outputs from the episodes already in ``--out`` (also after the code changed: the records are
what they were).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiments.benchmark.entries import AgentEntry
from experiments.benchmark.errors import SetupError
from experiments.benchmark.families import Family, get_family
from experiments.benchmark.rollout import EpisodeRecord
from experiments.benchmark.runner import (
    DEFAULT_EPISODE_TIMEOUT,
    agent_labels,
    check_agent,
    make_tasks,
    run_benchmark,
)
from experiments.benchmark.store import (
    RunStore,
    code_fingerprint,
    param_differences,
    prepare,
    read_records,
    record_key,
)


@dataclass(frozen=True)
class RunOptions:
    """Where and how a study runs (the flags of :func:`add_run_flags`)."""

    out: Path
    episodes: int
    seed: int
    workers: int | None = None
    """Worker processes (None: all cores; 0: in this process)."""
    resume: bool = False
    overwrite: bool = False
    progress: bool = True
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT
    report_only: bool = False
    """Run nothing: read the records already in ``out`` (the outputs are rewritten from them)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RunOptions:
        return cls(
            out=args.out, episodes=args.episodes, seed=args.seed, workers=args.workers, resume=args.resume,
            overwrite=args.overwrite, progress=not args.no_progress, episode_timeout=args.episode_timeout,
            report_only=args.report_only,
        )  # fmt: skip


def add_run_flags(p: argparse.ArgumentParser, out: str, episodes: int, seed: int) -> None:
    """The flags every study shares (defaults: ``out``, ``episodes``, ``seed``)."""
    p.add_argument(
        "--episodes", type=int, default=episodes, help=f"episodes per agent and family (default {episodes})"
    )
    p.add_argument("--seed", type=int, default=seed, help=f"benchmark seed of the episodes (default {seed})")
    p.add_argument(
        "--workers", type=int, default=None,
        help="worker processes (default: cpu count; 0: in this process, no timeout)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=Path(out), help=f"output directory (default {out})")
    p.add_argument("--resume", action="store_true", help="continue the run in --out (same parameters)")
    p.add_argument("--overwrite", action="store_true", help="replace the run in --out")
    p.add_argument(
        "--episode-timeout", type=float, default=DEFAULT_EPISODE_TIMEOUT,
        help=f"seconds one episode may run before it is an error (default {DEFAULT_EPISODE_TIMEOUT:g})",
    )  # fmt: skip
    p.add_argument(
        "--readme",
        type=Path,
        default=None,
        metavar="README",
        help="also write the table into README's marked region",
    )
    p.add_argument(
        "--report-only", action="store_true",
        help="run nothing: rewrite the outputs from the episodes already in --out (e.g. after the code changed)",
    )  # fmt: skip
    from experiments.benchmark.cli import json_value

    p.add_argument(
        "--agent-options", type=json_value, default=None,
        help='JSON: {"agent": {"option": value}}, keyed by agent or entry (gp_smpc:soft), as for bench',
    )  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_run_flags(p: argparse.ArgumentParser, args: argparse.Namespace, region: str) -> None:
    """The checks of :func:`add_run_flags`' values (``p.error`` on the first bad one); ``region``: the
    README region the study writes with ``--readme``."""
    from experiments.benchmark.cli import check_agent_options
    from experiments.readme import region_problem

    check_agent_options(p, args.agent_options)
    readme_problem = None if args.readme is None else region_problem(args.readme, region)
    for bad, message in (
        (args.episodes < 1, "--episodes must be >= 1"),
        (args.seed < 0, "--seed must be >= 0"),
        (args.workers is not None and args.workers < 0, "--workers must be >= 0"),
        (not args.episode_timeout > 0, "--episode-timeout must be > 0 seconds"),
        (args.resume and args.overwrite, "--resume and --overwrite exclude each other"),
        (
            args.report_only and (args.resume or args.overwrite),
            "--report-only runs nothing: no --resume or --overwrite",
        ),
        (readme_problem is not None, str(readme_problem)),
    ):
        if bad:
            p.error(message)


def family_definition(family: Family) -> dict[str, Any]:
    """What makes a family's episodes, as JSON data (``run.json``)."""
    data = {
        "name": family.name, "scenario": family.scenario, "config": dict(family.config),
        "seeds_from": family.seeds_from, "max_episode_steps": family.max_episode_steps,
    }  # fmt: skip
    return json.loads(json.dumps(data, default=repr))  # tuples as lists: as read back from run.json


def study_params(
    entries: Sequence[AgentEntry], families: Sequence[Family], run: RunOptions
) -> dict[str, Any]:
    """The record-making parameters of a study (compared on resume)."""
    labels = agent_labels(entries)
    return {
        "agents": [
            {
                "label": label,
                "name": e.name,
                "options": dict(e.options),
                **({"entry": e.spec} if e.variant else {}),
            }
            for e, label in zip(entries, labels, strict=True)
        ],
        "families": [family_definition(f) for f in families],
        "episodes": run.episodes,
        "seed": run.seed,
        "code": code_fingerprint(),
    }


def run_study(
    entries: Sequence[AgentEntry], families: Sequence[str | Family], run: RunOptions, name: str
) -> tuple[list[EpisodeRecord], float]:
    """Run (or resume) the study's episodes in ``run.out``; ``(records of the plan, wall seconds)``.

    Raises :class:`~experiments.benchmark.errors.SetupError` for an unusable ``--out`` or a resume
    with other parameters; ``KeyboardInterrupt`` propagates after the finished episodes are kept.
    """
    fams = [get_family(f) for f in families]
    if run.report_only:
        return _stored(entries, fams, run), 0.0
    store = prepare(run.out, resume=run.resume, overwrite=run.overwrite)
    old = store.read_params() if run.resume else None
    params = study_params(entries, fams, run)
    if old is not None:
        diffs = param_differences(old, params)
        if diffs:
            raise SetupError(
                f"cannot resume {run.out}: the study's parameters differ: {'; '.join(diffs)} "
                "(run with the same ones, or --overwrite to start again)"
            )
    for entry in entries:  # fail fast, before any episode (and with the entry's name)
        try:
            check_agent(entry.name, entry.options)
        except Exception as exc:
            raise SetupError(f"agent {entry.spec!r} cannot be built: {type(exc).__name__}: {exc}") from exc
    planned = {t.key for t in make_tasks(entries, fams, run.episodes, run.seed)}
    done = [r for r in store.load() if record_key(r) in planned] if old is not None else []
    workers = run.workers if run.workers is not None else os.cpu_count() or 1
    if run.overwrite:
        store.clear()
    store.write_params(
        params, {"backend": "pool", "workers": workers, "episode_timeout": run.episode_timeout}
    )
    print(
        f"{name}: {len(entries)} agents x {len(fams)} families x {run.episodes} episodes, seed {run.seed}, "
        f"{workers} workers -> {run.out}"
        + (f" (resuming: {len(done)} of {len(planned)} done)" if old else "")
    )
    t0 = time.perf_counter()
    store.open()
    try:
        run_benchmark(
            entries, fams, run.episodes, seed=run.seed, workers=workers, progress=run.progress, check=False,
            episode_timeout=None if workers == 0 else run.episode_timeout, on_record=store.append,
            skip={record_key(r) for r in done},
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"\n{name}: interrupted; finished episodes kept in {run.out}; resume with --resume",
            file=sys.stderr,
        )
        raise
    finally:
        store.close()
    records = [r for r in store.load() if record_key(r) in planned]
    return records, time.perf_counter() - t0


def _stored(
    entries: Sequence[AgentEntry], families: Sequence[Family], run: RunOptions
) -> list[EpisodeRecord]:
    """``--report-only``: the records in ``run.out`` of the planned episodes; SetupError if there is no
    run, or if it was made with other parameters than the given ones (the code aside: rewriting
    the outputs after the code changed is what the flag is for). The report rewrites the journals
    from the records it keeps, so a plan that misses the run's episodes would silently delete them
    (it did: a ``difficulty --report-only`` that left out the run's ``--dv`` emptied its journal)."""
    if not (run.out / "run.json").is_file():
        raise SetupError(f"--report-only: {run.out} holds no run (no run.json)")
    stored = RunStore(run.out).read_params() or {}
    given = study_params(entries, families, run)
    diffs = param_differences(stored, given, ignore=("code",))
    if diffs:
        raise SetupError(
            f"--report-only: the run in {run.out} was made with other parameters: {'; '.join(diffs)} "
            "(give the run's own; nothing was rewritten)"
        )
    planned = {t.key for t in make_tasks(entries, families, run.episodes, run.seed)}
    records = [r for r in read_records(run.out) if record_key(r) in planned]
    print(f"report only: {len(records)} of {len(planned)} planned episodes found in {run.out}")
    return records


def run_code(out: Path) -> str:
    """The code fingerprint recorded in ``out/run.json`` (what made the records), or ``?``."""
    params = RunStore(out).read_params() or {}
    return str(params.get("code", "?"))


def finish_study(
    name: str,
    readme: Path | None,
    region: str,
    region_text: Any,
    records: Sequence[EpisodeRecord],
    wall: float,
    report: Path,
    summary: Path,
) -> int:
    """The common end of a study's ``main``: write the README region (if asked), report, exit status.

    ``region_text`` is a zero-argument callable giving the region's content (only called with a
    README). Returns 2 if the README has no such region, 1 if some episodes errored, else 0.
    """
    if readme is not None:
        from experiments.readme import write_region

        try:
            write_region(readme, region, region_text())
        except ValueError as exc:
            print(f"{name}: error: {readme}: {exc}", file=sys.stderr)
            return 2
        print(f"wrote the {region!r} region of {readme}")
    errored = sum(r.outcome == "error" for r in records)
    print(f"{len(records)} episodes in {wall:.1f} s -> {report}")
    if errored:
        print(f"error: {errored} episodes errored (not counted): see {summary}", file=sys.stderr)
        return 1
    return 0
