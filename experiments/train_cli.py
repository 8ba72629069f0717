"""The training command line: ``gp-overtake train`` (also ``python scripts/train_rl.py``).

Train the RL baselines (stable-baselines3 PPO / SAC) on ``Overtake-v0`` and ship them.

    gp-overtake train --algo ppo sac                      # the shipped models
    gp-overtake train --algo ppo --timesteps 200000 --seed 1 --out /tmp/models
    gp-overtake train --algo ppo sac --evaluate-only      # the model card's table

    gp-overtake train --algo ppo sac --docs-dir docs/rl   # also refresh the model card's files
    gp-overtake train --algo ppo sac --circuit --docs-dir docs/rl   # the circuit policies
    gp-overtake train --algo ppo sac --traffic --docs-dir docs/rl   # the traffic policies

Per algorithm this writes ``<out>/<algo>.zip`` (the policy, no replay buffer) and
``<out>/<algo>.json``; with ``--circuit`` (the ``circuit`` scenario, no passive share, the road
features of ``--track-preview`` points, 300-step episodes like the circuit families)
``<algo>_circuit.zip`` / ``.json``; with ``--traffic`` (the ``train``, ``mixed_traffic`` and
``blocking`` scenarios in equal shares and 20 % ``passive``: three blockers on the straight road and
one, the observation's ``--opponent-slots`` (4), 300-step episodes like the traffic families) ``<algo>_traffic.zip`` / ``.json``; both: ``circuit_train`` and
``<algo>_circuit_traffic`` (hyperparameters, steps, wall time, seeds, versions, evaluations). SB3's
logs (``progress.csv``, monitor files, ``evaluations.npz``, checkpoints) and the learning curve
``learning_curve.png`` go to ``--log-dir/<algo>`` (default: a new temporary directory). Only
with ``--docs-dir`` are the learning curve and ``progress.csv`` copied there
(``<algo>_learning_curve.png``, ``<algo>_progress.csv``). ``--timesteps`` env steps are taken,
no more (PPO's last partial rollout is not learned from; see ``timesteps_learned_from``).
With ``--evaluate`` (or ``--evaluate-only``) the models in ``--out`` are run on the benchmark
families (``--episodes`` seeded episodes each; with ``--circuit`` the circuit families, with
``--traffic`` the traffic ones) and the table is written to ``evaluation.md`` and
``evaluation.json`` (``evaluation<suffix>.*``, the model's suffix) in
``--docs-dir`` (default: ``--out``). The work is in
:mod:`experiments.rl_training`.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from agents.sb3 import ALGOS, MODELS_DIR, model_suffix
from experiments import rl_training as rl
from experiments.benchmark.families import CIRCUIT_FAMILIES, CIRCUIT_STEPS, TRAFFIC_FAMILIES, TRAFFIC_STEPS
from experiments.benchmark.metrics import Summary
from experiments.benchmark.report import summary_markdown

DOCS_DIR = Path("docs") / "rl"
"""Where the model card's files live (pass ``--docs-dir docs/rl`` from the repository root)."""


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--algo", nargs="+", choices=ALGOS, default=list(ALGOS))
    p.add_argument(
        "--timesteps", nargs="+", type=int, default=None,
        help=f"one value for all algorithms or one per --algo (default {rl.DEFAULT_TIMESTEPS})",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help=f"default {rl.DEFAULT_N_ENVS}")
    p.add_argument("--out", type=Path, default=MODELS_DIR, help="where <algo>.zip / <algo>.json go")
    p.add_argument(
        "--scenario",
        default=None,
        help="the training scenario preset (default blocking; circuit with --circuit)",
    )
    p.add_argument(
        "--passive-fraction", type=float, default=None,
        help="share of 'passive' episodes mixed into --scenario (0 disables the mixture; default 0.5, "
        "0 with --circuit)",
    )  # fmt: skip
    p.add_argument(
        "--eval-freq", type=int, default=None,
        help=f"evaluate every N env steps (default {rl.DEFAULT_EVAL_FREQ})",
    )  # fmt: skip
    p.add_argument("--eval-episodes", type=int, default=40)
    p.add_argument("--ship", choices=("best", "final"), default="best", help="checkpoint saved as <algo>.zip")
    p.add_argument(
        "--hyperparams", type=json.loads, default={},
        help='JSON overrides, e.g. \'{"ppo": {"n_steps": 2048}, "sac": {"batch_size": 512}}\'',
    )  # fmt: skip
    p.add_argument(
        "--env-config", type=json.loads, default=None,
        help="OvertakeConfig overrides of the training envs as JSON (default: none)",
    )  # fmt: skip
    p.add_argument(
        "--circuit", action="store_true",
        help="train the circuit policies <algo>_circuit: scenario 'circuit', --passive-fraction 0, "
        f"--track-preview {rl.CIRCUIT_TRACK_PREVIEW}, --max-episode-steps {CIRCUIT_STEPS} (each still overridable)",
    )  # fmt: skip
    p.add_argument(
        "--traffic", action="store_true",
        help=f"train the traffic policies <algo>_traffic: scenarios {rl.TRAFFIC_SCENARIOS!r} with --passive-fraction "
        f"{rl.TRAFFIC_PASSIVE_FRACTION} (with --circuit: 'circuit_train', 0), --opponent-slots {rl.TRAFFIC_OPPONENT_SLOTS}, "
        f"--max-episode-steps {TRAFFIC_STEPS} (each still overridable)",
    )  # fmt: skip
    p.add_argument(
        "--track-preview", type=int, default=None, help="road features (curvature points) of the observation"
    )
    p.add_argument(
        "--opponent-slots", type=int, default=None,
        help="opponent slots of the observation (0: the one-opponent view; default 0, 4 with --traffic)",
    )  # fmt: skip
    p.add_argument(
        "--max-episode-steps", type=int, default=None, help="episode step limit (default: the env's 150)"
    )
    p.add_argument(
        "--start-from", type=Path, default=None,
        help="continue training this SB3 .zip (one --algo; same observation) instead of a fresh policy",
    )  # fmt: skip
    p.add_argument("--log-dir", type=Path, default=None, help="SB3 logs (default: a temporary directory)")
    p.add_argument(
        "--docs-dir", type=Path, default=None,
        help=f"also copy learning curves there, and write the evaluation there (e.g. {DOCS_DIR}; default none)",
    )  # fmt: skip
    p.add_argument("--evaluate", action="store_true", help="evaluate the models on the benchmark families")
    p.add_argument("--evaluate-only", action="store_true", help="no training; evaluate the models in --out")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes per family")
    p.add_argument(
        "--families", nargs="+", default=None,
        help="evaluation families (default: the straight-road ones; the circuit families with --circuit)",
    )  # fmt: skip
    p.add_argument("--workers", type=int, default=0, help="evaluation processes (0: in this process)")
    p.add_argument("--quiet", action="store_true")
    return p


def parse_args(argv: Sequence[str] | None = None, prog: str | None = None) -> argparse.Namespace:
    p = build_parser(prog)
    args = p.parse_args(argv)
    if args.timesteps is not None and len(args.timesteps) not in (1, len(args.algo)):
        p.error("--timesteps takes one value or one per --algo")
    if args.timesteps is not None and min(args.timesteps) < 1:
        p.error("--timesteps must be >= 1")
    if args.n_envs is not None and args.n_envs < 1:
        p.error("--n-envs must be >= 1")
    if args.track_preview is not None and args.track_preview < 0:
        p.error("--track-preview must be >= 0")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        p.error("--max-episode-steps must be >= 1")
    if args.start_from is not None and len(args.algo) != 1:
        p.error("--start-from continues one model: pass one --algo")
    if args.opponent_slots is not None and not 0 <= args.opponent_slots <= rl.TRAFFIC_OPPONENT_SLOTS:
        p.error(f"--opponent-slots must be in 0..{rl.TRAFFIC_OPPONENT_SLOTS}")
    if args.families is None:
        if args.traffic:
            args.families = (
                ["circuit_train"] if args.circuit else [f for f in TRAFFIC_FAMILIES if f != "circuit_train"]
            )
        else:
            args.families = list(CIRCUIT_FAMILIES if args.circuit else rl.EVAL_FAMILIES)
    if args.scenario is None:
        if args.traffic:
            args.scenario = "circuit_train" if args.circuit else rl.TRAFFIC_SCENARIOS
        else:
            args.scenario = "circuit" if args.circuit else "blocking"
    if args.passive_fraction is None:
        if args.traffic and not args.circuit:
            args.passive_fraction = rl.TRAFFIC_PASSIVE_FRACTION
        else:
            args.passive_fraction = 0.0 if args.circuit else 0.5
    if args.circuit:
        args.track_preview = rl.CIRCUIT_TRACK_PREVIEW if args.track_preview is None else args.track_preview
        args.max_episode_steps = CIRCUIT_STEPS if args.max_episode_steps is None else args.max_episode_steps
    if args.traffic:
        args.opponent_slots = (
            rl.TRAFFIC_OPPONENT_SLOTS if args.opponent_slots is None else args.opponent_slots
        )
        args.max_episode_steps = TRAFFIC_STEPS if args.max_episode_steps is None else args.max_episode_steps
    return args


def model_name(args: argparse.Namespace, algo: str) -> str:
    """``<algo>``, with ``--circuit`` ``<algo>_circuit``, with ``--traffic`` ``<algo>_traffic``
    (both: ``<algo>_circuit_traffic``)."""
    return f"{algo}{model_suffix(args.circuit, args.traffic)}"


def train_configs(args: argparse.Namespace) -> list[rl.TrainConfig]:
    """One :class:`~experiments.rl_training.TrainConfig` per ``--algo``, validated (``ValueError`` naming
    the bad option: checked before any training starts)."""
    configs = []
    for i, algo in enumerate(args.algo):
        timesteps = None
        if args.timesteps is not None:
            timesteps = args.timesteps[0] if len(args.timesteps) == 1 else args.timesteps[i]
        hp = args.hyperparams.get(algo, {}) if set(args.hyperparams) <= set(ALGOS) else args.hyperparams
        configs.append(
            rl.TrainConfig(
                algo=algo,
                timesteps=timesteps,
                seed=args.seed,
                n_envs=args.n_envs,
                scenario=args.scenario,
                passive_fraction=args.passive_fraction,
                hyperparams=hp,
                eval_freq=args.eval_freq,
                eval_episodes=args.eval_episodes,
                ship=args.ship,
                verbose=not args.quiet,
                track_preview=args.track_preview or 0,
                max_episode_steps=args.max_episode_steps,
                opponent_slots=args.opponent_slots or 0,
                start_from=None if args.start_from is None else str(args.start_from),
                name=model_name(args, algo),
                **({} if args.env_config is None else {"env_config": args.env_config}),
            )
        )
    return configs


def train_all(args: argparse.Namespace, configs: list[rl.TrainConfig] | None = None) -> list[rl.TrainResult]:
    log_root = args.log_dir or Path(tempfile.mkdtemp(prefix="train_rl_"))
    results = []
    for cfg in train_configs(args) if configs is None else configs:
        algo = cfg.algo
        result = rl.train(cfg, out_dir=args.out, log_dir=log_root / algo, docs_dir=args.docs_dir)
        m = result.metadata
        print(
            f"{algo}: {m['timesteps']} steps in {m['wall_time_s']:.0f} s ({m['steps_per_s']:.0f} steps/s); "
            f"shipped the {m['shipped']} model -> {result.model_path} "
            f"({result.model_path.stat().st_size / 1e6:.2f} MB); logs in {result.log_dir}"
        )
        results.append(result)
    return results


def evaluate_all(args: argparse.Namespace) -> list[Summary]:
    specs = [(algo, {"model_path": str(args.out / f"{model_name(args, algo)}.zip")}) for algo in args.algo]
    summaries = rl.evaluate(
        specs, families=args.families, episodes=args.episodes, seed=args.seed, workers=args.workers
    )
    meta = {"episodes per family": args.episodes, "benchmark seed": args.seed, "policies": "deterministic"}
    table = summary_markdown(summaries, meta)
    target: Path = args.docs_dir if args.docs_dir is not None else args.out
    target.mkdir(parents=True, exist_ok=True)
    stem = f"evaluation{model_suffix(args.circuit, args.traffic)}"
    (target / f"{stem}.md").write_text(table)
    payload = {"meta": meta, "summaries": [s.to_dict() for s in summaries]}
    (target / f"{stem}.json").write_text(json.dumps(payload, indent=1, default=repr) + "\n")
    print(table)
    return summaries


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    args = parse_args(argv, prog)
    if not args.evaluate_only:
        try:
            configs = train_configs(args)
        except ValueError as exc:  # a bad --hyperparams, --env-config, ...: a usage error, before training
            print(f"{prog or 'gp-overtake train'}: error: {exc}", file=sys.stderr)
            return 2
        train_all(args, configs)
    if args.evaluate or args.evaluate_only:
        evaluate_all(args)
    return 0
