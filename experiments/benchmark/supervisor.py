"""Run episodes on workers that may hang or die: the scheduling the pool and Ray backends share.

The parent hands each worker a chunk of episodes (consecutive seeds of one agent and family, so
the worker builds that env and agent once) and keeps, per worker, the episodes it holds, in the
order it runs them, and when the first of them started. A backend (:class:`Backend`) starts,
feeds and kills workers and reports what they did as events:

* ``("ready", _)`` — the worker has started (its imports are done); it can take a chunk;
* ``("done", record)`` — its current episode finished: ``record`` is the record dict;
* ``("error", text)`` — its current episode raised outside the episode loop (an ``error`` record);
* ``("died", reason)`` — the worker process is gone (segfault, ``os._exit``, OOM kill, lost node).

The rules, which bound every fault to the episode that caused it:

* **timeout**: an episode running longer than ``timeout`` seconds gets its worker killed and an
  ``error`` record (``"timeout: ..."``); the rest of that worker's chunk goes back to the queue
  and a fresh worker takes its place;
* **dead worker**: the episode it was running is retried once, in whichever worker is free
  next; if that one dies too, the episode gets an ``error`` record (``"worker died: ..."``). The
  rest of its chunk had not started: back to the queue, not counted as tries;
* **workers that cannot start**: :data:`MAX_START_FAILURES` in a row (no worker became ready in
  between) abort the run with :class:`WorkerStartError`; what finished is kept.

``on_record(task, record)`` is called in the parent as each record arrives (any order). The
backend is closed (its workers killed) however :func:`supervise` ends, ``KeyboardInterrupt``
included.
"""

from __future__ import annotations

import time
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from experiments.benchmark.errors import WorkerStartError
from experiments.benchmark.tasks import Key, Task

Event = tuple[str, Any]
OnRecord = Callable[[Task, dict[str, Any]], None]
MAX_ATTEMPTS = 2
"""Runs of one episode whose worker died: the first and one retry."""
MAX_START_FAILURES = 3
"""Workers in a row that die (or do not get ready) before their first chunk: the run stops."""
POLL_S = 0.5
"""Longest wait for an event before the deadlines are checked again."""


class Backend(Protocol):
    """Starts, feeds and kills workers (see the module doc for the events)."""

    startup_timeout: float | None
    """Seconds a worker may take to get ready (None: no limit, e.g. a Ray actor waiting for a CPU)."""

    def start(self) -> Any: ...

    def submit(self, worker: Any, tasks: Sequence[Task]) -> None: ...

    def wait(self, workers: Sequence[Any], timeout: float) -> list[tuple[Any, Event]]: ...

    def kill(self, worker: Any) -> None: ...

    def close(self, graceful: bool = True) -> None: ...


@dataclass
class _Slot:
    worker: Any
    since: float
    """When it was started (until ready), then when its current episode started."""
    ready: bool = False
    inflight: deque[Task] = field(default_factory=deque)
    group: tuple[str, str] | None = None
    """(agent label, family) of its last chunk: its env and agent are cached."""


def _exit_text(reason: Any) -> str:
    return str(reason) if reason else "unknown reason"


def supervise(
    backend: Backend,
    chunks: Sequence[Sequence[Task]],
    workers: int,
    on_record: OnRecord,
    timeout: float | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> None:
    """Run every task of ``chunks`` on at most ``workers`` workers of ``backend`` (see the module doc)."""
    pending: deque[list[Task]] = deque(list(c) for c in chunks if c)
    remaining = sum(len(c) for c in pending)
    attempts: dict[Key, int] = {}
    slots: list[_Slot] = []
    start_failures = 0

    def emit(task: Task, record: dict[str, Any]) -> None:
        nonlocal remaining
        remaining -= 1
        on_record(task, record)

    def requeue(tasks: Sequence[Task]) -> None:
        if tasks:
            pending.appendleft(list(tasks))

    def pick(group: tuple[str, str] | None) -> list[Task]:
        for i, chunk in enumerate(pending):  # prefer a chunk whose env and agent the worker has
            if (chunk[0].label, chunk[0].family) == group:
                del pending[i]
                return chunk
        return pending.popleft()

    def drop(slot: _Slot, kill: bool) -> None:
        slots.remove(slot)
        if kill:
            backend.kill(slot.worker)

    def lost(slot: _Slot, reason: str) -> None:
        """``slot``'s worker died: retry its current episode once, requeue the others."""
        if not slot.inflight:
            return
        head, rest = slot.inflight[0], list(slot.inflight)[1:]
        requeue(rest)
        attempts[head.key] = attempts.get(head.key, 0) + 1
        where = f"{head.label} / {head.family} / seed {head.seed}"
        if attempts[head.key] < MAX_ATTEMPTS:
            warnings.warn(
                f"benchmark worker died running {where} ({reason}); retrying that episode once",
                RuntimeWarning,
                stacklevel=2,
            )
            requeue([head])
        else:
            warnings.warn(
                f"benchmark worker died again running {where} ({reason}); recorded as an error",
                RuntimeWarning,
                stacklevel=2,
            )
            emit(head, head.error_record(f"worker died: {reason} (also on the retry)"))

    completed = False
    try:
        while remaining > 0:
            now = clock()
            idle = sum(1 for s in slots if not s.inflight)
            while len(slots) < workers and len(pending) > idle:
                slots.append(_Slot(backend.start(), since=now))
                idle += 1
            for slot in slots:
                if slot.ready and not slot.inflight and pending:
                    chunk = pick(slot.group)
                    try:
                        backend.submit(slot.worker, chunk)
                    except (OSError, EOFError):  # the worker just died: its death is the next event
                        requeue(chunk)
                        continue
                    except Exception as exc:  # e.g. options that cannot be pickled: not the worker's fault
                        for task in chunk:
                            emit(
                                task,
                                task.error_record(f"cannot send to a worker: {type(exc).__name__}: {exc}"),
                            )
                        continue
                    slot.inflight.extend(chunk)
                    slot.group = (chunk[0].label, chunk[0].family)
                    slot.since = now
            if remaining <= 0:
                break
            wait = POLL_S
            for slot in slots:
                limit = timeout if slot.ready else backend.startup_timeout
                if limit is not None and (slot.inflight or not slot.ready):
                    wait = min(wait, slot.since + limit - now)
            events = backend.wait([s.worker for s in slots], max(wait, 0.0))
            now = clock()
            by_worker = {id(s.worker): s for s in slots}
            for worker, (kind, payload) in events:
                found = by_worker.get(id(worker))
                if found is None or found not in slots:
                    continue  # already dropped
                slot = found
                if kind == "ready":
                    slot.ready, slot.since = True, now
                    start_failures = 0
                elif kind in ("done", "error") and slot.inflight:
                    task = slot.inflight.popleft()
                    slot.since = now
                    emit(task, payload if kind == "done" else task.error_record(str(payload)))
                elif kind == "died":
                    drop(slot, kill=False)
                    if not slot.ready:
                        start_failures += 1
                        if start_failures >= MAX_START_FAILURES:
                            raise WorkerStartError(
                                f"{start_failures} benchmark workers in a row died before they could run "
                                f"anything (last: {_exit_text(payload)})"
                            )
                    lost(slot, _exit_text(payload))
            for slot in list(slots):
                if slot.ready and slot.inflight and timeout is not None and now - slot.since >= timeout:
                    drop(slot, kill=True)
                    head = slot.inflight.popleft()
                    requeue(list(slot.inflight))
                    emit(
                        head,
                        head.error_record(
                            f"timeout: the episode ran over {timeout:g} s (--episode-timeout); "
                            "its worker was killed"
                        ),
                    )
                elif (
                    not slot.ready
                    and backend.startup_timeout is not None
                    and now - slot.since >= backend.startup_timeout
                ):
                    drop(slot, kill=True)
                    start_failures += 1
                    if start_failures >= MAX_START_FAILURES:
                        raise WorkerStartError(
                            f"{start_failures} benchmark workers in a row did not start within "
                            f"{backend.startup_timeout:g} s"
                        )
        completed = True
    finally:
        backend.close(graceful=completed)
