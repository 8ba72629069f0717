"""Run many episodes in parallel: a local process pool or a Ray cluster.

    records = run_benchmark([("gp_smpc", {}), ("mpc", {})], ["blocking", "noisy"],
                            episodes=100, seed=0, workers=8, backend="pool")

Every (agent, family, seed) is one :class:`~experiments.benchmark.tasks.Task`; tasks are grouped
in chunks of consecutive episodes of the same agent and family (a worker builds that env and
agent once, see :mod:`experiments.benchmark.rollout`). Each episode depends only on its (agent,
options, family, seed), so the records are the same whatever the backend, worker count or
chunking: they are returned sorted by (agent, family, seed); only the timing fields
(:data:`~experiments.benchmark.rollout.TIMING_FIELDS`) differ between runs.

Faults stay with the episode that caused them (:mod:`experiments.benchmark.supervisor`): an
agent that raises gets an ``error`` record; an episode running over ``episode_timeout`` seconds
gets its worker killed and an ``error`` record; a worker that dies has its episode retried once
(a second death: an ``error`` record). ``on_record`` is called in this process with every record
as it arrives (the command line appends it to ``episodes.jsonl``); ``skip`` names episodes
already done (a resumed run).

Workers limit BLAS/OpenMP and torch to one thread (:func:`agents.threads.limit_threads`) and
render headless (``SDL_VIDEODRIVER=offscreen``): the problems are small, and threads only
compete with the other workers. With ``workers=0`` the episodes run in the calling process,
under the same thread limit, which is lifted when the run ends; there is no timeout then (a hung
agent hangs the caller). The pool (:mod:`experiments.benchmark.pool`) uses the ``spawn`` start
method: a script that calls :func:`run_benchmark` must do so under ``if __name__ == "__main__":``.

Ray (``pip install -e ".[distributed]"``, :mod:`experiments.benchmark.ray_backend`):
``address=None`` starts a local Ray with ``workers`` CPUs; ``address="auto"`` (or
``"ray://host:10001"``) joins a running cluster, see ``gp-overtake bench --help``. Each worker is
a single-CPU actor.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import Any, Literal, get_args

from agents.threads import limit_threads
from experiments.benchmark.entries import AgentEntry, parse_entry
from experiments.benchmark.families import FAMILIES, Family, episode_seeds, get_family
from experiments.benchmark.rollout import EpisodeRecord, options_key
from experiments.benchmark.tasks import WORKER_ENV, Key, Task, run_task

__all__ = [
    "BACKENDS", "DEFAULT_EPISODE_TIMEOUT", "WORKER_ENV", "AgentLike", "AgentSpec", "Backend", "Key", "Task",
    "agent_labels", "as_entry", "available_agents", "check_agent", "make_tasks", "run_benchmark", "run_tasks",
]  # fmt: skip

Backend = Literal["pool", "ray"]
BACKENDS: tuple[Backend, ...] = get_args(Backend)
AgentSpec = tuple[str, Mapping[str, Any]]
"""``(registered agent name, options)``."""
AgentLike = AgentSpec | AgentEntry | str
"""What names an agent of a run (:func:`as_entry`)."""
DEFAULT_EPISODE_TIMEOUT = 300.0
"""Seconds one episode may take before its worker is killed (the slowest agent needs ~10 s)."""


def run_tasks(tasks: Sequence[Task], repin: bool = False) -> list[dict[str, Any]]:
    """Run ``tasks`` one after the other in this process; with ``repin`` re-apply the thread limit after each."""
    return [run_task(task, repin=repin) for task in tasks]


def as_entry(agent: AgentLike) -> AgentEntry:
    """An :class:`~experiments.benchmark.entries.AgentEntry` of ``agent``: an entry, ``(name, options)``
    or a string (``"gp_smpc"``, ``"gp_smpc:hard"``)."""
    if isinstance(agent, AgentEntry):
        return agent
    if isinstance(agent, str):
        return parse_entry(agent)
    name, options = agent
    return AgentEntry(name, None, dict(options or {}))


def agent_labels(agent_specs: Sequence[AgentLike]) -> list[str]:
    """Record labels: the entry's label (``gp_smpc``, ``gp_smpc[hard]``), followed by its options
    (``gp_smpc{"beta": 0.99}``) when that label is listed twice."""
    entries = [as_entry(a) for a in agent_specs]
    bases = [e.label for e in entries]
    labels = [
        base if bases.count(base) == 1 else f"{base}{options_key(e.user_options())}"
        for base, e in zip(bases, entries, strict=True)
    ]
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
    agent_specs: Sequence[AgentLike], families: Sequence[str | Family], episodes: int, seed: int
) -> list[Task]:
    """One task per (agent, family, episode seed), in that order.

    A :class:`~experiments.benchmark.families.Family` that is not the registered one of its name
    (e.g. a cell of a sweep) travels with its tasks, so that every worker can build it.
    """
    import agents

    entries = [as_entry(a) for a in agent_specs]
    labels = agent_labels(entries)
    tasks: list[Task] = []
    for entry, label in zip(entries, labels, strict=True):
        target = agents.AGENTS.get(entry.name, "")
        for family in families:
            fam = get_family(family)
            definition = None if FAMILIES.get(fam.name) == fam else fam
            for s in episode_seeds(seed, fam, episodes):
                tasks.append(
                    Task(
                        label=label, agent_name=entry.name, options=dict(entry.options), target=target,
                        family=fam.name, seed=s, family_def=definition,
                    )
                )  # fmt: skip
    return tasks


def _chunks(tasks: list[Task], workers: int, chunk_size: int | None) -> list[list[Task]]:
    if chunk_size is None:
        # ~4 chunks per worker for load balance, at most 25 episodes each.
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


def check_run_options(
    backend: str, address: str | None, workers: int | None, chunk_size: int | None, timeout: float | None
) -> None:
    """Raise ``ValueError`` for options that cannot work together (the command line checks the same)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("an address is for the Ray backend (--backend ray); the pool runs on this machine")
    if workers is not None and workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    if chunk_size is not None and chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    if timeout is not None and not timeout > 0:
        raise ValueError(f"episode_timeout must be > 0 (or None for no limit), got {timeout}")


def run_benchmark(
    agents: Sequence[AgentLike],
    families: Sequence[str | Family],
    episodes: int,
    seed: int = 0,
    workers: int | None = None,
    backend: Backend = "pool",
    address: str | None = None,
    progress: bool = True,
    chunk_size: int | None = None,
    check: bool = True,
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT,
    on_record: Callable[[EpisodeRecord], None] | None = None,
    skip: Collection[Key] = (),
) -> list[EpisodeRecord]:
    """Run ``episodes`` seeded episodes of every family for every agent; the new records sorted by (agent, family, seed).

    ``agents``: ``(name, options)`` pairs, entries (:mod:`~experiments.benchmark.entries`) or strings
    (``"mpc"``, ``"gp_smpc:hard"``); ``families``: names or :class:`Family` objects; ``workers``: processes (pool) or actors
    (Ray; default: ``os.cpu_count()`` here, the cluster's CPUs with an ``address``); ``workers=0``
    runs in this process (no pool, no timeout). With ``check`` every agent is built once here
    first, so an unknown agent or option fails fast. ``episode_timeout``: seconds per episode
    (None: no limit). ``on_record`` gets each record as it arrives; episodes in ``skip`` (keys
    ``(label, family, seed)``) are not run. On ``KeyboardInterrupt`` the workers are killed and
    the interrupt propagates (what ``on_record`` got is all there is).
    """
    check_run_options(backend, address, workers, chunk_size, episode_timeout)
    entries = [as_entry(a) for a in agents]
    fams = [get_family(f) for f in families]
    if check:
        for entry in entries:
            check_agent(entry.name, entry.options)
    done = set(skip)
    tasks = [t for t in make_tasks(entries, fams, episodes, seed) if t.key not in done]

    from tqdm.auto import tqdm

    records: list[EpisodeRecord] = []
    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not progress, dynamic_ncols=True)

    def collect(task: Task, data: dict[str, Any]) -> None:
        record = EpisodeRecord.from_dict(data)
        records.append(record)
        if on_record is not None:
            on_record(record)
        bar.update(1)

    try:
        if tasks:
            _execute(tasks, backend, workers, address, chunk_size, episode_timeout, collect)
    finally:
        bar.close()
    records.sort(key=lambda r: (r.agent, r.family, r.seed))
    return records


def _execute(
    tasks: list[Task],
    backend: Backend,
    workers: int | None,
    address: str | None,
    chunk_size: int | None,
    timeout: float | None,
    collect: Callable[[Task, dict[str, Any]], None],
) -> None:
    from experiments.benchmark.supervisor import supervise

    if backend == "ray":
        from experiments.benchmark.ray_backend import RayBackend

        ray_backend = RayBackend(workers, address)
        chunks = _chunks(tasks, ray_backend.workers, chunk_size)
        supervise(ray_backend, chunks, ray_backend.workers, collect, timeout=timeout)
    elif workers == 0:  # in this process: one thread for the run, restored afterwards
        with limit_threads(1):
            for task in tasks:
                collect(task, run_task(task, repin=False))
    else:
        from experiments.benchmark.pool import PoolBackend

        n = (os.cpu_count() or 1) if workers is None else workers
        supervise(PoolBackend(), _chunks(tasks, n, chunk_size), n, collect, timeout=timeout)
