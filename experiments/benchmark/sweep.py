"""One ``gp-overtake bench`` run in its output directory: start, resume, interrupt, report.

:func:`run` checks ``--out`` before anything else (:func:`experiments.benchmark.store.prepare`),
resolves the run's parameters (on ``--resume`` the ones not given come from ``run.json``, the
ones given must match it), runs the missing episodes with every record appended to
``episodes.jsonl`` as it arrives, and writes the report. Ctrl-C (or ``SIGTERM``) kills the
workers, writes the summary of the finished episodes (no plots) and prints the command that
resumes the run. The exit statuses are in :mod:`experiments.benchmark.cli`.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import warnings
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from experiments.benchmark.cli import DEFAULTS, UsageError, select_entries
from experiments.benchmark.entries import AgentEntry, split_entry
from experiments.benchmark.errors import SetupError, WorkerStartError
from experiments.benchmark.families import FAMILIES
from experiments.benchmark.metrics import summarize
from experiments.benchmark.report import markdown_table, summary_row, write_report
from experiments.benchmark.rollout import EpisodeRecord
from experiments.benchmark.runner import agent_labels, make_tasks, run_benchmark
from experiments.benchmark.store import (
    EPISODES_JSONL,
    RunStore,
    code_fingerprint,
    compare_runs,
    param_differences,
    prepare,
    record_key,
)

EXIT_OK, EXIT_ERRORS, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def compare(out: Path, other: Path) -> int:
    """``--compare``: print whether two runs hold the same results; 0 if so, 1 if not."""
    same, lines = compare_runs(out, other)
    print(f"{out} vs {other}: " + ("the same results" if same else "the results DIFFER"))
    for line in lines:
        print(f"  {line}")
    return EXIT_OK if same else EXIT_ERRORS


def _old_entry(agent: dict[str, Any]) -> AgentEntry:
    """The entry of one ``run.json`` agent (``entry`` is there only with a variant)."""
    name, variant = split_entry(str(agent.get("entry", agent["name"])))
    return AgentEntry(name, variant, dict(agent.get("options") or {}))


def _resolve(args: argparse.Namespace, old: dict[str, Any] | None) -> tuple[list[AgentEntry], dict[str, Any]]:
    """The agents and the record-making parameters: flags, else ``run.json`` (resume), else defaults."""
    old_entries = [_old_entry(a) for a in (old or {}).get("agents") or [] if isinstance(a, dict)]
    if args.agents is None and old_entries:
        args.agents = [e.spec for e in old_entries]
    if args.agent_options is None:
        old_options = {e.spec: e.user_options() for e in old_entries}
        args.agent_options = {k: v for k, v in old_options.items() if v} if old else DEFAULTS["agent_options"]
    entries = select_entries(args)
    labels = agent_labels(entries)
    params: dict[str, Any] = {
        "agents": [
            {
                "label": label,
                "name": e.name,
                "options": dict(e.options),
                **({"entry": e.spec} if e.variant else {}),
            }
            for e, label in zip(entries, labels, strict=True)
        ],
        "families": args.families or (old or {}).get("families") or list(FAMILIES),
        "code": code_fingerprint(),
    }
    for key in ("episodes", "seed"):
        given = getattr(args, key)
        params[key] = given if given is not None else (old or {}).get(key, DEFAULTS[key])
    unknown = [f for f in params["families"] if f not in FAMILIES]
    if unknown:
        raise UsageError(
            f"unknown family {', '.join(unknown)} in the run; valid families are: {', '.join(FAMILIES)}"
        )
    return entries, params


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """``SIGTERM`` (a scheduler, ``kill``) ends the run like Ctrl-C: outputs kept, resumable."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _warnings_as_lines() -> Iterator[None]:
    def show(
        message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None
    ) -> None:
        print(f"warning: {message}", file=sys.stderr, flush=True)

    with warnings.catch_warnings():
        warnings.simplefilter("always", RuntimeWarning)
        warnings.showwarning = show
        yield


def _error_kinds(records: Sequence[EpisodeRecord]) -> str:
    kinds: Counter[str] = Counter()
    for r in records:
        text = r.error or ""
        kinds[
            "timed out"
            if text.startswith("timeout:")
            else "worker died"
            if text.startswith("worker died")
            else "raised"
        ] += 1
    return ", ".join(f"{n} {k}" for k, n in kinds.most_common())


def run(args: argparse.Namespace, prog: str) -> int:
    """Run (or resume) the sweep of ``args`` in ``args.out``; the exit status."""
    out: Path = args.out
    store: RunStore = prepare(out, resume=args.resume, overwrite=args.overwrite)  # before anything slow
    old = store.read_params() if args.resume else None
    if args.resume and old is None:
        print(f"note: {out} holds no run yet: starting a new one", file=sys.stderr)
    if args.backend == "ray":
        from experiments.benchmark.ray_backend import check_address, import_ray

        try:
            import_ray()
        except ImportError as exc:
            raise SetupError(str(exc)) from None
        if args.address is not None:
            check_address(args.address)
    specs, params = _resolve(args, old)
    if old is not None:
        diffs = param_differences(old, params)
        if diffs:
            raise SetupError(
                f"cannot resume {out}: the run's parameters differ: {'; '.join(diffs)} "
                "(run with the same ones, or --overwrite to start again)"
            )
    planned = {t.key for t in make_tasks(specs, params["families"], params["episodes"], params["seed"])}
    done = [r for r in store.load() if record_key(r) in planned] if old is not None else []
    if args.retry_errors:
        done = [r for r in done if r.outcome != "error"]
    names = [a["label"] for a in params["agents"]]
    workers = (
        args.workers if args.workers is not None else (None if args.backend == "ray" else os.cpu_count() or 1)
    )
    runtime = {
        "backend": args.backend, "workers": workers, "address": args.address,
        "chunk_size": args.chunk_size, "episode_timeout": args.episode_timeout,
    }  # fmt: skip
    if args.overwrite:
        store.clear()
    store.write_params(params, runtime)
    in_process = workers == 0 and args.backend == "pool"
    timeout_text = (
        "no episode timeout (in-process)" if in_process else f"episode timeout {args.episode_timeout:g} s"
    )
    print(
        f"benchmark: agents {names}, families {params['families']}, {params['episodes']} episodes each, "
        f"seed {params['seed']}, backend {args.backend}, {workers if workers is not None else 'all cluster'} "
        f"workers, {timeout_text} -> {out}"
    )
    if old is not None:
        print(f"resuming: {len(done)} of {len(planned)} episodes done, {len(planned) - len(done)} to run")
    t0 = time.perf_counter()
    store.open()
    interrupted: str | None = None
    try:
        with _sigterm_as_interrupt(), _warnings_as_lines():
            run_benchmark(
                specs, params["families"], params["episodes"], seed=params["seed"], workers=workers,
                backend=args.backend, address=args.address, progress=not args.no_progress,
                chunk_size=args.chunk_size, check=False, episode_timeout=args.episode_timeout,
                on_record=store.append, skip={record_key(r) for r in done},
            )  # fmt: skip
    except KeyboardInterrupt:
        interrupted = "interrupted"
    except WorkerStartError as exc:
        interrupted = f"stopped: {exc}"
    finally:
        store.close()
    wall = time.perf_counter() - t0
    records = [r for r in store.load() if record_key(r) in planned]
    meta = {
        "agents": ",".join(names), "families": ",".join(params["families"]), "episodes": params["episodes"],
        "seed": params["seed"], "backend": args.backend, "workers": workers, "wall_s": round(wall, 1),
        "episodes done": f"{len(records)}/{len(planned)}",
    }  # fmt: skip
    if any(a["options"] for a in params["agents"]):
        meta["agent_options"] = {a["label"]: a["options"] for a in params["agents"] if a["options"]}
    if interrupted is not None:
        write_report(records, out, meta={**meta, "complete": False}, plots=False, agents=names,
                     families=params["families"])  # fmt: skip
        print(
            f"\n{interrupted}: {len(records)} of {len(planned)} episodes done, kept in {out / EPISODES_JSONL}; "
            f"summary of those in {out / 'summary.md'}\nresume with: {prog} --out {out} --resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED if interrupted == "interrupted" else EXIT_ERRORS
    paths = write_report(
        records, out, meta=meta, plots=not args.no_plots, agents=names, families=params["families"]
    )
    summaries = summarize(
        records, pool_families=len(params["families"]) > 1, agents=names, families=params["families"]
    )
    for family in [*params["families"], "all"]:
        rows = [summary_row(s) for s in summaries if s.family == family]
        if rows:
            print(f"\n## {family}\n")
            print(markdown_table(rows))
    errored = [r for r in records if r.outcome == "error"]
    print(f"\n{len(records)} episodes in {wall:.1f} s; wrote {', '.join(str(p) for p in paths.values())}")
    if errored:
        print(
            f"error: {len(errored)} of {len(records)} episodes errored ({_error_kinds(errored)}); "
            f"they are not counted as trials: see {out / 'summary.md'} (Errors)",
            file=sys.stderr,
        )
        return EXIT_ERRORS
    return EXIT_OK
