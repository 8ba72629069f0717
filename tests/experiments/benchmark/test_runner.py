"""The parallel runner: reproducibility across runs, worker counts and backends; failures.

The tests that start a process pool or Ray are marked ``slow``.
"""

from __future__ import annotations

import csv
import importlib.util
import sys
import time

import pytest

import agents
from experiments.benchmark import episode_seeds, run_benchmark, summarize
from experiments.benchmark.report import write_episodes_csv
from experiments.benchmark.rollout import TIMING_FIELDS
from experiments.benchmark.runner import BACKENDS, Task, _chunks, agent_labels, make_tasks

AGENTS = [("rule", {}), ("idle", {}), ("mpc", {})]
FAMILIES = ["blocking", "passive"]
EPISODES = 3


def _comparable(records):
    return [r.comparable() for r in records]


def _csv_rows(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [{k: v for k, v in row.items() if k not in TIMING_FIELDS} for row in rows]


@pytest.fixture(scope="module")
def pool_two_workers():
    return run_benchmark(AGENTS, FAMILIES, EPISODES, seed=7, workers=2, progress=False)


@pytest.mark.slow  # a spawn pool: the workers import the agents' dependencies
def test_records_cover_every_agent_family_seed_sorted(pool_two_workers):
    records = pool_two_workers
    assert len(records) == len(AGENTS) * len(FAMILIES) * EPISODES
    keys = [(r.agent, r.family, r.seed) for r in records]
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    assert not [r for r in records if r.outcome == "error"]
    seeds = {(r.agent, r.family): set() for r in records}
    for r in records:
        seeds[(r.agent, r.family)].add(r.seed)
    for family in FAMILIES:
        assert len({frozenset(seeds[(a, family)]) for a, _ in AGENTS}) == 1, "all agents face the same seeds"


@pytest.mark.slow  # a spawn pool: the workers import the agents' dependencies
def test_same_run_twice_gives_the_same_csv_whatever_the_workers(pool_two_workers, tmp_path):
    # The second run differs in worker count (1 vs 2) and chunking (1 episode per task).
    again = run_benchmark(AGENTS, FAMILIES, EPISODES, seed=7, workers=1, chunk_size=1, progress=False)
    write_episodes_csv(pool_two_workers, tmp_path / "a.csv")
    write_episodes_csv(again, tmp_path / "b.csv")
    assert _csv_rows(tmp_path / "a.csv") == _csv_rows(tmp_path / "b.csv")
    assert _comparable(again) == _comparable(pool_two_workers)
    timing = [r.act_ms_median for r in again]
    assert all(t is not None and t > 0 for t in timing)


@pytest.mark.slow  # a spawn pool: the workers import the agents' dependencies
def test_in_process_run_matches_the_pool(pool_two_workers):
    inline = run_benchmark(AGENTS, FAMILIES, EPISODES, seed=7, workers=0, chunk_size=100, progress=False)
    assert _comparable(inline) == _comparable(pool_two_workers)


@pytest.mark.slow  # a spawn pool: the workers import the agents' dependencies
def test_a_different_seed_gives_different_episodes(pool_two_workers):
    other = run_benchmark([("rule", {})], ["blocking"], EPISODES, seed=8, workers=0, progress=False)
    mine = [r for r in pool_two_workers if r.agent == "rule" and r.family == "blocking"]
    assert {r.seed for r in other}.isdisjoint({r.seed for r in mine})


@pytest.mark.slow  # a spawn pool
def test_crashing_agent_is_recorded_and_the_sweep_goes_on(monkeypatch):
    # Registered in this process only: the runner passes the registry entry to its workers.
    monkeypatch.setitem(agents.AGENTS, "crash_test", "experiments.benchmark.testing:CrashAgent")
    records = run_benchmark(
        [("crash_test", {"crash_step": 5}), ("rule", {})], ["blocking"], 3, seed=0, workers=1, progress=False
    )
    crashed = [r for r in records if r.agent == "crash_test"]
    assert len(crashed) == 3 and all(r.outcome == "error" for r in crashed)
    assert all("crashed at step 5" in r.error for r in crashed)
    assert all(r.outcome != "error" for r in records if r.agent == "rule")
    summary = {s.agent: s for s in summarize(records)}
    assert summary["crash_test"].errors == 3 and summary["crash_test"].episodes == 3
    assert summary["crash_test"].n == 0, "errors are not trials"
    assert summary["crash_test"].success.n == 0 and summary["rule"].errors == 0


FAULT_TIMEOUT = 10.0
"""Generous: a worker's first episode also imports and builds its env and agent, which on a loaded
2-core machine took over 3 s and turned innocent episodes into timeouts."""
HANG_GUARD_S = 600.0
"""[s] Far below the hung agent's hour, far above a run on a loaded 2-core machine (one took 153 s)."""
FAULT_AGENTS = {
    "crash_test": "experiments.benchmark.testing:CrashAgent",
    "hang_test": "experiments.benchmark.testing:HangAgent",
}


def _faults(tmp_path, seed):
    """On ``paper``: an agent that kills its worker (every try), one that does so on the first try
    only (a flaky node: the retry succeeds), one that hangs, and ``rule``; all with chunks of 3."""
    s = episode_seeds(seed, "paper", 3)
    specs = [
        ("crash_test", {"kill_process": True, "crash_seeds": [s[1]]}),
        ("crash_test", {"kill_process": True, "crash_seeds": [s[0]], "once_file": str(tmp_path / "once")}),
        ("hang_test", {"hang_seeds": [s[2]]}),
        ("rule", {}),
    ]
    labels = agent_labels(specs)
    expected_errors = {(labels[0], s[1]): "worker died: ", (labels[2], s[2]): "timeout: "}
    return specs, expected_errors


def _check_faults(records, expected_errors):
    assert len(records) == 4 * 3
    errors = {(r.agent, r.seed): r.error for r in records if r.outcome == "error"}
    assert set(errors) == set(expected_errors), "a fault costs its own episode only; the flaky one is retried"
    for key, prefix in expected_errors.items():
        assert errors[key].startswith(prefix), errors[key]


@pytest.mark.slow  # a spawn pool
def test_faults_stay_with_their_episode_in_the_pool(monkeypatch, tmp_path):
    for name, target in FAULT_AGENTS.items():
        monkeypatch.setitem(agents.AGENTS, name, target)
    specs, expected = _faults(tmp_path, seed=0)
    t0 = time.perf_counter()
    with pytest.warns(RuntimeWarning, match="worker died"):
        records = run_benchmark(
            specs,
            ["paper"],
            3,
            seed=0,
            workers=2,
            chunk_size=3,
            episode_timeout=FAULT_TIMEOUT,
            progress=False,
        )
    _check_faults(records, expected)
    assert "also on the retry" in next(r.error for r in records if r.error and "died" in r.error)
    # A hang guard, not a timing: the hung agent sleeps HangOptions.hang_seconds (an hour), so a
    # timeout that never fires lands far beyond this bound; a loaded machine stays far inside it.
    assert time.perf_counter() - t0 < HANG_GUARD_S


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray not installed")
def test_ray_backend_matches_the_pool_and_bounds_faults(pool_two_workers, monkeypatch, tmp_path):
    import ray

    for name, target in FAULT_AGENTS.items():
        monkeypatch.setitem(agents.AGENTS, name, target)
    specs, expected = _faults(tmp_path, seed=7)
    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:  # one local Ray for both runs (the backend leaves a Ray it did not start running)
        records = run_benchmark(AGENTS, FAMILIES, EPISODES, seed=7, workers=2, backend="ray", progress=False)
        assert _comparable(records) == _comparable(pool_two_workers)
        with pytest.warns(RuntimeWarning, match="worker died"):
            faults = run_benchmark(
                specs, ["paper"], 3, seed=7, workers=2, backend="ray", chunk_size=3, episode_timeout=FAULT_TIMEOUT,
                progress=False,
            )  # fmt: skip
        _check_faults(faults, expected)
    finally:
        ray.shutdown()
    # A hang guard, not a timing: the hung agent sleeps HangOptions.hang_seconds (an hour), so a
    # timeout that never fires lands far beyond this bound; a loaded machine stays far inside it.
    assert time.perf_counter() - t0 < HANG_GUARD_S


def test_bad_arguments_fail_fast():
    with pytest.raises(ValueError, match="unknown agent"):
        run_benchmark([("no_such_agent", {})], ["paper"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="valid options"):
        run_benchmark([("rule", {"nope": 1})], ["paper"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="unknown family"):
        run_benchmark([("rule", {})], ["nope"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="backend"):
        run_benchmark([("rule", {})], ["paper"], 1, backend="dask", progress=False)
    with pytest.raises(ValueError, match="chunk_size"):
        run_benchmark([("rule", {})], ["paper"], 1, chunk_size=0, progress=False)
    with pytest.raises(ValueError, match="address is for the Ray backend"):
        run_benchmark([("rule", {})], ["paper"], 1, address="auto", progress=False)
    with pytest.raises(ValueError, match="episode_timeout"):
        run_benchmark([("rule", {})], ["paper"], 1, episode_timeout=0, progress=False)


def test_same_agent_twice_gets_option_labels():
    assert agent_labels([("rule", {}), ("idle", {})]) == ["rule", "idle"]
    labels = agent_labels([("rule", {"pole": 0.5}), ("rule", {})])
    assert labels == ['rule{"pole": 0.5}', "rule{}"]
    with pytest.raises(ValueError):
        agent_labels([("rule", {}), ("rule", {})])
    records = run_benchmark([("rule", {"pole": 0.5}), ("rule", {})], ["paper"], 1, workers=0, progress=False)
    assert {r.agent for r in records} == set(labels)
    assert {r.agent_name for r in records} == {"rule"}


def test_ray_backend_without_ray_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(ImportError, match=r"\.\[distributed\]"):
        run_benchmark([("rule", {})], ["paper"], 1, backend="ray", progress=False)


def test_tasks_are_typed_and_chunked_per_agent_and_family():
    tasks = make_tasks([("rule", {"pole": 0.5}), ("idle", {})], ["paper", "blocking"], 3, seed=1)
    assert len(tasks) == 2 * 2 * 3 and all(isinstance(t, Task) for t in tasks)
    first = tasks[0]
    assert (first.label, first.agent_name, dict(first.options), first.family) == (
        "rule",
        "rule",
        {"pole": 0.5},
        "paper",
    )
    assert first.target == agents.AGENTS["rule"]
    assert [t.seed for t in tasks[:3]] == episode_seeds(1, "paper", 3)
    with pytest.raises(AttributeError):
        first.seed = 0  # frozen
    chunks = _chunks(tasks, workers=1, chunk_size=2)
    assert [len(c) for c in chunks] == [2, 1] * 4, "a chunk never mixes agents or families"
    for chunk in chunks:
        assert len({(t.label, t.family) for t in chunk}) == 1
    assert BACKENDS == ("pool", "ray")
