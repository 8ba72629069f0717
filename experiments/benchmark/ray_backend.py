"""The Ray backend: one single-CPU actor per worker, on a local Ray or a cluster.

An actor (:class:`EpisodeActor`) runs one episode per method call; the parent keeps an actor's
chunk and submits its episodes one call at a time, the next when the last one's record is in, so
it knows which episode every actor is running (with more calls queued, an actor that dies can
take the already computed but not yet delivered result of the previous call with it, and the
wrong episode would be blamed) (see :mod:`experiments.benchmark.supervisor`): a hung
episode gets its actor killed (``ray.kill``), a dead actor (segfault, OOM kill, lost node) gets
its episode retried once on another actor.

``address=None`` starts a local Ray with ``workers`` CPUs; ``"auto"``, ``"HOST:PORT"`` or
``"ray://HOST:PORT"`` joins a running cluster, and the number of actors defaults to the
cluster's CPUs. Before joining, :func:`check_address` makes sure the address answers (a TCP
connection within :data:`CONNECT_TIMEOUT_S`): a wrong address fails in seconds, not after
Ray's own minute of retries.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.benchmark.errors import SetupError
from experiments.benchmark.supervisor import Event
from experiments.benchmark.tasks import WORKER_ENV, Task, init_worker, run_task

CONNECT_TIMEOUT_S = 3.0
INSTALL_HINT = "the Ray backend needs ray: pip install -e '.[distributed]' (or pip install 'ray>=2.30')"


def import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    return ray


def _auto_address() -> str | None:
    """What Ray's ``address="auto"`` finds: ``RAY_ADDRESS``, else the running local cluster's file."""
    env = os.environ.get("RAY_ADDRESS")
    if env and env != "auto":
        return env
    current = Path(os.environ.get("RAY_TMPDIR", "/tmp")) / "ray" / "ray_current_cluster"
    try:
        text = current.read_text().strip()
    except OSError:
        return None
    return text or None


def check_address(address: str) -> None:
    """Raise :class:`SetupError` unless the Ray address answers within :data:`CONNECT_TIMEOUT_S`."""
    target = _auto_address() if address == "auto" else address
    if target is None:
        raise SetupError(
            "--address auto: no running Ray cluster found on this machine (start one with "
            "`ray start --head`, or give its address)"
        )
    hostport = target.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise SetupError(f"Ray address {address!r}: expected HOST:PORT, ray://HOST:PORT or auto")
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        shown = address if target == address else f"{address} ({target})"
        raise SetupError(
            f"the Ray cluster at {shown} does not answer ({type(exc).__name__}: {exc}); "
            "is `ray start --head` running there?"
        ) from None


class EpisodeActor:
    """A worker as a Ray actor: ``ready()`` once, then ``run(task)`` per episode."""

    def __init__(self) -> None:
        with contextlib.suppress(ValueError):  # ValueError: not the actor process's main thread
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's: it kills the actors
        init_worker()
        import agents  # noqa: F401  (start-up, not the first episode's time)

    def ready(self) -> int:
        return os.getpid()

    def run(self, task: Task) -> dict[str, Any]:
        return run_task(task)


class _Actor:
    def __init__(self, handle: Any, ready_ref: Any) -> None:
        self.handle = handle
        self.ready_ref: Any = ready_ref
        self.ref: Any = None
        """The call running now."""
        self.queue: deque[Task] = deque()
        """The rest of its chunk, submitted one at a time."""

    def next(self) -> None:
        self.ref = self.handle.run.remote(self.queue.popleft()) if self.queue else None


def _reason(exc: BaseException) -> str:
    first = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {first[0] if first else ''}".strip()


class RayBackend:
    """Episodes as Ray actor calls (see the module doc)."""

    startup_timeout: float | None = None  # an actor may wait for a free CPU on a busy cluster

    def __init__(self, workers: int | None, address: str | None) -> None:
        self.ray = ray = import_ray()
        self._started = False
        if not ray.is_initialized():
            if address is not None:
                check_address(address)
            kwargs: dict[str, Any] = {
                "runtime_env": {"env_vars": dict(WORKER_ENV)},
                "include_dashboard": False,
                "log_to_driver": False,
                "configure_logging": False,
            }
            if address is None:
                kwargs["num_cpus"] = max(workers or os.cpu_count() or 1, 1)
            else:
                kwargs["address"] = address
            try:
                ray.init(**kwargs)
            except Exception as exc:  # e.g. a cluster of another Ray version: one line, not a traceback
                where = f"join the Ray cluster at {address}" if address else "start a local Ray"
                raise SetupError(f"cannot {where}: {_reason(exc)}") from exc
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(int(workers) if workers else cpus, 1)
        self._cls = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(EpisodeActor)
        self._actors: list[_Actor] = []

    def start(self) -> _Actor:
        handle = self._cls.remote()
        actor = _Actor(handle, handle.ready.remote())
        self._actors.append(actor)
        return actor

    def submit(self, worker: _Actor, tasks: Sequence[Task]) -> None:
        worker.queue.extend(tasks)
        if worker.ref is None:
            worker.next()

    def wait(self, workers: Sequence[_Actor], timeout: float) -> list[tuple[Any, Event]]:
        ray = self.ray
        heads: dict[Any, _Actor] = {}
        for w in workers:
            head = w.ready_ref if w.ready_ref is not None else w.ref
            if head is not None:
                heads[head] = w
        if not heads:
            time.sleep(timeout)
            return []
        ready, _ = ray.wait(list(heads), num_returns=1, timeout=timeout)
        if ready:
            ready, _ = ray.wait(list(heads), num_returns=len(heads), timeout=0)
        events: list[tuple[Any, Event]] = []
        for ref in ready:
            w = heads[ref]
            events.extend((w, e) for e in self._collect(w))
        return events

    def _collect(self, w: _Actor) -> list[Event]:
        ray = self.ray
        if w.ready_ref is not None:
            try:
                ray.get(w.ready_ref)
            except Exception as exc:
                return [("died", _reason(exc))]
            w.ready_ref = None
            return [("ready", None)]
        ref = w.ref
        try:
            event: Event = ("done", ray.get(ref))
        except ray.exceptions.RayTaskError as exc:  # the call raised: that episode's error
            event = ("error", _reason(exc))
        except Exception as exc:  # the actor died (its process, its node) or was lost
            w.queue.clear()
            w.ref = None
            return [("died", _reason(exc))]
        w.next()
        return [event]

    def kill(self, worker: _Actor) -> None:
        with contextlib.suppress(Exception):  # already dead
            self.ray.kill(worker.handle, no_restart=True)
        if worker in self._actors:
            self._actors.remove(worker)

    def close(self, graceful: bool = True) -> None:
        for actor in list(self._actors):
            self.kill(actor)
        if self._started:
            self.ray.shutdown()
