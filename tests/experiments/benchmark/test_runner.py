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


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray not installed")
def test_ray_backend_matches_the_pool(pool_two_workers):
    t0 = time.perf_counter()
    records = run_benchmark(AGENTS, FAMILIES, EPISODES, seed=7, workers=2, backend="ray", progress=False)
    assert _comparable(records) == _comparable(pool_two_workers)
    assert time.perf_counter() - t0 < 120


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
    assert summary["crash_test"].errors == 3 and summary["crash_test"].error.rate == 1.0
    assert summary["crash_test"].success.k == 0 and summary["rule"].errors == 0


@pytest.mark.slow  # a spawn pool: the workers import the agents' dependencies
def test_a_dying_worker_only_costs_its_own_episodes(monkeypatch):
    monkeypatch.setitem(agents.AGENTS, "crash_test", "experiments.benchmark.testing:CrashAgent")
    first = episode_seeds(0, "paper", 2)[0]  # only this episode kills its worker process
    specs = [("crash_test", {"kill_process": True, "crash_seeds": (first,)}), ("rule", {})]
    with pytest.warns(RuntimeWarning, match="worker failed"):
        records = run_benchmark(specs, ["paper"], 2, seed=0, workers=2, chunk_size=1, progress=False)
    by_key = {(r.agent, r.seed): r for r in records}
    assert len(records) == 4
    assert by_key[("crash_test", first)].outcome == "error"
    assert "worker failed" in by_key[("crash_test", first)].error
    others = [r for k, r in by_key.items() if k != ("crash_test", first)]
    assert all(r.outcome != "error" for r in others), [r.error for r in others]


def test_bad_arguments_fail_fast():
    with pytest.raises(ValueError, match="unknown agent"):
        run_benchmark([("no_such_agent", {})], ["paper"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="valid options"):
        run_benchmark([("rule", {"nope": 1})], ["paper"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="unknown family"):
        run_benchmark([("rule", {})], ["nope"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="backend"):
        run_benchmark([("rule", {})], ["paper"], 1, backend="dask", progress=False)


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
