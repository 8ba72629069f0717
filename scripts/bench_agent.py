#!/usr/bin/env python
"""Controller speed: GP-SMPC per-step wall time on the paper scenario, split by phase.

For each (n, M) — GP data size and number of sampled TV trajectories — the GP is pre-filled
with ``n`` transitions recorded on the ``random`` preset (capacity ``n``, so every step adds a
point and evicts one: the steady state), then the paper scenario is driven in closed loop
(:func:`agents.episode.run_episode`) ``--episodes`` times. Reported per step: median, p95 and
p99 of the GP update, sampling, constraint generation, QP and total ``act`` time. In the same
run the naive re-factorising sampler is timed on the same GP data, inputs and random numbers as
the batched one (on a subset of steps: it is slow), and the ratio of medians printed. Torch and
BLAS run on one thread (:func:`agents.threads.limit_threads`).

    python scripts/bench_agent.py            # the table for the README
    python scripts/bench_agent.py --quick    # fewer episodes
    python scripts/bench_agent.py --scenario circuit --track Monza   # on a circuit (SPEC §9)
    python scripts/bench_agent.py --scenario circuit --only-target   # n=200, M=50 only

On a circuit (``--scenario circuit``, seeded circuits and starts, or ``--track NAME`` to fix the
track) the GP is pre-filled from GP-SMPC episodes on that same scenario instead of ``random``,
and the controller is timed there; the target (n = 200, M = 50: median <= 5 ms, p99 <= 10 ms)
is the same. ``--track`` alone implies ``--scenario circuit``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import Step, run_episode
from agents.gp import sample_tv_trajectories, training_pair
from agents.smpc.agent import GPSMPCAgent
from agents.smpc.predictors import GPPredictor
from agents.threads import limit_threads
from experiments.usage import as_usage_error, positive_int

CONFIGS = ((50, 20), (200, 50), (500, 50))
PHASES = ("gp_update", "sampling", "constraints", "qp", "total")


class PrefilledGPSMPC(GPSMPCAgent):
    """GP-SMPC whose GPs (one per opponent) start every episode with the data ``prefill`` (the
    steady state; also ``scripts/bench_opponents.py --prefill``)."""

    prefill: tuple[np.ndarray, np.ndarray] = (np.empty((0, 7)), np.empty((0, 4)))

    @property
    def gp_predictor(self) -> GPPredictor:
        assert isinstance(self.predictor, GPPredictor)
        return self.predictor

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        for model in self.opponent_models:
            assert isinstance(model.predictor, GPPredictor)
            for x, y in zip(*self.prefill, strict=True):
                model.predictor.gp.add(x, y)


def make_env(scenario: str, track: str | None) -> gym.Env:
    return gym.make("Overtake-v0", scenario=scenario, config={} if track is None else {"track": track})


def record_transitions(
    count: int, seed: int, scenario: str = "random", track: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """GP data points from GP-SMPC episodes on ``scenario`` (``random``: the straight road's
    default), as residuals of its prior."""
    env = make_env(scenario, track)
    agent = PrefilledGPSMPC(env, n_samples=5)
    prior = agent.gp_predictor.prior
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []

    def add(step: Step) -> None:
        x, y = training_pair(step.info["ev_state"], step.info["tv_state"], step.next_info["tv_state"], prior)
        xs.append(x)
        ys.append(y)

    episode = 0
    while len(xs) < count:
        run_episode(env, agent, seed + episode, callback=add)
        episode += 1
    env.close()
    return np.array(xs[:count]), np.array(ys[:count])


def bench(
    n: int,
    m: int,
    data: tuple[np.ndarray, np.ndarray],
    episodes: int,
    naive_steps: int,
    scenario: str = "paper",
    track: str | None = None,
) -> dict:
    env = make_env(scenario, track)
    agent = PrefilledGPSMPC(env, n_samples=m, capacity=n)
    agent.prefill = data
    times: dict[str, list[float]] = {phase: [] for phase in PHASES}
    naive: list[float] = []
    batched: list[float] = []

    def time_phases(step: Step) -> None:
        diag: Any = step.diagnostics
        for phase in PHASES:
            times[phase].append(diag.timings_ms.get(phase, 0.0))

    def time_samplers(step: Step) -> None:
        time_phases(step)
        if step.index % 5 != 0 or len(naive) >= naive_steps:
            return
        # The agent's state is that of its last act: the same inputs as its own sampling call.
        predictor = agent.gp_predictor
        horizon = predictor.horizon
        ev_plan = agent._expected_ev_states(step.obs[:4])[:horizon]
        eps = np.random.default_rng(step.index).standard_normal((horizon, m, 4))
        diag: Any = step.diagnostics
        args = (predictor.gp, diag.tv_estimate, ev_plan, eps, predictor.prior)
        t0 = time.perf_counter()
        fast = sample_tv_trajectories(*args, method="batched")
        t1 = time.perf_counter()
        slow = sample_tv_trajectories(*args, method="naive")
        t2 = time.perf_counter()
        assert np.allclose(fast, slow, atol=1e-6), "batched and naive samplers disagree"
        batched.append((t1 - t0) * 1e3)
        naive.append((t2 - t1) * 1e3)

    for episode in range(episodes):
        run_episode(env, agent, episode, callback=time_samplers if episode == 0 else time_phases)
    env.close()
    stats = {
        phase: {q: float(np.percentile(v, p)) for q, p in (("median", 50), ("p95", 95), ("p99", 99))}
        for phase, v in times.items()
    }
    return {
        "n": n, "M": m, "steps": len(times["total"]), "phases": stats,
        "naive_ms": float(np.median(naive)), "batched_ms": float(np.median(batched)),
        "speedup": float(np.median(naive) / np.median(batched)),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=positive_int, default=20)
    parser.add_argument("--naive-steps", type=positive_int, default=5)
    parser.add_argument("--quick", action="store_true", help="3 episodes per configuration")
    parser.add_argument(
        "--scenario", help="the scenario the controller is timed on (default: paper; circuit with --track)"
    )
    parser.add_argument("--track", help="config track: a shipped circuit, 'procedural:SEED' or a CSV path")
    parser.add_argument("--only-target", action="store_true", help="only the target row, n=200, M=50")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    episodes = 3 if args.quick else args.episodes
    scenario = args.scenario or ("paper" if args.track is None else "circuit")
    configs = [(200, 50)] if args.only_target else list(CONFIGS)
    # The GP's data come from the same road: the straight road's random preset, or the circuit.
    probe = make_env(scenario, args.track)
    probe.reset(seed=0)
    on_circuit = bool(probe.unwrapped.config.on_circuit)  # type: ignore[attr-defined]
    probe.close()
    record_scenario = scenario if on_circuit else "random"

    import torch  # noqa: F401  (the GP fit uses it: loaded first so that limit_threads covers it)

    with limit_threads(1):
        data = record_transitions(max(n for n, _ in configs), 1000, record_scenario, args.track)
        results = [
            bench(n, m, (data[0][:n], data[1][:n]), episodes, args.naive_steps, scenario, args.track)
            for n, m in configs
        ]

    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, 1 thread")  # fmt: skip
    where = f"the {scenario} scenario" + ("" if args.track is None else f", track {args.track}")
    print(f"GP-SMPC per control step on {where}, N = 10, {episodes} episodes per row [ms]\n")
    header = (
        "| n | M | " + " | ".join(f"{p} med / p95 / p99" for p in PHASES) + " | naive / batched sampler |"
    )
    print(header)
    print("|" + "---|" * (len(PHASES) + 3))
    for r in results:
        cells = [
            f"{r['phases'][p]['median']:.2f} / {r['phases'][p]['p95']:.2f} / {r['phases'][p]['p99']:.2f}"
            for p in PHASES
        ]
        print(
            f"| {r['n']} | {r['M']} | "
            + " | ".join(cells)
            + f" | {r['naive_ms']:.0f} / {r['batched_ms']:.2f} = {r['speedup']:.0f}x |"
        )
    target = next(r for r in results if (r["n"], r["M"]) == (200, 50))
    ok = target["phases"]["total"]["median"] <= 5.0 and target["phases"]["total"]["p99"] <= 10.0
    print(f"\ntarget n=200, M=50: median <= 5 ms and p99 <= 10 ms: {'met' if ok else 'NOT met'}; "
          f"batched >= 50x naive: {'met' if target['speedup'] >= 50 else 'NOT met'}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(as_usage_error(main, "bench_agent.py"))
