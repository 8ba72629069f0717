"""The local backend: ``spawn``-started worker processes, each fed through its own pipe.

A worker (:func:`worker_main`) runs the chunks it receives one episode after the other and sends
each record back as soon as it is done, so the parent always knows which episode each worker is
running (see :mod:`experiments.benchmark.supervisor`). A worker ignores ``SIGINT`` (Ctrl-C in a
terminal reaches the whole process group: the parent decides, and kills its workers) and ends
itself within a second if its parent is gone (``kill -9`` of the parent leaves no orphans).

The ``spawn`` start method (no fork of a parent that may hold torch/OpenMP/Ray threads): a script
that runs the pool must do so under ``if __name__ == "__main__":``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Sequence
from multiprocessing.connection import Connection, wait
from typing import Any

from experiments.benchmark.supervisor import Event
from experiments.benchmark.tasks import Task, init_worker, run_task


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(0)


def worker_main(conn: Connection, parent_pid: int) -> None:
    """The worker process: ``("ready", pid)``, then per received chunk one ``("done", record)`` per episode."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    init_worker()
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    import agents  # noqa: F401  (the imports count as start-up, not as the first episode's time)

    try:
        conn.send(("ready", os.getpid()))
        while True:
            tasks = conn.recv()
            if tasks is None:
                return
            for task in tasks:
                conn.send(("done", run_task(task)))
    except (EOFError, OSError):  # the parent is gone or has closed the pipe
        return


def exit_reason(exitcode: int | None) -> str:
    """``exit code 3`` or ``killed by SIGSEGV``."""
    if exitcode is None:
        return "lost contact"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


class _Worker:
    def __init__(self, process: Any, conn: Connection) -> None:
        self.process = process
        self.conn = conn


class PoolBackend:
    """Worker processes on this machine (see the module doc)."""

    startup_timeout: float | None = 120.0

    def __init__(self) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []

    def start(self) -> _Worker:
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(
            target=worker_main, args=(child_conn, os.getpid()), daemon=True, name="benchmark-worker"
        )
        process.start()
        child_conn.close()
        worker = _Worker(process, parent_conn)
        self._workers.append(worker)
        return worker

    def submit(self, worker: _Worker, tasks: Sequence[Task]) -> None:
        worker.conn.send(list(tasks))

    def wait(self, workers: Sequence[_Worker], timeout: float) -> list[tuple[Any, Event]]:
        handles: dict[Any, _Worker] = {}
        for w in workers:
            handles[w.conn] = w
            handles[w.process.sentinel] = w
        if not handles:
            time.sleep(timeout)
            return []
        events: list[tuple[Any, Event]] = []
        seen: set[int] = set()
        for ready in wait(list(handles), timeout):
            w = handles[ready]
            if id(w) not in seen:
                seen.add(id(w))
                events.extend((w, e) for e in self._drain(w))
        return events

    def _drain(self, w: _Worker) -> list[Event]:
        out: list[Event] = []
        dead = False
        for _ in range(2):  # once more after the process is seen dead: what it sent before it died
            try:
                while w.conn.poll():
                    out.append(w.conn.recv())
            except (EOFError, OSError):
                dead = True
            if dead or w.process.is_alive():
                break
            dead = True
        if dead:
            w.process.join(1.0)
            out.append(("died", exit_reason(w.process.exitcode)))
            self._forget(w)
        return out

    def _forget(self, w: _Worker) -> None:
        if w in self._workers:
            self._workers.remove(w)
        w.conn.close()

    def kill(self, worker: _Worker) -> None:
        worker.process.kill()
        worker.process.join(2.0)
        self._forget(worker)

    def close(self, graceful: bool = True) -> None:
        """Stop every worker: asked to leave (``graceful``, all idle), else (or if slow to leave) killed."""
        workers, self._workers = self._workers, []
        if graceful:
            for w in workers:
                with contextlib.suppress(OSError, ValueError):
                    w.conn.send(None)
            deadline = time.monotonic() + 1.0
            for w in workers:
                w.process.join(max(deadline - time.monotonic(), 0.0))
        for w in workers:
            if w.process.is_alive():
                w.process.kill()
        for w in workers:
            w.process.join(2.0)
            w.conn.close()
