#!/usr/bin/env python
"""Controller speed: GP-SMPC per-step wall time on the paper scenario, split by phase.

For each (n, M) — GP data size and number of sampled TV trajectories — the GP is pre-filled
with ``n`` transitions recorded on the ``random`` preset (capacity ``n``, so every step adds a
point and evicts one: the steady state), then the paper scenario is driven in closed loop
``--episodes`` times. Reported per step: median, p95 and p99 of the GP update, sampling,
constraint generation, QP and total ``act`` time. In the same run the naive re-factorising
sampler is timed on the same GP data, inputs and random numbers as the batched one (on a
subset of steps: it is slow), and the ratio of medians printed. Torch and BLAS run on one
thread (the controller pins them).

    python scripts/bench_agent.py            # the table for the README
    python scripts/bench_agent.py --quick    # fewer episodes
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402, F401
from agents.gp import sample_tv_trajectories, training_pair  # noqa: E402

CONFIGS = ((50, 20), (200, 50), (500, 50))
PHASES = ("gp_update", "sampling", "constraints", "qp", "total")


def record_transitions(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """GP data points from GP-SMPC episodes on the ``random`` preset (residuals of its prior)."""
    env = gym.make("Overtake-v0", scenario="random")
    agent = agents.make("gp_smpc", env, n_samples=5)
    prior = agent.predictor.prior
    xs, ys = [], []
    episode = 0
    while len(xs) < count:
        obs, info = env.reset(seed=seed + episode)
        agent.reset(seed=seed + episode)
        episode += 1
        while True:
            ev, tv = info["ev_state"], info["tv_state"]
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            x, y = training_pair(ev, tv, info["tv_state"], prior)
            xs.append(x)
            ys.append(y)
            if terminated or truncated:
                break
    return np.array(xs[:count]), np.array(ys[:count])


def bench(n: int, m: int, data: tuple[np.ndarray, np.ndarray], episodes: int, naive_steps: int) -> dict:
    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, n_samples=m, capacity=n)
    times = {phase: [] for phase in PHASES}
    naive, batched = [], []
    for episode in range(episodes):
        obs, info = env.reset(seed=episode)
        agent.reset(seed=episode)
        for x, y in zip(*data, strict=True):
            agent.predictor.gp.add(x, y)
        step = 0
        while True:
            action = agent.act(obs, info)
            for phase in PHASES:
                times[phase].append(agent.diagnostics.timings_ms.get(phase, 0.0))
            if episode == 0 and step % 5 == 0 and len(naive) < naive_steps:
                gp, horizon = agent.predictor.gp, agent.options.horizon
                ev_plan = agent._expected_ev_states(obs[:4])[:horizon]
                eps = np.random.default_rng(step).standard_normal((horizon, m, 4))
                args = (gp, agent.diagnostics.tv_estimate, ev_plan, eps, agent.predictor.prior)
                t0 = time.perf_counter()
                fast = sample_tv_trajectories(*args, method="batched")
                t1 = time.perf_counter()
                slow = sample_tv_trajectories(*args, method="naive")
                t2 = time.perf_counter()
                assert np.allclose(fast, slow, atol=1e-6), "batched and naive samplers disagree"
                batched.append((t1 - t0) * 1e3)
                naive.append((t2 - t1) * 1e3)
            obs, _, terminated, truncated, info = env.step(action)
            step += 1
            if terminated or truncated:
                break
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
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--naive-steps", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="3 episodes per configuration")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    episodes = 3 if args.quick else args.episodes

    data = record_transitions(max(n for n, _ in CONFIGS), seed=1000)
    results = [bench(n, m, (data[0][:n], data[1][:n]), episodes, args.naive_steps) for n, m in CONFIGS]

    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, 1 thread")  # fmt: skip
    print(f"GP-SMPC per control step on the paper scenario, N = 10, {episodes} episodes per row [ms]\n")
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
    sys.exit(main())
