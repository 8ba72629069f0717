"""Training the RL baselines: stable-baselines3 PPO and SAC on ``Overtake-v0`` (the ``rl`` extra).

Training (:func:`train`, CLI ``gp-overtake train``)
-----------------------------------------------------
``make_vec_env`` with ``DummyVecEnv`` (an env step is much cheaper than the IPC subprocesses
would add) of :class:`ScenarioMixture` envs (:mod:`experiments.scenario_mixture`), each wrapped
in ``Monitor``: every episode draws its scenario from a fixed mixture (default 50 % ``blocking``,
50 % ``passive``) with the env's seeded ``np_random``. SB3's CSV logger (``progress.csv``), a
``SeededEvalCallback`` (SB3's ``EvalCallback`` that replays the same seeded evaluation episodes
every time) and a learning-curve plot (:func:`plot_learning_curve`). Torch and BLAS run on one
thread during training (:func:`agents.threads.limit_threads`). The model is saved without a
replay buffer, next to a JSON file with the hyperparameters, steps, wall time, seeds and
library versions.

Reward
------
The training envs use the env's own reward. Its defaults were changed for this (``speed``
0.1 -> 1.0, ``overtake`` 50 -> 100, see ``tests/env/test_reward.py``): with the old weights both
PPO and SAC converged to *tailgating*: the progress term (``0.1`` per metre of gap closed) pays
for closing up behind the TV and holding its speed, the speed term cost only
``0.1 * (15/60)^2 ≈ 0.006`` per step for following a car 15 m/s slower, and a pass attempt paid
(+50) only if it collided (-100) less than a third of the time, so the policies learned to brake,
follow and time out (PPO: 0 % success after 1.1M steps; SAC: 0 % after 55k steps). A tenfold
speed weight makes following a slow car cost about as much as the progress it earns, and a bonus
equal to the collision penalty makes passing worth trying; PPO then reaches ~90 % success in
500k steps. The benchmark's metrics (success, collision, ...) do not
depend on the reward. SAC's ``target_entropy`` is -4 rather than SB3's -2: with -2 the entropy
bonus outweighed the dense reward and the learning curve collapsed midway. The ablations and the
results are in ``docs/rl/MODEL_CARD.md``.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.sb3 import ALGOS, MODELS_DIR, SB3_CLASSES, import_sb3, sb3_parameters
from agents.threads import limit_threads
from experiments.benchmark.metrics import Summary
from experiments.learning_curves import plot_learning_curve, read_evaluations
from experiments.scenario_mixture import ScenarioMixture, scenario_weights
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.wrappers import (
    MAX_OPPONENT_SLOTS,
    check_opponent_slots,
    check_track_preview,
    observation_size,
)

__all__ = [
    "ALGOS", "DEFAULTS", "DEFAULT_EVAL_FREQ", "DEFAULT_N_ENVS", "DEFAULT_TIMESTEPS", "EVAL_FAMILIES",
    "MODELS_DIR", "ScenarioMixture", "TrainConfig", "TrainResult", "evaluate", "plot_learning_curve",
    "read_evaluations", "scenario_weights", "train",
]  # fmt: skip

PPO_DEFAULTS: dict[str, Any] = {
    "n_steps": 1024,
    "batch_size": 256,
    "n_epochs": 10,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "learning_rate": 3e-4,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "policy_kwargs": {"net_arch": {"pi": [128, 128], "vf": [128, 128]}, "log_std_init": -1.0},
}
SAC_DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "buffer_size": 300_000,
    "batch_size": 256,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": -1,
    "learning_starts": 10_000,
    "ent_coef": "auto",
    "target_entropy": -4.0,  # SB3's default -dim(A) = -2 kept the steering too noisy (see the module doc)
    "policy_kwargs": {"net_arch": [256, 256]},
}
DEFAULTS = {"ppo": PPO_DEFAULTS, "sac": SAC_DEFAULTS}
DEFAULT_TIMESTEPS = {"ppo": 2_000_000, "sac": 150_000}
DEFAULT_N_ENVS = {"ppo": 8, "sac": 4}
DEFAULT_EVAL_FREQ = {"ppo": 50_000, "sac": 10_000}
CIRCUIT_TRACK_PREVIEW = 12
"""Curvature points of the circuit policies' observation (every 15 m: 180 m ahead)."""
TRAFFIC_SCENARIOS = "train,mixed_traffic,blocking"
"""The traffic policies' training presets, in equal shares: three blockers on the straight road
(SPEC §10) and one (without it the policies learned to follow: model card, "Traffic policies")."""
TRAFFIC_PASSIVE_FRACTION = 0.2
"""The traffic policies' share of ``passive`` episodes."""
TRAFFIC_OPPONENT_SLOTS = MAX_OPPONENT_SLOTS
"""Opponent slots of the traffic policies' observation: every race the env allows fits."""


@dataclass
class TrainConfig:
    """One training run (see :func:`train`)."""

    algo: str
    timesteps: int | None = None
    """Environment steps (all envs together); default :data:`DEFAULT_TIMESTEPS`."""
    seed: int = 0
    n_envs: int | None = None
    """Parallel envs of the ``DummyVecEnv``; default :data:`DEFAULT_N_ENVS`."""
    scenario: str = "blocking"
    passive_fraction: float = 0.5
    """Share of ``passive`` episodes mixed into ``scenario`` (0: none)."""
    hyperparams: dict[str, Any] = field(default_factory=dict)
    """Overrides of :data:`PPO_DEFAULTS` / :data:`SAC_DEFAULTS`."""
    env_config: dict[str, Any] = field(default_factory=dict)
    """``OvertakeConfig`` overrides of the training and evaluation envs (default: none)."""
    eval_freq: int | None = None
    """Evaluate every this many environment steps; default :data:`DEFAULT_EVAL_FREQ`."""
    eval_episodes: int = 40
    eval_seed: int | None = None
    """Seed of the evaluation env; default ``seed + 10_000``."""
    ship: str = "best"
    """Which model to save as ``<name>.zip``: the ``best`` evaluation or the ``final`` one."""
    track_preview: int = 0
    """Road features of :class:`~gp_overtake_env.wrappers.RelativeObservation` (0: the 8 features;
    the circuit policies use :data:`CIRCUIT_TRACK_PREVIEW`)."""
    opponent_slots: int = 0
    """Opponent slots of :class:`~gp_overtake_env.wrappers.RelativeObservation` (0: the one-opponent
    view; the traffic policies use :data:`TRAFFIC_OPPONENT_SLOTS`)."""
    max_episode_steps: int | None = None
    """Step limit of the training and evaluation episodes (``None``: the env's registered 150)."""
    name: str | None = None
    """File stem of the shipped model: ``<name>.zip`` / ``<name>.json`` (default: ``algo``)."""
    start_from: str | None = None
    """An SB3 ``.zip`` of this algorithm and observation to continue training from: its weights,
    optimiser state and hyperparameters go on; only the learning-rate and clip schedules are set
    (constant) from ``hyperparams``. The record's ``hyperparameters`` are this run's, not the model's."""
    verbose: bool = True

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; valid: {', '.join(ALGOS)}")
        if self.ship not in ("best", "final"):
            raise ValueError(f"ship must be 'best' or 'final', got {self.ship!r}")
        self.timesteps = int(self.timesteps or DEFAULT_TIMESTEPS[self.algo])
        self.n_envs = int(self.n_envs or DEFAULT_N_ENVS[self.algo])
        self.eval_freq = int(self.eval_freq or DEFAULT_EVAL_FREQ[self.algo])
        if self.eval_seed is None:
            self.eval_seed = self.seed + 10_000
        if self.name is None:
            self.name = self.algo
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ValueError(f"name must be letters, digits and '_' (a file stem), got {self.name!r}")
        check_track_preview(self.track_preview)
        check_opponent_slots(self.opponent_slots)
        OvertakeConfig.from_dict(self.env_config)  # a ConfigError naming a bad key, before any training
        accepted = sb3_parameters(self.algo)
        unknown = sorted(set(self.hyperparams) - accepted) if accepted else []
        if unknown:
            raise ValueError(
                f"{self.algo}: unknown hyperparameter(s) {unknown}; {SB3_CLASSES[self.algo]} takes {sorted(accepted)}"
            )
        if self.max_episode_steps is not None and (
            isinstance(self.max_episode_steps, bool) or int(self.max_episode_steps) < 1
        ):
            raise ValueError(
                f"max_episode_steps must be a positive int or None, got {self.max_episode_steps!r}"
            )

    @property
    def weights(self) -> dict[str, float]:
        return scenario_weights(self.scenario, self.passive_fraction)

    def resolved_hyperparams(self) -> dict[str, Any]:
        return {**DEFAULTS[self.algo], **self.hyperparams}


@dataclass
class TrainResult:
    model_path: Path
    metadata_path: Path
    curve_path: Path | None
    log_dir: Path
    metadata: dict[str, Any]


def _make_stop_callback(total: int) -> Any:
    """A callback that ends training once ``total`` env steps are done (mid-rollout for PPO)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtTimesteps(BaseCallback):
        def _on_step(self) -> bool:
            return self.num_timesteps < total

    return StopAtTimesteps()


def rollout_size(cfg: TrainConfig, hp: Mapping[str, Any]) -> int | None:
    """Env steps per PPO update (``n_steps * n_envs``); None for SAC (it learns every step)."""
    return int(hp["n_steps"]) * int(cfg.n_envs or DEFAULT_N_ENVS[cfg.algo]) if cfg.algo == "ppo" else None


def _make_eval_callback_class() -> type:
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        """``EvalCallback`` that re-seeds the eval env before every evaluation: the same episodes each time."""

        def __init__(self, *args: Any, eval_seed: int, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.eval_seed = int(eval_seed)

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(self.eval_seed)
            return super()._on_step()

    return SeededEvalCallback


def versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
    }


def train(
    cfg: TrainConfig,
    out_dir: str | Path = MODELS_DIR,
    log_dir: str | Path | None = None,
    docs_dir: str | Path | None = None,
) -> TrainResult:
    """Train ``cfg.algo``; write ``out_dir/<algo>.zip`` + ``<algo>.json`` and the learning curve.

    Trains exactly ``cfg.timesteps`` env steps (rounded up to a multiple of ``n_envs``; PPO's last,
    partial rollout is not learned from: metadata ``timesteps_learned_from``).
    ``log_dir`` (default: a new temporary directory) gets SB3's ``progress.csv``, the monitor
    files, ``evaluations.npz``, the best/final checkpoints and ``learning_curve.png``;
    ``docs_dir`` (if given) gets copies: ``<algo>_learning_curve.png``, ``<algo>_progress.csv``.
    Nothing else is written.
    """
    import_sb3()
    import torch  # noqa: F401  (imported first, so that limit_threads limits it)

    with limit_threads(1):  # small networks: extra threads only compete
        return _train(cfg, Path(out_dir), log_dir, docs_dir)


def _train(
    cfg: TrainConfig, out_dir: Path, log_dir: str | Path | None, docs_dir: str | Path | None
) -> TrainResult:
    sb3 = import_sb3()
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    timesteps = cfg.timesteps or DEFAULT_TIMESTEPS[cfg.algo]
    n_envs = cfg.n_envs or DEFAULT_N_ENVS[cfg.algo]
    eval_freq = cfg.eval_freq or DEFAULT_EVAL_FREQ[cfg.algo]
    eval_seed = cfg.seed + 10_000 if cfg.eval_seed is None else cfg.eval_seed
    out_dir.mkdir(parents=True, exist_ok=True)
    if log_dir is None:
        import tempfile

        log_dir = Path(tempfile.mkdtemp(prefix=f"train_{cfg.algo}_"))
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    weights = cfg.weights
    hp = cfg.resolved_hyperparams()
    env_kwargs = {
        "weights": weights, "config": dict(cfg.env_config), "track_preview": cfg.track_preview,
        "max_episode_steps": cfg.max_episode_steps, "opponent_slots": cfg.opponent_slots,
    }  # fmt: skip
    monitor_kwargs = {"info_keywords": ("is_success", "scenario")}

    env = make_vec_env(
        ScenarioMixture, n_envs=n_envs, seed=cfg.seed, env_kwargs=env_kwargs,
        vec_env_cls=DummyVecEnv, monitor_dir=str(log_dir / "monitor"), monitor_kwargs=monitor_kwargs,
    )  # fmt: skip
    eval_env = make_vec_env(
        ScenarioMixture, n_envs=1, seed=eval_seed, env_kwargs=env_kwargs, vec_env_cls=DummyVecEnv
    )
    cls = getattr(sb3, SB3_CLASSES[cfg.algo])
    if cfg.start_from is None:
        model = cls("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0, **_sb3_kwargs(hp))
    else:
        model = _continued(cls, Path(cfg.start_from), env, cfg.seed, hp)
    formats = ["csv", "stdout"] if cfg.verbose else ["csv"]
    model.set_logger(configure(str(log_dir), formats))
    callback = _make_eval_callback_class()(
        eval_env,
        eval_seed=eval_seed,
        n_eval_episodes=cfg.eval_episodes,
        eval_freq=max(eval_freq // n_envs, 1),
        best_model_save_path=str(log_dir / "best"),
        log_path=str(log_dir),
        deterministic=True,
        verbose=1 if cfg.verbose else 0,
    )
    log_interval = 1 if cfg.algo == "ppo" else 50
    callbacks: list[Any] = [callback]
    per_update = rollout_size(cfg, hp)
    learned_from = timesteps
    if per_update is not None and timesteps % per_update:
        # PPO collects whole rollouts: stop at the requested step instead of finishing the last one
        # (its partial data is not learned from: an update needs the whole rollout).
        callbacks.append(_make_stop_callback(timesteps))
        learned_from = timesteps - timesteps % per_update
        if cfg.verbose:
            print(
                f"note: ppo learns from whole rollouts of {per_update} steps (n_steps * n_envs): the last "
                f"{timesteps - learned_from} of the {timesteps} steps are taken but not learned from"
            )
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callbacks, log_interval=log_interval, progress_bar=False)
    wall = time.perf_counter() - t0
    final_path = log_dir / "final_model.zip"
    model.save(final_path)  # SB3's save never includes the replay buffer (that is save_replay_buffer)

    best_path = log_dir / "best" / "best_model.zip"
    shipped = "best" if cfg.ship == "best" and best_path.is_file() else "final"
    name = cfg.name or cfg.algo  # set by __post_init__; the "or" is for the type checker
    model_path = out_dir / f"{name}.zip"
    shutil.copyfile(best_path if shipped == "best" else final_path, model_path)
    evaluations = read_evaluations(log_dir / "evaluations.npz")
    best = max(evaluations, key=lambda e: e["mean_reward"]) if evaluations else None
    metadata = {
        "algo": cfg.algo,
        "sb3_class": SB3_CLASSES[cfg.algo],
        "policy": "MlpPolicy",
        "hyperparameters": hp,
        "n_envs": n_envs,
        "vec_env": "DummyVecEnv (Monitor per env)",
        "timesteps_requested": timesteps,
        "timesteps": int(model.num_timesteps),
        "timesteps_learned_from": int(min(learned_from, model.num_timesteps)),
        "wall_time_s": round(wall, 1),
        "steps_per_s": round(model.num_timesteps / wall, 1),
        "seed": cfg.seed,
        "eval_seed": eval_seed,
        "scenario_mix": weights,
        "env_config": dict(cfg.env_config),
        "reward_weights": dataclasses.asdict(OvertakeConfig.from_dict(cfg.env_config).reward),
        "observation": "gp_overtake_env.wrappers.RelativeObservation (float32, "
        f"{observation_size(cfg.track_preview, cfg.opponent_slots)} features: "
        f"track_preview={cfg.track_preview}, opponent_slots={cfg.opponent_slots})",
        "track_preview": cfg.track_preview,
        "opponent_slots": cfg.opponent_slots,
        "max_episode_steps": cfg.max_episode_steps,
        "action": "gymnasium.wrappers.RescaleAction(env, -1.0, 1.0) of the physical [a, delta]",
        "eval": {"freq_steps": eval_freq, "episodes": cfg.eval_episodes, "deterministic": True},
        "start_from": None if cfg.start_from is None else Path(cfg.start_from).name,
        "shipped": shipped,
        "shipped_eval": best if shipped == "best" else (evaluations[-1] if evaluations else None),
        "evaluations": evaluations,
        "versions": versions(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "reproducibility": "seeded; bitwise reproducibility of SB3/torch training across machines is not guaranteed",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    metadata_path = out_dir / f"{name}.json"
    metadata_path.write_text(json.dumps(metadata, indent=2) + "\n")
    env.close()
    eval_env.close()

    curve_path = plot_learning_curve(log_dir, log_dir / "learning_curve.png", cfg.algo)
    if docs_dir is not None:
        docs_dir = Path(docs_dir)
        docs_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(log_dir / "progress.csv", docs_dir / f"{name}_progress.csv")
        curve_path = Path(shutil.copyfile(curve_path, docs_dir / f"{name}_learning_curve.png"))
    return TrainResult(model_path, metadata_path, curve_path, log_dir, metadata)


def _continued(cls: Any, path: Path, env: Any, seed: int, hp: Mapping[str, Any]) -> Any:
    """The model at ``path`` set up to learn on ``env`` (constant schedules from ``hp``, re-seeded);
    a ``ValueError`` if its observation is not the env's."""
    if not path.is_file():
        raise FileNotFoundError(f"start_from: no model at {path}")
    schedules: dict[str, Any] = {}
    if "learning_rate" in hp:
        lr = float(hp["learning_rate"])
        schedules.update(learning_rate=lr, lr_schedule=lambda _: lr)
    if "clip_range" in hp:
        clip = float(hp["clip_range"])
        schedules["clip_range"] = lambda _: clip
    model = cls.load(path, env=None, device="cpu", custom_objects=schedules)
    if model.observation_space.shape != env.observation_space.shape:
        raise ValueError(
            f"start_from {path.name} takes {model.observation_space.shape} inputs, the training env gives "
            f"{env.observation_space.shape} (track_preview / opponent_slots must match)"
        )
    model.set_env(env)
    model.set_random_seed(seed)
    return model


def _sb3_kwargs(hp: Mapping[str, Any]) -> dict[str, Any]:
    """The JSON-friendly hyperparameters as SB3 constructor arguments (net_arch lists etc. as-is)."""
    out = dict(hp)
    if "policy_kwargs" in out:
        out["policy_kwargs"] = dict(out["policy_kwargs"])
    return out


EVAL_FAMILIES = ("blocking", "passive", "multi_blocker", "late_blocker", "weaver", "noisy")


def evaluate(
    agent_specs: Sequence[tuple[str, Mapping[str, Any]] | str],
    families: Sequence[str] = EVAL_FAMILIES,
    episodes: int = 100,
    seed: int = 0,
    workers: int = 0,
) -> list[Summary]:
    """The benchmark's summaries (:class:`experiments.benchmark.metrics.Summary`) per (agent, family).

    The benchmark's episode seeds and outcome definitions; format them with
    :func:`experiments.benchmark.report.summary_markdown`.
    """
    from experiments.benchmark.metrics import summarize
    from experiments.benchmark.runner import run_benchmark

    records = run_benchmark(
        list(agent_specs), list(families), episodes, seed=seed, workers=workers, progress=False
    )
    return summarize(records, families=list(families))
