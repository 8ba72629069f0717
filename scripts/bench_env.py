"""Step-time benchmark: ``Overtake-v0`` (unwrapped and via ``gym.make``) against highway-env.

Runs, in one process and one after the other, random actions with auto-reset through

* ``Overtake-v0`` unwrapped (``gym.make(...).unwrapped``),
* ``Overtake-v0`` via ``gym.make`` with its default wrappers (passive checker, order
  enforcing, time limit),
* highway-env's ``highway-fast-v0`` (its fastest preset),

times every ``step`` call on its own (resets are not counted in the per-step times but are
in the throughput), and prints a table with the median and p95 step time, the throughput
and the ratio of medians to highway-fast-v0, plus the machine. Exits with status 1 if
``Overtake-v0`` (unwrapped) is not at least ``--min-ratio`` times faster (median) than
``highway-fast-v0``.

    python scripts/bench_env.py                      # 20k steps each of ours, 500 of highway
    python scripts/bench_env.py --steps 5000 --json bench.json
    python scripts/bench_env.py --scenario circuit   # on the seeded real circuits (SPEC §9)
    python scripts/bench_env.py --scenario circuit --track Monza

On a circuit (``--scenario circuit`` or ``--track NAME``) it also checks the circuit target, a
median step time (unwrapped) of at most ``--circuit-target-us`` (50 µs), and exits with status 1
if it is not met either. ``--track`` alone races the ``circuit`` preset on that track (the
straight-road presets' starts need not fit a narrower circuit).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from experiments.usage import as_usage_error, positive_int


def time_steps(env: gym.Env, actions: list[Any], seed: int) -> dict[str, float]:
    """Step ``env`` through ``actions`` with auto-reset; per-step times and throughput."""
    times = np.empty(len(actions))
    clock = time.perf_counter
    env.reset(seed=seed)
    start = clock()
    episodes = 1
    for i, action in enumerate(actions):
        t0 = clock()
        _, _, terminated, truncated, _ = env.step(action)
        times[i] = clock() - t0
        if terminated or truncated:
            env.reset()
            episodes += 1
    wall = clock() - start
    return {
        "steps": len(actions),
        "episodes": episodes,
        "median_s": float(np.median(times)),
        "p95_s": float(np.percentile(times, 95)),
        "mean_s": float(times.mean()),
        "steps_per_s": len(actions) / wall,  # including resets
    }


def machine() -> dict[str, Any]:
    info = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
    }
    try:
        import psutil

        info["physical_cores"] = psutil.cpu_count(logical=False)
        freq = psutil.cpu_freq()
        if freq is not None:
            info["cpu_mhz"] = round(freq.current)
    except ImportError:  # pragma: no cover - psutil is a dev dependency
        pass
    try:
        import highway_env

        info["highway_env"] = highway_env.__version__
    except (ImportError, AttributeError):
        pass
    return info


def random_actions(space: gym.Space, n: int, seed: int) -> list[Any]:
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=positive_int, default=20_000, help="steps of Overtake-v0 per variant")
    parser.add_argument("--highway-steps", type=positive_int, default=500, help="steps of highway-fast-v0")
    parser.add_argument(
        "--scenario", help="Overtake-v0 scenario preset (default: random; circuit with --track)"
    )
    parser.add_argument(
        "--track",
        help="config track: a shipped circuit, 'procedural:SEED' or a CSV path (default: the preset's)",
    )
    parser.add_argument(
        "--circuit-target-us",
        type=float,
        default=50.0,
        help="on a circuit: required median step time [us], unwrapped",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--min-ratio", type=float, default=300.0, help="required speed-up (medians), unwrapped"
    )
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)

    if args.scenario is None:
        args.scenario = "random" if args.track is None else "circuit"
    import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

    config: dict[str, Any] = {} if args.track is None else {"track": args.track}

    def ours_wrapped() -> gym.Env:
        return gym.make("Overtake-v0", scenario=args.scenario, config=config)

    def ours_unwrapped() -> gym.Env:
        return ours_wrapped().unwrapped

    probe = ours_unwrapped()
    probe.reset(seed=args.seed)  # a preset may draw the track at reset
    on_circuit = bool(probe.config.on_circuit)  # type: ignore[attr-defined]
    probe.close()

    def highway() -> gym.Env:
        import highway_env  # noqa: F401  (registers highway-fast-v0)

        return gym.make("highway-fast-v0")

    variants: list[tuple[str, Callable[[], gym.Env], int]] = [
        ("Overtake-v0 (unwrapped)", ours_unwrapped, args.steps),
        ("Overtake-v0 (gym.make)", ours_wrapped, args.steps),
        ("highway-fast-v0 (gym.make)", highway, args.highway_steps),
    ]
    results: dict[str, dict[str, float]] = {}
    for name, make, steps in variants:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = make()
            actions = random_actions(env.action_space, steps, args.seed)
            time_steps(env, actions[: max(steps // 20, 10)], args.seed)  # warm-up (tables, caches)
            results[name] = time_steps(env, actions, args.seed)
            env.close()

    ref = results["highway-fast-v0 (gym.make)"]["median_s"]
    info = machine()
    print("machine: " + ", ".join(f"{k}={v}" for k, v in info.items()))
    where = args.scenario if args.track is None else f"{args.scenario}, track {args.track}"
    print(f"scenario: {where}, random actions (seed {args.seed}), auto-reset; per-step times exclude resets")
    header = f"{'env':<28} {'steps':>7} {'episodes':>8} {'median':>11} {'p95':>11} {'steps/s':>10} {'x highway':>10}"
    print(header)
    print("-" * len(header))
    for name, r in results.items():
        print(
            f"{name:<28} {r['steps']:>7d} {r['episodes']:>8d} {_fmt(r['median_s']):>11} {_fmt(r['p95_s']):>11}"
            f" {r['steps_per_s']:>10.0f} {ref / r['median_s']:>9.0f}x"
        )
    ratio = ref / results["Overtake-v0 (unwrapped)"]["median_s"]
    ok = ratio >= args.min_ratio
    print(
        f"Overtake-v0 unwrapped is {ratio:.0f}x faster than highway-fast-v0 (median); required >= {args.min_ratio:.0f}x: {'PASS' if ok else 'FAIL'}"
    )
    summary: dict[str, Any] = {"machine": info, "scenario": args.scenario, "results": results, "ratio": ratio}
    if on_circuit:
        median_us = results["Overtake-v0 (unwrapped)"]["median_s"] * 1e6
        circuit_ok = median_us <= args.circuit_target_us
        print(
            f"on a circuit: median step {median_us:.1f} us (unwrapped); required <= {args.circuit_target_us:g} us: "
            f"{'PASS' if circuit_ok else 'FAIL'}"
        )
        summary.update(track=args.track, circuit_median_us=median_us, circuit_target_met=circuit_ok)
        ok = ok and circuit_ok
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=2)
    return 0 if ok else 1


def _fmt(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    return f"{seconds * 1e3:.2f} ms"


if __name__ == "__main__":
    sys.exit(as_usage_error(main, "bench_env.py"))
