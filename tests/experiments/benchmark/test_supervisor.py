"""The scheduling rules of :mod:`experiments.benchmark.supervisor`, on a scripted backend and a fake clock.

No process is started: each fake worker runs its episodes by the script ``fates[seed]`` (one
entry per try: ``ok``, ``hang``, ``die``, ``raise``), so timeouts, deaths and retries are exact.
"""

from __future__ import annotations

import pytest

from experiments.benchmark.errors import WorkerStartError
from experiments.benchmark.supervisor import MAX_START_FAILURES, supervise
from experiments.benchmark.tasks import Task

EPISODE_S, DIE_AFTER_S, READY_S = 1.0, 0.5, 0.2


class FakeWorker:
    def __init__(self, n: int, now: float, dies_at_start: bool) -> None:
        self.n = n
        self.ready_at = None if dies_at_start else now + READY_S
        self.died_at = now + READY_S if dies_at_start else None
        self.ready = False
        self.queue: list[Task] = []
        self.since = now


class FakeBackend:
    startup_timeout = 30.0

    def __init__(self, fates: dict[int, list[str]], start_deaths: int = 0) -> None:
        self.now = 0.0
        self.fates = fates
        self.tries: dict[int, int] = {}
        self.started: list[FakeWorker] = []
        self.killed: list[FakeWorker] = []
        self.start_deaths = start_deaths
        self.closed: bool | None = None
        self.ran: list[tuple[int, int]] = []
        """(worker number, seed) of every try."""

    def clock(self) -> float:
        return self.now

    def start(self) -> FakeWorker:
        w = FakeWorker(len(self.started), self.now, dies_at_start=len(self.started) < self.start_deaths)
        self.started.append(w)
        return w

    def submit(self, w: FakeWorker, tasks) -> None:
        w.queue.extend(tasks)
        w.since = self.now
        self._begin(w)

    def _begin(self, w: FakeWorker) -> None:
        if w.queue:
            seed = w.queue[0].seed
            self.ran.append((w.n, seed))
            self.tries[seed] = self.tries.get(seed, 0) + 1

    def _fate(self, seed: int) -> str:
        script = self.fates.get(seed, ["ok"])
        return script[min(self.tries[seed], len(script)) - 1]

    def _next(self, w: FakeWorker) -> tuple[float, str]:
        if w.died_at is not None:
            return w.died_at, "died"
        if not w.ready:
            return w.ready_at, "ready"
        if not w.queue:
            return float("inf"), ""
        fate = self._fate(w.queue[0].seed)
        if fate == "hang":
            return float("inf"), ""
        if fate == "die":
            return w.since + DIE_AFTER_S, "died"
        return w.since + EPISODE_S, "error" if fate == "raise" else "done"

    def wait(self, workers, timeout):
        upcoming = [(*self._next(w), w) for w in workers]
        upcoming = [u for u in upcoming if u[1]]
        if not upcoming or min(u[0] for u in upcoming) > self.now + timeout:
            self.now += timeout
            return []
        t, kind, w = min(upcoming, key=lambda u: u[0])
        self.now = t
        if kind == "ready":
            w.ready = True
            return [(w, ("ready", None))]
        if kind == "died":
            return [(w, ("died", "exit code 3"))]
        task = w.queue.pop(0)
        w.since = self.now
        self._begin(w)
        if kind == "error":
            return [(w, ("error", "RuntimeError: boom"))]
        return [
            (
                w,
                (
                    "done",
                    {"agent": task.label, "family": task.family, "seed": task.seed, "outcome": "timeout"},
                ),
            )
        ]

    def kill(self, w: FakeWorker) -> None:
        self.killed.append(w)

    def close(self, graceful: bool = True) -> None:
        self.closed = graceful


def _chunk(seeds, label="a"):
    return [Task(label=label, agent_name=label, options={}, target="", family="f", seed=s) for s in seeds]


def _run(backend, chunks, workers=1, timeout=10.0):
    got = {}

    def on_record(task, record):
        assert task.seed not in got, "one record per episode"
        got[task.seed] = record

    supervise(backend, chunks, workers, on_record, timeout=timeout, clock=backend.clock)
    return got


def test_a_hung_episode_times_out_alone():
    backend = FakeBackend({2: ["hang"]})
    got = _run(backend, [_chunk([1, 2, 3])], timeout=10.0)
    assert got[1]["outcome"] == got[3]["outcome"] == "timeout"  # (the fake's normal outcome)
    assert got[2]["outcome"] == "error" and got[2]["error"].startswith("timeout: the episode ran over 10 s")
    assert len(backend.killed) == 1 and len(backend.started) == 2, "the hung worker is replaced"
    assert backend.tries == {1: 1, 2: 1, 3: 1}, "a timeout is not retried; the rest of the chunk runs once"
    assert backend.now == pytest.approx(READY_S + EPISODE_S + 10.0 + READY_S + EPISODE_S, abs=0.6)
    assert backend.closed is True


def test_a_dead_worker_costs_a_retry_of_its_own_episode_only():
    backend = FakeBackend({2: ["die", "ok"], 4: ["die", "die"]})
    with pytest.warns(RuntimeWarning) as warned:
        got = _run(backend, [_chunk([1, 2, 3, 4, 5])])
    messages = [str(w.message) for w in warned]
    assert sum("retrying that episode once" in m for m in messages) == 2
    assert sum("died again running a / f / seed 4" in m for m in messages) == 1
    assert all(got[s]["outcome"] != "error" for s in (1, 2, 3, 5))
    assert got[4]["outcome"] == "error" and got[4]["error"] == "worker died: exit code 3 (also on the retry)"
    assert backend.tries == {1: 1, 2: 2, 3: 1, 4: 2, 5: 1}, "only the episode that was running is tried again"


def test_an_episode_that_raises_outside_the_loop_is_an_error_record_and_the_worker_goes_on():
    backend = FakeBackend({1: ["raise"]})
    got = _run(backend, [_chunk([1, 2])])
    assert got[1]["error"] == "RuntimeError: boom" and got[2]["outcome"] == "timeout"
    assert len(backend.started) == 1 and not backend.killed


def test_workers_share_the_chunks_and_keep_their_agent():
    backend = FakeBackend({})
    chunks = [_chunk([1, 2], "a"), _chunk([3, 4], "b"), _chunk([5, 6], "a"), _chunk([7, 8], "b")]
    got = _run(backend, chunks, workers=2)
    assert sorted(got) == list(range(1, 9)) and len(backend.started) == 2
    by_worker = {}
    for n, seed in backend.ran:
        by_worker.setdefault(n, []).append(seed)
    assert sorted(map(sorted, by_worker.values())) == [[1, 2, 5, 6], [3, 4, 7, 8]], "affinity: same agent"


def test_workers_that_keep_dying_at_start_stop_the_run():
    backend = FakeBackend({}, start_deaths=100)
    with pytest.raises(WorkerStartError, match=f"{MAX_START_FAILURES} benchmark workers in a row"):
        _run(backend, [_chunk([1, 2])])
    assert backend.closed is False


def test_an_interrupt_kills_the_workers():
    backend = FakeBackend({})

    def on_record(task, record):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        supervise(backend, [_chunk([1, 2, 3])], 2, on_record, timeout=5.0, clock=backend.clock)
    assert backend.closed is False, "closed without waiting for the workers"
