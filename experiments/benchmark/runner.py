"""Run many episodes in parallel: a local process pool or a Ray cluster.

    records = run_benchmark([("gp_smpc", {}), ("mpc", {})], ["blocking", "noisy"],
                            episodes=100, seed=0, workers=8, backend="pool")

Every (agent, family, seed) is one :class:`Task`; tasks are grouped in chunks of consecutive
episodes of the same agent and family (a worker builds that env and agent once, see
:mod:`experiments.benchmark.rollout`). Each episode depends only on its (agent, options, family,
seed), so the records are the same whatever the backend, worker count or chunking: they are
returned sorted by (agent, family, seed); only the timing fields
(:data:`~experiments.benchmark.rollout.TIMING_FIELDS`) differ between runs.

Workers limit BLAS/OpenMP and torch to one thread (:func:`agents.threads.limit_threads`) and
render headless (``SDL_VIDEODRIVER=offscreen``): the problems are small, and threads only
compete with the other workers. With ``workers=0`` the episodes run in the calling process,
under the same thread limit, which is lifted when the run ends. The pool uses the ``spawn`` start method (no fork of a parent
that may hold torch/OpenMP/Ray threads): a script that calls :func:`run_benchmark` must do so
under ``if __name__ == "__main__":``. A worker that dies (or a task that cannot start) turns its
episodes into ``error`` records with a warning; it does not stop the sweep.

Ray (``pip install -e ".[distributed]"``): ``address=None`` starts a local Ray with ``workers``
CPUs; ``address="auto"`` (or ``"ray://host:10001"``) joins a running cluster, see
``gp-overtake bench --help``. Each chunk is a ``@ray.remote`` task with one CPU.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Literal, get_args

from agents.threads import limit_threads
from experiments.benchmark.families import episode_seeds, get_family
from experiments.benchmark.rollout import EpisodeRecord, options_key, record_episode

Backend = Literal["pool", "ray"]
BACKENDS: tuple[Backend, ...] = get_args(Backend)
AgentSpec = tuple[str, Mapping[str, Any]]
"""``(registered agent name, options)``."""
WORKER_ENV = {
    "SDL_VIDEODRIVER": "offscreen",
    "PYGAME_HIDE_SUPPORT_PROMPT": "1",
    "MPLBACKEND": "Agg",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
"""Environment of the workers (defaults set when a worker starts)."""


@dataclass(frozen=True)
class Task:
    """One episode to run: which agent (and how to import it), which family and seed."""

    label: str
    """The record's ``agent`` label."""
    agent_name: str
    options: Mapping[str, Any]
    target: str
    """The registry entry (``"module:Class"``) of ``agent_name``, for workers that lack it."""
    family: str
    seed: int


# --- worker side ---------------------------------------------------------------------------
def _init_worker() -> None:
    for key, value in WORKER_ENV.items():
        os.environ.setdefault(key, value)
    limit_threads(1)  # for the whole life of the worker


def run_chunk(tasks: Sequence[Task]) -> list[dict[str, Any]]:
    """Run ``tasks`` in this worker process; the records as dicts (picklable everywhere).

    Sets the worker's environment defaults and keeps its thread limit (pool and Ray workers).
    """
    _init_worker()
    return run_tasks(tasks, repin=True)


def run_tasks(tasks: Sequence[Task], repin: bool = False) -> list[dict[str, Any]]:
    """Run ``tasks`` one after the other; with ``repin`` re-apply the one-thread limit after each."""
    import agents

    out = []
    for task in tasks:
        if task.agent_name not in agents.AGENTS and task.target:
            agents.register(task.agent_name, task.target)  # registered in the parent only (e.g. by a test)
        record = record_episode(task.agent_name, task.options, task.family, task.seed, label=task.label)
        out.append(record.to_dict())
        if repin:
            limit_threads(1)  # an agent may have imported torch meanwhile
    return out


# --- parent side ---------------------------------------------------------------------------
def agent_labels(agent_specs: Sequence[AgentSpec]) -> list[str]:
    """Record labels: the agent's name, or ``name{options}`` when a name is listed twice."""
    names = [name for name, _ in agent_specs]
    labels = []
    for name, options in agent_specs:
        labels.append(name if names.count(name) == 1 else f"{name}{options_key(options)}")
    if len(set(labels)) != len(labels):
        raise ValueError(f"agents listed twice with the same options: {labels}")
    return labels


def check_agent(name: str, options: Mapping[str, Any] | None = None) -> None:
    """Build the agent once on the paper scenario: raises if it is unknown, broken or misconfigured."""
    import agents

    env = get_family("paper").make_env()
    try:
        agents.make(name, env, **dict(options or {}))
    finally:
        env.close()


def available_agents(names: Iterable[str] | None = None) -> tuple[list[str], dict[str, str]]:
    """Registered agents that can be built (``names``: default all): ``(ok, {name: reason})``."""
    import agents

    ok, skipped = [], {}
    for name in list(names) if names is not None else list(agents.AGENTS):
        try:
            check_agent(name)
        except Exception as exc:
            skipped[name] = f"{type(exc).__name__}: {exc}"
        else:
            ok.append(name)
    return ok, skipped


def make_tasks(
    agent_specs: Sequence[AgentSpec], families: Sequence[str], episodes: int, seed: int
) -> list[Task]:
    """One task per (agent, family, episode seed), in that order."""
    import agents

    labels = agent_labels(agent_specs)
    tasks: list[Task] = []
    for (name, options), label in zip(agent_specs, labels, strict=True):
        target = agents.AGENTS.get(name, "")
        for family in families:
            for s in episode_seeds(seed, family, episodes):
                tasks.append(
                    Task(
                        label=label, agent_name=name, options=dict(options), target=target,
                        family=get_family(family).name, seed=s,
                    )
                )  # fmt: skip
    return tasks


def _chunks(tasks: list[Task], workers: int, chunk_size: int | None) -> list[list[Task]]:
    if chunk_size is None:
        # ~4 chunks per worker for load balance, at most 25 episodes each (progress updates).
        chunk_size = max(1, min(25, math.ceil(len(tasks) / (4 * max(workers, 1)))))
    out: list[list[Task]] = []
    for task in tasks:  # consecutive tasks of one (agent, family) share a chunk
        last = out[-1][-1] if out else None
        if (
            last is not None
            and len(out[-1]) < chunk_size
            and (last.label, last.family) == (task.label, task.family)
        ):
            out[-1].append(task)
        else:
            out.append([task])
    return out


def _error_records(chunk: Sequence[Task], exc: BaseException) -> list[dict[str, Any]]:
    text = f"{type(exc).__name__}: {exc}"
    warnings.warn(
        f"benchmark worker failed on {len(chunk)} episodes ({text}); recorded as errors. With the pool "
        "backend, call run_benchmark from a script under `if __name__ == '__main__':` (spawn start method).",
        RuntimeWarning,
        stacklevel=3,
    )
    return [
        EpisodeRecord(
            agent=t.label, family=t.family, seed=t.seed, outcome="error", agent_name=t.agent_name,
            agent_options=dict(t.options), error=f"worker failed: {text}",
        ).to_dict()
        for t in chunk
    ]  # fmt: skip


def run_benchmark(
    agents: Sequence[AgentSpec | str],
    families: Sequence[str],
    episodes: int,
    seed: int = 0,
    workers: int | None = None,
    backend: Backend = "pool",
    address: str | None = None,
    progress: bool = True,
    chunk_size: int | None = None,
    check: bool = True,
) -> list[EpisodeRecord]:
    """Run ``episodes`` seeded episodes of every family for every agent; records sorted by (agent, family, seed).

    ``agents``: ``(name, options)`` pairs (or bare names); ``workers``: processes (pool) or CPUs of a
    local Ray (default ``os.cpu_count()``); ``workers=0`` runs in this process (no pool). With
    ``check`` every agent is built once here first, so an unknown agent or option fails fast.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    specs: list[AgentSpec] = [(a, {}) if isinstance(a, str) else (a[0], dict(a[1] or {})) for a in agents]
    families = [get_family(f).name for f in families]
    if check:
        for name, options in specs:
            check_agent(name, options)
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    tasks = make_tasks(specs, families, episodes, seed)
    chunks = _chunks(tasks, workers, chunk_size)

    from tqdm.auto import tqdm

    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not progress, dynamic_ncols=True)
    try:
        if not tasks:
            dicts: list[dict[str, Any]] = []
        elif backend == "ray":
            dicts = _run_ray(chunks, workers, address, bar)
        elif workers == 0:  # in this process: one thread for the run, restored afterwards
            dicts = []
            with limit_threads(1):
                for chunk in chunks:
                    dicts.extend(run_tasks(chunk))
                    bar.update(len(chunk))
        else:
            dicts = _run_pool(chunks, workers, bar)
    finally:
        bar.close()
    records = [EpisodeRecord.from_dict(d) for d in dicts]
    records.sort(key=lambda r: (r.agent, r.family, r.seed))
    return records


def _run_pool(chunks: list[list[Task]], workers: int, bar: Any) -> list[dict[str, Any]]:
    """Run the chunks in a spawn pool; chunks lost to a dying worker are retried in isolation.

    A worker that dies (segfault, ``os._exit``) breaks the whole pool: every unfinished chunk
    fails. Those are rerun one at a time, each in a fresh single-process pool, so only the
    chunk that really kills its worker ends up as ``error`` records.
    """
    import multiprocessing
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")
    out: list[dict[str, Any]] = []
    broken: list[list[Task]] = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
        futures = {pool.submit(run_chunk, chunk): chunk for chunk in chunks}
        for future in as_completed(futures):
            chunk = futures[future]
            try:
                out.extend(future.result())
            except BrokenProcessPool:
                broken.append(chunk)
                continue
            except Exception as exc:  # e.g. a task that cannot be pickled: record, don't crash
                out.extend(_error_records(chunk, exc))
            bar.update(len(chunk))
    for chunk in broken:
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_init_worker) as pool:
            try:
                out.extend(pool.submit(run_chunk, chunk).result())
            except Exception as exc:  # this chunk kills its worker
                out.extend(_error_records(chunk, exc))
        bar.update(len(chunk))
    return out


def _run_ray(chunks: list[list[Task]], workers: int, address: str | None, bar: Any) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "the Ray backend needs ray: pip install -e '.[distributed]' (or pip install 'ray>=2.30')"
        ) from exc
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "runtime_env": {"env_vars": dict(WORKER_ENV)},
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
        }
        if address is None:
            kwargs["num_cpus"] = max(workers, 1)
        else:
            kwargs["address"] = address
        ray.init(**kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_chunk)
        pending = {remote.remote(chunk): chunk for chunk in chunks}
        out: list[dict[str, Any]] = []
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                chunk = pending.pop(ref)
                try:
                    out.extend(ray.get(ref))
                except Exception as exc:  # a task or its worker failed
                    out.extend(_error_records(chunk, exc))
                bar.update(len(chunk))
        return out
    finally:
        if started:
            ray.shutdown()
