"""Step time against the number of opponents K = 1..4: the env, and every controller that races K.

The env: ``train[opponents=K]`` (and ``circuit_train[opponents=K]`` with ``--circuit``) stepped
unwrapped with random EV actions and auto-reset, every ``step`` timed on its own. The
controllers: seeded episodes of the same presets through :func:`agents.episode.run_episode`, every
``act`` timed (one thread, :func:`agents.threads.limit_threads`). Prints a Markdown table of median,
p95 and p99 per K and the machine; ``--json`` writes the numbers.

    python scripts/bench_opponents.py                          # env + rule, K = 1..4
    python scripts/bench_opponents.py --agents rule,gp_smpc --episodes 10 --circuit
    python scripts/bench_opponents.py --agents gp_smpc --prefill 200   # the budget's n = 200 per GP
    python scripts/bench_opponents.py --agents mpc,gp_smpc --opponents 3 --presets train,mixed_traffic \
        --env-steps 1 --episodes 40 --prefill 200 --agent-options '{"relinearize_rollout": false}' --phases

``--presets`` names the base presets (``train`` by default, ``circuit_train`` with ``--circuit``),
``--opponents`` the K to time (default 1 to ``--max-opponents``), ``--agent-options`` the options
(JSON) every controller is built with, so that two settings can be timed side by side: on a noisy
VM run the two at once, one per CPU (``taskset -c 0`` / ``taskset -c 1``), and compare only pairs.
``--phases`` adds the MPC agents' own split of the step (``gp_update``, ``sampling``, ``constraints``,
``qp``; the JSON always has it).

Without ``--prefill`` every GP starts each episode empty and holds at most the episode's steps so far
(a few dozen to ~150 points); issue 12's budget is stated for ``n = 200`` per GP, the steady state of a
long race: ``--prefill N`` fills every opponent's GP with ``N`` points at each reset (recorded from
GP-SMPC episodes on the straight road, :func:`bench_agent.record_transitions`; at capacity each step
then adds one and evicts one, as in ``scripts/bench_agent.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402,F401  (registers Overtake-v0)
from agents.base import Agent, AgentError  # noqa: E402
from agents.episode import run_episode  # noqa: E402
from agents.threads import limit_threads  # noqa: E402
from experiments.benchmark.cli import csv_list, json_value  # noqa: E402
from experiments.usage import as_usage_error, positive_int  # noqa: E402


def _stats(times: Sequence[float] | np.ndarray) -> dict[str, float]:
    arr = np.asarray(times, dtype=float)
    return {
        "n": int(arr.size),
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
        "p99": float(np.percentile(arr, 99)),
    }


def env_step_us(preset: str, steps: int, seed: int) -> dict[str, float]:
    """Per-step times [µs] of the unwrapped env under random EV actions, with auto-reset."""
    env = gym.make("Overtake-v0", scenario=preset).unwrapped
    rng = np.random.default_rng(seed)
    box = env.action_space
    assert isinstance(box, gym.spaces.Box)
    actions = rng.uniform(box.low, box.high, size=(steps, 2))
    times = np.empty(steps)
    env.reset(seed=seed)
    clock, taken = time.perf_counter, 0
    for i, action in enumerate(actions):
        t0 = clock()
        _, _, terminated, truncated, _ = env.step(action)
        times[i] = clock() - t0
        taken += 1
        if terminated or truncated or taken >= 300:
            env.reset()
            taken = 0
    return _stats(times * 1e6)


def agent_act_ms(
    name: str,
    preset: str,
    episodes: int,
    seed: int,
    prefill: tuple[np.ndarray, np.ndarray] | None = None,
    options: dict[str, Any] | None = None,
) -> dict[str, float] | None:
    """Per-step ``act`` times [ms] over seeded episodes; ``None`` if the agent does not race K.
    ``prefill``: GP data ``(X, Y)`` put into every opponent's GP at each reset (``gp_smpc``, the agent
    with GPs: :class:`bench_agent.PrefilledGPSMPC`); ``options``: the agent's options."""
    env = gym.make("Overtake-v0", scenario=preset, max_episode_steps=300)
    options = options or {}
    if prefill is not None and name == "gp_smpc":
        from bench_agent import PrefilledGPSMPC  # the sibling script (scripts/ is on the path)

        prefilled = PrefilledGPSMPC(env, **options)
        prefilled.prefill = prefill
        agent: Agent = prefilled
    else:
        agent = agents.make(name, env, **options)
    times: list[float] = []
    phases: dict[str, list[float]] = {}  # the MPC agents' own split of each step (diagnostics.timings_ms)

    def record(_: Any) -> None:
        for phase, ms in getattr(getattr(agent, "diagnostics", None), "timings_ms", {}).items():
            phases.setdefault(phase, []).append(ms)

    outcomes: dict[str, int] = {}
    for episode_seed in range(seed, seed + episodes):
        try:
            episode = run_episode(env, agent, episode_seed, callback=record)
        except AgentError:
            return None
        times.extend(episode.act_ms.tolist())
        outcomes[episode.outcome] = outcomes.get(episode.outcome, 0) + 1
    split = {phase: _stats(ms) for phase, ms in phases.items()}
    return {**_stats(times), "outcomes": outcomes, "phases": split}  # type: ignore[dict-item]


def _opponent_count(text: str) -> int:
    """``--max-opponents``: 1 to :data:`~gp_overtake_env.traffic.MAX_OPPONENTS` (argparse reports anything else)."""
    from gp_overtake_env.traffic import MAX_OPPONENTS

    value = positive_int(text)
    if value > MAX_OPPONENTS:
        raise argparse.ArgumentTypeError(f"a race has at most {MAX_OPPONENTS} opponents, got {value}")
    return value


def _opponent_counts(text: str) -> list[int]:
    """``--opponents``: comma-separated counts, each one :func:`_opponent_count` accepts."""
    return [_opponent_count(item) for item in csv_list(text)]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", default="rule", help="comma-separated controllers (empty: env only)")
    parser.add_argument("--max-opponents", type=_opponent_count, default=4)
    parser.add_argument("--env-steps", type=positive_int, default=5000)
    parser.add_argument("--episodes", type=positive_int, default=5)
    parser.add_argument("--circuit", action="store_true", help="circuit_train instead of train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--prefill", type=positive_int, default=None, help="points in every opponent's GP at each reset"
    )
    parser.add_argument("--presets", type=csv_list, default=None, help="base presets (default: train)")
    parser.add_argument(
        "--opponents", type=_opponent_counts, default=None, help="the K to time (default: 1..max)"
    )
    parser.add_argument("--agent-options", type=json_value, default={}, help="JSON: every agent's options")
    parser.add_argument("--phases", action="store_true", help="also print the MPC agents' phases per step")
    args = parser.parse_args(argv)
    if not isinstance(args.agent_options, dict):
        parser.error("--agent-options must be a JSON object of option names and values")
    presets = args.presets or ["circuit_train" if args.circuit else "train"]
    names = [a for a in args.agents.split(",") if a]
    results: dict[str, Any] = {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
                               "cpus": os.cpu_count(), "python": platform.python_version(), "rows": []}  # fmt: skip
    header = (
        f"| K | env step µs median / p95 / p99 | {' | '.join(f'{n} ms median / p95 / p99' for n in names)} |"
    )
    with warnings.catch_warnings(), limit_threads(1):
        warnings.simplefilter("ignore")
        data = None
        if args.prefill is not None:
            from bench_agent import record_transitions  # the sibling script (scripts/ is on the path)

            data = record_transitions(args.prefill, 10_000)
        for base in presets:
            print(f"\n{base}" + (f", options {args.agent_options}" if args.agent_options else "") + ":\n")
            print(header + "\n|---|---|" + "---|" * len(names))
            for count in args.opponents or range(1, args.max_opponents + 1):
                preset = f"{base}[opponents={count}]"
                row: dict[str, Any] = {"preset": base, "K": count}
                row["env_us"] = env_step_us(preset, args.env_steps, args.seed)
                cells = [_cell(row["env_us"], "{:.1f}")]
                for name in names:
                    row[name] = agent_act_ms(name, preset, args.episodes, args.seed, data, args.agent_options)
                    cells.append("—" if row[name] is None else _cell(row[name], "{:.2f}"))
                results["rows"].append(row)
                print(f"| {count} | {' | '.join(cells)} |", flush=True)
            if args.phases:
                _print_phases([r for r in results["rows"] if r["preset"] == base], names)
    print(
        f"\nmachine: {results['machine']}, {results['cpus']} CPUs, Python {results['python']}"
        + ("" if args.prefill is None else f"; every GP prefilled with {args.prefill} points")
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return 0


def _print_phases(rows: list[dict[str, Any]], names: list[str]) -> None:
    """The phases of each agent that reports them, per K (ms, median / p95 / p99)."""
    print("\n| K | agent | " + " | ".join(PHASES) + " |\n|---|---|" + "---|" * len(PHASES))
    for row in rows:
        for name in names:
            split = (row[name] or {}).get("phases", {})
            if split:
                cells = [_cell(split[p], "{:.2f}") if p in split else "—" for p in PHASES]
                print(f"| {row['K']} | {name} | " + " | ".join(cells) + " |")


PHASES = ("gp_update", "sampling", "constraints", "qp")
"""The step's phases :func:`_print_phases` shows (``SMPCDiagnostics.timings_ms``; ``total`` is the step)."""


def _cell(stats: dict[str, Any], fmt: str) -> str:
    return " / ".join(fmt.format(stats[k]) for k in ("median", "p95", "p99"))


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "bench_opponents.py"))
