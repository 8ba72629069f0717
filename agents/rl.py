"""RL baselines: stable-baselines3 PPO and SAC trained on ``Overtake-v0`` (``pip install 'gp-overtake[rl]'``).

Agents (``agents.make("ppo", env)`` / ``agents.make("sac", env)``)
-----------------------------------------------------------------
The policies were trained on the RL view of the env (:func:`gp_overtake_env.wrappers.make_rl_env`:
:class:`~gp_overtake_env.wrappers.RelativeObservation` and ``RescaleAction(env, -1, 1)``), but the
agents drive the *raw* env like every other controller: :meth:`SB3Agent.act` maps the physical
observation through :func:`~gp_overtake_env.wrappers.relative_observation` (the wrapper's own
function, with the episode's config), runs ``model.predict`` and maps the ``[-1, 1]`` action back
to the physical ``[a, delta]`` with Gymnasium's own ``RescaleAction`` transform
(:func:`gymnasium.wrappers.utils.rescale_box` on the env's action space, the very function the
wrapper applies). Options (:class:`RLOptions`): ``model_path`` (default: the shipped
``agents/models/<algo>.zip``) and ``deterministic`` (the policy's mean action; with ``False`` the
action is sampled from torch's global generator, seeded by ``agent.reset(seed)``). The model is
loaded once per agent, on the first ``act``.

Training (:func:`train`, CLI ``scripts/train_rl.py``)
-----------------------------------------------------
``make_vec_env`` with ``DummyVecEnv`` (the env steps in tens of microseconds: subprocesses would
only add IPC) of :class:`ScenarioMixture` envs, each wrapped in ``Monitor``: every episode draws
its scenario from a fixed mixture (default 50 % ``blocking``, 50 % ``passive``) with the env's
seeded ``np_random``. SB3's CSV logger (``progress.csv``), an :class:`SeededEvalCallback` (SB3's
``EvalCallback`` that replays the same seeded evaluation episodes every time) and a learning-curve
plot (:func:`plot_learning_curve`). The model is saved without a replay buffer, next to a JSON
file with the hyperparameters, steps, wall time, seeds and library versions.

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
import math
import platform
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.wrappers.utils import rescale_box

from agents.base import Agent
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.scenarios import SCENARIOS
from gp_overtake_env.wrappers import make_rl_env, relative_observation

ALGOS = ("ppo", "sac")
SB3_CLASSES = {"ppo": "PPO", "sac": "SAC"}
MODELS_DIR = Path(__file__).resolve().parent / "models"
"""Where the shipped models live: ``<algo>.zip`` (policy) and ``<algo>.json`` (how it was trained)."""
INSTALL_HINT = "pip install 'gp-overtake[rl]'"
TRAIN_HINT = "python scripts/train_rl.py --algo {algo}"


def import_sb3() -> Any:
    """``stable_baselines3``, or an ``ImportError`` that says how to install it."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError(
            f"the RL agents need stable-baselines3 (the 'rl' extra): {INSTALL_HINT}  [{exc}]"
        ) from exc
    return stable_baselines3


def default_model_path(algo: str) -> Path:
    """The shipped model of ``algo``: ``agents/models/<algo>.zip``."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    return MODELS_DIR / f"{algo}.zip"


def _missing_model(algo: str, path: Path) -> FileNotFoundError:
    return FileNotFoundError(
        f"no {algo.upper()} model at {path}; train one with `{TRAIN_HINT.format(algo=algo)}` "
        "(or pass model_path=...)"
    )


def load_model(algo: str, path: str | Path) -> Any:
    """Load an SB3 model for inference (CPU; schedules replaced, so other SB3 versions load it too)."""
    sb3 = import_sb3()
    path = Path(path)
    if not path.is_file():
        raise _missing_model(algo, path)
    custom_objects = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    cls = getattr(sb3, SB3_CLASSES[algo])
    return cls.load(path, device="cpu", custom_objects=custom_objects, print_system_info=False)


# =============================================================================================
# The agents
# =============================================================================================
@dataclass(frozen=True)
class RLOptions:
    """Options of :class:`PPOAgent` and :class:`SACAgent`."""

    model_path: str | None = None
    """The SB3 ``.zip``; ``None`` means the shipped ``agents/models/<algo>.zip``."""
    deterministic: bool = True
    """Act with the policy's mean (``True``) or sample from it."""


class SB3Agent(Agent):
    """A trained stable-baselines3 policy driving the raw (physical) ``Overtake-v0``."""

    algo: ClassVar[str] = ""
    Options: ClassVar[type] = RLOptions

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        import_sb3()  # fail at construction, with the install hint
        self.model_path = (
            Path(self.options.model_path) if self.options.model_path else default_model_path(self.algo)
        )
        if not self.model_path.is_file():
            raise _missing_model(self.algo, self.model_path)
        space = env.unwrapped.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (2,):
            raise TypeError(f"{type(self).__name__} needs the raw env's Box(2,) action space, got {space}")
        # Exactly what RescaleAction(env, -1.0, 1.0).action() applies: the same function of the same box.
        _, _, self._to_physical = rescale_box(space, -1.0, 1.0)
        self._model: Any = None

    @property
    def model(self) -> Any:
        """The SB3 model, loaded on first use and then cached (``reset`` keeps it)."""
        if self._model is None:
            self._model = load_model(self.algo, self.model_path)
        return self._model

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if not self.options.deterministic and seed is not None:
            import torch

            torch.manual_seed(seed)  # SB3 samples actions from torch's global generator

    def observation(self, obs: np.ndarray) -> np.ndarray:
        """The policy's input: :class:`RelativeObservation` of the physical observation."""
        return relative_observation(obs, self.config)

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """The normalised action in ``[-1, 1]`` as the physical ``[a, delta]`` (``RescaleAction``)."""
        return np.asarray(self._to_physical(np.asarray(action)), dtype=np.float64)

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        action, _ = self.model.predict(self.observation(obs), deterministic=self.options.deterministic)
        return self.to_physical(action)


class PPOAgent(SB3Agent):
    """PPO (stable-baselines3), shipped as ``agents/models/ppo.zip``."""

    name: ClassVar[str] = "ppo"
    algo: ClassVar[str] = "ppo"


class SACAgent(SB3Agent):
    """SAC (stable-baselines3), shipped as ``agents/models/sac.zip``."""

    name: ClassVar[str] = "sac"
    algo: ClassVar[str] = "sac"


# =============================================================================================
# Training
# =============================================================================================
class ScenarioMixture(gym.Env):
    """The RL view (:func:`make_rl_env`) of a mixture of scenario presets.

    At every ``reset`` the scenario is drawn from ``weights`` with this env's seeded ``np_random``
    and that scenario's env is reset with a seed drawn from the same generator, so an episode
    follows from the seed alone. ``info["scenario"]`` names it; ``info["is_success"]`` is
    ``info["overtaken"]`` (what SB3's loggers and ``EvalCallback`` count as a success).
    """

    metadata = {"render_modes": []}

    def __init__(self, weights: Mapping[str, float], config: Mapping[str, Any] | None = None) -> None:
        if not weights:
            raise ValueError("a scenario mixture needs at least one scenario")
        for name, w in weights.items():
            if name not in SCENARIOS:
                raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
            if not (math.isfinite(w) and w >= 0):
                raise ValueError(f"scenario weight must be >= 0, got {name}={w}")
        total = float(sum(weights.values()))
        if total <= 0:
            raise ValueError("scenario weights must not all be 0")
        self.names = list(weights)
        self.probs = np.array([weights[n] / total for n in self.names])
        self.envs = {n: make_rl_env(n, dict(config or {})) for n in self.names}
        first = self.envs[self.names[0]]
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self._active: gym.Env | None = None
        self._scenario = ""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        i = int(self.np_random.choice(len(self.names), p=self.probs)) if len(self.names) > 1 else 0
        self._scenario = self.names[i]
        self._active = self.envs[self._scenario]
        obs, info = self._active.reset(seed=int(self.np_random.integers(2**31 - 1)), options=options)
        info["scenario"] = self._scenario
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self._active.step(action)
        info["scenario"] = self._scenario
        info["is_success"] = bool(info["overtaken"])
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def scenario_weights(scenario: str = "blocking", passive_fraction: float = 0.25) -> dict[str, float]:
    """The training mixture: ``scenario`` with a share ``passive_fraction`` of ``passive`` episodes."""
    if not 0.0 <= passive_fraction <= 1.0:
        raise ValueError(f"passive_fraction must be in [0, 1], got {passive_fraction}")
    if scenario == "passive" or passive_fraction == 0.0:
        return {scenario: 1.0}
    if passive_fraction == 1.0:
        return {"passive": 1.0}
    return {scenario: 1.0 - passive_fraction, "passive": passive_fraction}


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
    """Which model to save as ``<algo>.zip``: the ``best`` evaluation or the ``final`` one."""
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

    ``log_dir`` (default: a new temporary directory) gets SB3's ``progress.csv``, the monitor
    files, ``evaluations.npz`` and the best/final checkpoints;
    ``docs_dir`` (if given) gets ``<algo>_learning_curve.png`` and a copy of ``progress.csv``.
    """
    sb3 = import_sb3()
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)  # small networks on a shared 2-core machine: threads only compete
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if log_dir is None:
        import tempfile

        log_dir = Path(tempfile.mkdtemp(prefix=f"train_{cfg.algo}_"))
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    weights = cfg.weights
    hp = cfg.resolved_hyperparams()
    env_kwargs = {"weights": weights, "config": dict(cfg.env_config)}
    monitor_kwargs = {"info_keywords": ("is_success", "scenario")}

    env = make_vec_env(
        ScenarioMixture, n_envs=cfg.n_envs, seed=cfg.seed, env_kwargs=env_kwargs,
        vec_env_cls=DummyVecEnv, monitor_dir=str(log_dir / "monitor"), monitor_kwargs=monitor_kwargs,
    )  # fmt: skip
    eval_env = make_vec_env(
        ScenarioMixture, n_envs=1, seed=cfg.eval_seed, env_kwargs=env_kwargs, vec_env_cls=DummyVecEnv
    )
    cls = getattr(sb3, SB3_CLASSES[cfg.algo])
    model = cls("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0, **_sb3_kwargs(hp))
    formats = ["csv", "stdout"] if cfg.verbose else ["csv"]
    model.set_logger(configure(str(log_dir), formats))
    callback = _make_eval_callback_class()(
        eval_env,
        eval_seed=cfg.eval_seed,
        n_eval_episodes=cfg.eval_episodes,
        eval_freq=max(cfg.eval_freq // cfg.n_envs, 1),
        best_model_save_path=str(log_dir / "best"),
        log_path=str(log_dir),
        deterministic=True,
        verbose=1 if cfg.verbose else 0,
    )
    log_interval = 1 if cfg.algo == "ppo" else 50
    t0 = time.perf_counter()
    model.learn(
        total_timesteps=cfg.timesteps, callback=callback, log_interval=log_interval, progress_bar=False
    )
    wall = time.perf_counter() - t0
    final_path = log_dir / "final_model.zip"
    model.save(final_path)  # SB3's save never includes the replay buffer (that is save_replay_buffer)

    best_path = log_dir / "best" / "best_model.zip"
    shipped = "best" if cfg.ship == "best" and best_path.is_file() else "final"
    model_path = out_dir / f"{cfg.algo}.zip"
    shutil.copyfile(best_path if shipped == "best" else final_path, model_path)
    evaluations = _evaluations(log_dir / "evaluations.npz")
    best = max(evaluations, key=lambda e: e["mean_reward"]) if evaluations else None
    metadata = {
        "algo": cfg.algo,
        "sb3_class": SB3_CLASSES[cfg.algo],
        "policy": "MlpPolicy",
        "hyperparameters": hp,
        "n_envs": cfg.n_envs,
        "vec_env": "DummyVecEnv (Monitor per env)",
        "timesteps_requested": cfg.timesteps,
        "timesteps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "steps_per_s": round(model.num_timesteps / wall, 1),
        "seed": cfg.seed,
        "eval_seed": cfg.eval_seed,
        "scenario_mix": weights,
        "env_config": dict(cfg.env_config),
        "reward_weights": dataclasses.asdict(OvertakeConfig.from_dict(cfg.env_config).reward),
        "observation": "gp_overtake_env.wrappers.RelativeObservation (float32, 8 features)",
        "action": "gymnasium.wrappers.RescaleAction(env, -1.0, 1.0) of the physical [a, delta]",
        "eval": {"freq_steps": cfg.eval_freq, "episodes": cfg.eval_episodes, "deterministic": True},
        "shipped": shipped,
        "shipped_eval": best if shipped == "best" else (evaluations[-1] if evaluations else None),
        "evaluations": evaluations,
        "versions": versions(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "reproducibility": "seeded; bitwise reproducibility of SB3/torch training across machines is not guaranteed",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    metadata_path = out_dir / f"{cfg.algo}.json"
    metadata_path.write_text(json.dumps(metadata, indent=2) + "\n")
    env.close()
    eval_env.close()

    curve_path = None
    if docs_dir is not None:
        docs_dir = Path(docs_dir)
        docs_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(log_dir / "progress.csv", docs_dir / f"{cfg.algo}_progress.csv")
        curve_path = plot_learning_curve(log_dir, docs_dir / f"{cfg.algo}_learning_curve.png", cfg.algo)
    return TrainResult(model_path, metadata_path, curve_path, log_dir, metadata)


def _sb3_kwargs(hp: Mapping[str, Any]) -> dict[str, Any]:
    """The JSON-friendly hyperparameters as SB3 constructor arguments (net_arch lists etc. as-is)."""
    out = dict(hp)
    if "policy_kwargs" in out:
        out["policy_kwargs"] = dict(out["policy_kwargs"])
    return out


def _evaluations(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    data = np.load(path)
    out = []
    for i, step in enumerate(data["timesteps"]):
        row = {
            "timesteps": int(step),
            "mean_reward": round(float(np.mean(data["results"][i])), 3),
            "std_reward": round(float(np.std(data["results"][i])), 3),
            "mean_ep_length": round(float(np.mean(data["ep_lengths"][i])), 1),
        }
        if "successes" in data.files and len(data["successes"]):
            row["success_rate"] = round(float(np.mean(data["successes"][i])), 3)
        out.append(row)
    return out


def plot_learning_curve(
    log_dir: str | Path, path: str | Path, algo: str = "", title: str | None = None
) -> Path:
    """Episode return and success rate vs environment steps: training (``progress.csv``) and evaluation."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import pandas as pd

    log_dir, path = Path(log_dir), Path(path)
    progress = pd.read_csv(log_dir / "progress.csv")
    evaluations = _evaluations(log_dir / "evaluations.npz")
    fig, (ax_r, ax_s) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    steps = progress.get("time/total_timesteps")
    if steps is not None and "rollout/ep_rew_mean" in progress:
        rows = progress["rollout/ep_rew_mean"].notna()
        ax_r.plot(steps[rows], progress["rollout/ep_rew_mean"][rows], label="training (last 100 episodes)")
        if "rollout/success_rate" in progress:
            ax_s.plot(
                steps[rows], progress["rollout/success_rate"][rows], label="training (last 100 episodes)"
            )
    if evaluations:
        t = np.array([e["timesteps"] for e in evaluations])
        m = np.array([e["mean_reward"] for e in evaluations])
        s = np.array([e["std_reward"] for e in evaluations])
        ax_r.plot(t, m, "o-", ms=3, label="evaluation (deterministic, ±1 std)")
        ax_r.fill_between(t, m - s, m + s, alpha=0.2, color="C1")
        best = int(np.argmax(m))  # the checkpoint EvalCallback keeps as best_model.zip (first maximum)
        ax_r.plot(t[best], m[best], "*", ms=14, color="C3", label="best evaluation (best_model.zip)")
        if "success_rate" in evaluations[0]:
            rate = np.array([e["success_rate"] for e in evaluations])
            ax_s.plot(t, rate, "o-", ms=3, label="evaluation (deterministic)")
            ax_s.plot(t[best], rate[best], "*", ms=14, color="C3", label="best evaluation")
    ax_r.set_ylabel("episode return")
    ax_s.set_ylabel("overtake success rate")
    ax_s.set_ylim(-0.02, 1.02)
    ax_s.set_xlabel("environment steps")
    ax_r.set_title(title if title is not None else f"{algo.upper()} on Overtake-v0".strip())
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# =============================================================================================
# Evaluation on the benchmark families
# =============================================================================================
EVAL_FAMILIES = ("blocking", "passive", "multi_blocker", "late_blocker", "weaver", "noisy")


def evaluate(
    agent_specs: Sequence[tuple[str, Mapping[str, Any]] | str],
    families: Sequence[str] = EVAL_FAMILIES,
    episodes: int = 100,
    seed: int = 0,
    workers: int = 0,
) -> list[dict[str, Any]]:
    """Outcome rates per (agent, family) over ``episodes`` seeded episodes.

    Runs :func:`agents.benchmark.runner.run_benchmark` (the benchmark's episode seeds and
    outcome definitions) and summarises with :func:`agents.benchmark.metrics.summarize`.
    """
    from agents.benchmark.metrics import summarize
    from agents.benchmark.runner import run_benchmark

    records = run_benchmark(
        list(agent_specs), list(families), episodes, seed=seed, workers=workers, progress=False
    )
    rows = []
    for s in summarize(records, families=list(families)):
        rows.append({
            "agent": s.agent, "family": s.family, "episodes": s.n,
            "success_rate": s.success.rate, "collision_rate": s.collision.rate,
            "collision_upper95": s.collision.hi, "off_road_rate": s.off_road.rate,
            "timeout_rate": s.timeout.rate, "error_rate": s.error.rate,
            "time_to_overtake_mean_s": s.time_to_overtake_mean,
            "min_clearance_median_m": s.min_clearance_median,
            "mean_speed_mps": s.mean_speed,
        })  # fmt: skip
    return rows


def _fmt(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The :func:`evaluate` rows as a Markdown table."""
    lines = [
        "| agent | family | n | success | collision (95 % upper bound) | off-road | timeout "
        "| mean time to overtake [s] | median min. clearance [m] | mean speed [m/s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t = r["time_to_overtake_mean_s"]
        lines.append(
            f"| {r['agent']} | {r['family']} | {r['episodes']} | {r['success_rate']:.0%} | "
            f"{r['collision_rate']:.0%} (≤ {r['collision_upper95']:.1%}) | {r['off_road_rate']:.0%} | "
            f"{r['timeout_rate']:.0%} | {_fmt(t, 1)} | {_fmt(r['min_clearance_median_m'], 2)} | "
            f"{_fmt(r['mean_speed_mps'], 1)} |"
        )
    return "\n".join(lines) + "\n"


__all__ = [
    "ALGOS",
    "DEFAULTS",
    "MODELS_DIR",
    "PPOAgent",
    "RLOptions",
    "SACAgent",
    "SB3Agent",
    "ScenarioMixture",
    "TrainConfig",
    "TrainResult",
    "default_model_path",
    "evaluate",
    "load_model",
    "markdown_table",
    "plot_learning_curve",
    "scenario_weights",
    "train",
]
