#!/usr/bin/env python
"""Bit-for-bit check of the controllers: record seeded episodes, then compare a later tree with them.

A change that only speeds code up (or moves it) must leave every action and state of every
episode the same, to the last bit: episodes are chaotic, and a rounding difference of 1e-16 can
end one another way, so "the same numbers" is the only check a refactor can pass. This records
the actions and true EV states of seeded episodes of GP-SMPC, ``smpc_fixed`` and ``mpc`` on
circuits, circuit and straight-road traffic and the straight road, and compares:

    python scripts/bit_identity.py record /tmp/before.npz          # on the tree before the change
    python scripts/bit_identity.py compare /tmp/before.npz         # on the tree after it
    python scripts/bit_identity.py record /tmp/before.npz --quick  # one episode per case

``compare`` prints the first differing step of every episode that differs and exits with status 1
if any does. Run both on the same machine and with the same math kernels (the Makefile pins MKL
and OpenBLAS to their AVX2 paths; ``OMP_NUM_THREADS=1``): other kernels round differently.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.threads import limit_threads

# (label, scenario, agent, options, episodes): seeds 1000, 1001, ... of each
CASES: tuple[tuple[str, str, str, dict[str, object], int], ...] = (
    ("circuit_gp", "circuit", "gp_smpc", {}, 8),
    ("circuit_gp_soft", "circuit", "gp_smpc", {"soft_collision": True}, 2),
    ("circuit_mpc", "circuit", "mpc", {}, 3),
    ("circuit_fixed", "circuit", "smpc_fixed", {}, 3),
    ("circuit_train_gp", "circuit_train", "gp_smpc", {}, 4),
    ("train_gp", "train", "gp_smpc", {}, 3),
    ("mixed_traffic_gp", "mixed_traffic", "gp_smpc", {}, 3),
    ("paper_gp", "paper", "gp_smpc", {}, 2),
    ("multi_blocker_gp", "multi_blocker", "gp_smpc", {}, 3),
)
FIRST_SEED = 1000


def record(quick: bool = False) -> dict[str, np.ndarray]:
    """``{"<label>/<seed>/actions": (T, 2), "<label>/<seed>/ev": (T + 1, 4)}`` of every case."""
    limit_threads(1)
    out: dict[str, np.ndarray] = {}
    for label, scenario, name, options, episodes in CASES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make("Overtake-v0", scenario=scenario)
        agent = agents.make(name, env, **options)
        for seed in range(FIRST_SEED, FIRST_SEED + (1 if quick else episodes)):
            episode = agents.run_episode(env, agent, seed=seed)
            out[f"{label}/{seed}/actions"] = np.asarray(episode.actions, dtype=float)
            out[f"{label}/{seed}/ev"] = np.asarray(episode.ev_states, dtype=float)
        env.close()
    return out


def differences(reference: dict[str, np.ndarray], current: dict[str, np.ndarray]) -> list[str]:
    """One line per recorded array that is not bit for bit the same (or is missing)."""
    problems = []
    for key, want in reference.items():
        got = current.get(key)
        if got is None:
            problems.append(f"{key}: not recorded now")
            continue
        steps = min(len(want), len(got))
        differ = np.flatnonzero(np.any(want[:steps].view(np.int64) != got[:steps].view(np.int64), axis=1))
        if len(differ) or len(want) != len(got):
            first = int(differ[0]) if len(differ) else steps
            problems.append(
                f"{key}: first differs at row {first} ({len(want)} rows recorded, {len(got)} now)"
            )
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("record", "compare"))
    parser.add_argument("path", type=Path, help="the .npz of the recorded episodes")
    parser.add_argument("--quick", action="store_true", help="one episode per case")
    args = parser.parse_args(argv)
    current = record(args.quick)
    steps = sum(len(v) for k, v in current.items() if k.endswith("/actions"))
    if args.mode == "record":
        np.savez_compressed(args.path, **current)  # type: ignore[arg-type]  # (numpy stubs: allow_pickle)
        print(f"recorded {len(current) // 2} episodes, {steps} steps -> {args.path}")
        return 0
    with np.load(args.path) as data:
        reference = {key: data[key] for key in data.files}
    if args.quick:  # compare what was run now
        reference = {key: value for key, value in reference.items() if key in current}
    problems = differences(reference, current)
    for line in problems:
        print(line)
    verdict = "IDENTICAL" if not problems else f"{len(problems)} arrays differ"
    print(f"compared {len(reference) // 2} episodes, {steps} steps: {verdict}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
