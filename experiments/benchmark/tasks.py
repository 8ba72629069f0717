"""What a worker runs: a :class:`Task` is one episode; :func:`run_task` turns it into a record dict.

Shared by every backend (in-process, process pool, Ray actors); see :mod:`experiments.benchmark.runner`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from agents.threads import limit_threads
from experiments.benchmark.families import Family
from experiments.benchmark.rollout import EpisodeRecord, record_episode

WORKER_ENV = {
    "SDL_VIDEODRIVER": "offscreen",
    "PYGAME_HIDE_SUPPORT_PROMPT": "1",
    "MPLBACKEND": "Agg",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
"""Environment of the workers (defaults set when a worker starts)."""

Key = tuple[str, str, int]
"""``(agent label, family, seed)``: names one episode of a run."""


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
    family_def: Family | None = None
    """The family itself when it is not the registered one of that name (a sweep's cell)."""

    @property
    def key(self) -> Key:
        return (self.label, self.family, self.seed)

    def error_record(self, error: str) -> dict[str, Any]:
        """An ``error`` record of this episode (it did not run to its end), as a dict."""
        return EpisodeRecord(
            agent=self.label, family=self.family, seed=self.seed, outcome="error",
            agent_name=self.agent_name, agent_options=dict(self.options), error=error,
        ).to_dict()  # fmt: skip


def init_worker() -> None:
    """Set the worker's environment defaults and pin it to one BLAS/torch thread for its life."""
    for key, value in WORKER_ENV.items():
        os.environ.setdefault(key, value)
    limit_threads(1)


def run_task(task: Task, repin: bool = True) -> dict[str, Any]:
    """Run ``task`` in this process; its record as a dict. With ``repin`` re-apply the thread limit."""
    import agents

    if task.agent_name not in agents.AGENTS and task.target:
        agents.register(task.agent_name, task.target)  # registered in the parent only (e.g. by a test)
    try:
        family = task.family_def if task.family_def is not None else task.family
        record = record_episode(task.agent_name, task.options, family, task.seed, label=task.label)
        out = record.to_dict()
    except Exception as exc:  # record_episode only lets through what is not the agent's fault
        out = task.error_record(f"{type(exc).__name__}: {exc}")
    if repin:
        limit_threads(1)  # an agent may have imported torch meanwhile
    return out
