"""Training a defender: a stable-baselines3 PPO opponent whose reward is to keep the EV behind.

:class:`DefenderEnv` is a Gymnasium env for the *opponent's* side: the learner drives ``tv_0`` of
the multi-agent env (:func:`gp_overtake_env.multiagent.parallel_env`, whose
:class:`~gp_overtake_env.multiagent.DefenderReward` is the reward), the EV is an attacker drawn per
episode from a mixture of controllers (``agents.make(name, core)``, default ``rule`` and
``mpc``) with the env's seeded ``np_random``. Observation: the opponent's observation made
relative (:func:`gp_overtake_env.policies.relative_opponent_observation`, float32); action:
``[-1, 1]²`` mapped to ``[tv_u_min, tv_u_max]``. The traffic rules (road keeper, no reversing)
hold for the learner as for any policy.

:func:`train` (``python -m experiments.defender``) trains PPO with SB3's own loop and evaluation
callback, then writes the model and its card (``learned_defender.zip`` / ``.json``: attackers,
steps, wall time, hyperparameters, evaluations, ``"observation": "relative"``, which
:class:`~gp_overtake_env.policies.SB3Policy` reads) and the learning curve. The shipped defender
is ``tv_behavior="learned_defender"``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import agents
from agents.base import Agent
from agents.sb3 import MODELS_DIR
from agents.threads import limit_threads
from experiments.learning_curves import plot_learning_curve, read_evaluations
from experiments.rl_training import PPO_DEFAULTS, _make_eval_callback_class, versions
from experiments.usage import as_usage_error, positive_int
from gp_overtake_env.multiagent import parallel_env
from gp_overtake_env.policies import SHIPPED_MODELS, relative_opponent_observation
from gp_overtake_env.wrappers import make_rl_env

DEFAULT_ATTACKERS = ("rule", "mpc")
HYPERPARAMETERS: dict[str, Any] = {
    **PPO_DEFAULTS,  # the EV's PPO baseline's, with a smaller network and a wider initial std
    "policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "log_std_init": -0.5},
}


class DefenderEnv(gym.Env[np.ndarray, np.ndarray]):
    """The defender's side of ``Overtake-v0`` (see the module doc)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        scenario: str = "blocking",
        attackers: Sequence[str] = DEFAULT_ATTACKERS,
        config: Mapping[str, Any] | None = None,
        max_episode_steps: int = 150,
    ) -> None:
        if not attackers:
            raise ValueError("DefenderEnv needs at least one attacker")
        self.race = parallel_env(scenario, config, max_episode_steps=max_episode_steps)
        if self.race.opponent_count != 1:
            raise ValueError(
                f"DefenderEnv trains one defender; scenario {scenario!r} races {self.race.opponent_count}"
            )
        core = self.race.core
        self.attackers: dict[str, Agent] = {name: agents.make(name, core) for name in attackers}
        self.attacker_names = tuple(attackers)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(8,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.attacker = self.attackers[self.attacker_names[0]]
        self.attacker_name = self.attacker_names[0]
        self._obs: dict[str, np.ndarray] = {}
        self._infos: dict[str, Any] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        core_seed = int(self.np_random.integers(2**31 - 1))
        self.attacker_name = self.attacker_names[int(self.np_random.integers(len(self.attacker_names)))]
        self.attacker = self.attackers[self.attacker_name]
        self._obs, self._infos = self.race.reset(seed=core_seed)
        self.attacker.reset(core_seed)
        return relative_opponent_observation(self._obs["tv_0"]), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ev_action = self.attacker.act(self._obs["ev"], self._infos["ev"])
        box = self.race.action_space("tv_0")
        assert isinstance(box, gym.spaces.Box)
        lo, hi = box.low, box.high
        tv_action = lo + (np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) + 1.0) * 0.5 * (hi - lo)
        self._obs, rewards, terms, truncs, self._infos = self.race.step({"ev": ev_action, "tv_0": tv_action})
        terminated, truncated = bool(terms["tv_0"]), bool(truncs["tv_0"])
        info = self._info()
        if terminated or truncated:  # held while the EV did not get past: the defender's success
            info["is_success"] = not self._infos["ev"]["overtaken"] and not self._infos["ev"]["collision"]
        return (
            relative_opponent_observation(self._obs["tv_0"]),
            float(rewards["tv_0"]),
            terminated,
            truncated,
            info,
        )

    def _info(self) -> dict[str, Any]:
        return {**self._infos.get("tv_0", {}), "attacker": self.attacker_name}


def train(
    timesteps: int = 200_000,
    attackers: Sequence[str] = DEFAULT_ATTACKERS,
    seed: int = 0,
    n_envs: int = 2,
    out_dir: Path | None = None,
    log_dir: Path | None = None,
    docs_dir: Path | None = None,
    eval_episodes: int = 20,
    eval_freq: int = 20_000,
) -> dict[str, Any]:
    """Train the defender with PPO; write ``learned_defender.zip`` / ``.json`` into ``out_dir``
    (default: where the shipped one lives) and the learning curve; return the card."""
    import stable_baselines3 as sb3
    import torch  # noqa: F401  (imported first, so that limit_threads limits it)
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    shipped = SHIPPED_MODELS["learned_defender"]
    out_dir = Path(out_dir) if out_dir is not None else shipped.parent
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="train_defender_"))
    out_dir.mkdir(parents=True, exist_ok=True)
    log_dir.mkdir(parents=True, exist_ok=True)
    env_kwargs = {"attackers": tuple(attackers)}
    with limit_threads(1):
        env = make_vec_env(
            DefenderEnv, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, vec_env_cls=DummyVecEnv,
            monitor_dir=str(log_dir / "monitor"), monitor_kwargs={"info_keywords": ("is_success", "attacker")},
        )  # fmt: skip
        eval_env = make_vec_env(DefenderEnv, n_envs=1, seed=seed + 10_000, env_kwargs=env_kwargs)
        model = sb3.PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **HYPERPARAMETERS)
        model.set_logger(configure(str(log_dir), ["csv"]))
        callback = _make_eval_callback_class()(
            eval_env, eval_seed=seed + 10_000, n_eval_episodes=eval_episodes,
            eval_freq=max(eval_freq // n_envs, 1), best_model_save_path=str(log_dir / "best"),
            log_path=str(log_dir), deterministic=True, verbose=0,
        )  # fmt: skip
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps, callback=callback, progress_bar=False)
        wall = time.perf_counter() - t0
    final = log_dir / "final_model.zip"
    model.save(final)
    best = log_dir / "best" / "best_model.zip"
    model_path = out_dir / "learned_defender.zip"
    shutil.copyfile(best if best.is_file() else final, model_path)
    evaluations = read_evaluations(log_dir / "evaluations.npz")
    card = {
        "name": "learned_defender",
        "sb3_class": "PPO",
        "policy": "MlpPolicy",
        "observation": "relative",
        "observation_doc": "gp_overtake_env.policies.relative_opponent_observation (float32, 4 + 4K features)",
        "action": "[-1, 1]^2 mapped linearly to [tv_u_min, tv_u_max]",
        "reward": "gp_overtake_env.multiagent.DefenderReward (defaults)",
        "scenario": "blocking",
        "attackers": list(attackers),
        "hyperparameters": HYPERPARAMETERS,
        "n_envs": n_envs,
        "timesteps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "steps_per_s": round(model.num_timesteps / wall, 1),
        "seed": seed,
        "eval_seed": seed + 10_000,
        "shipped": "best" if best.is_file() else "final",
        "evaluations": evaluations,
        "versions": versions(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    model_path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    curve = plot_learning_curve(log_dir, log_dir / "learning_curve.png", "defender")
    if docs_dir is not None:
        docs_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(curve, docs_dir / "defender_learning_curve.png")
    env.close()
    eval_env.close()
    return card


def retrain_attacker(
    timesteps: int = 100_000,
    out_path: Path = MODELS_DIR / "ppo_vs_defender.zip",
    start_from: Path = MODELS_DIR / "ppo.zip",
    defender: str = "learned_defender",
    seed: int = 0,
    n_envs: int = 4,
) -> dict[str, Any]:
    """The other side's round: the shipped PPO EV fine-tuned against the defender.

    ``blocking`` starts with ``tv_behavior=defender``, the EV's RL view
    (:func:`gp_overtake_env.wrappers.make_rl_env`), SB3's ``learn`` continued from ``start_from``;
    writes ``out_path`` and its card (``.json``) and returns the card. Race it with
    ``agents.make("ppo", env, model_path=...)``.
    """
    import stable_baselines3 as sb3
    import torch  # noqa: F401  (imported first, so that limit_threads limits it)
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    config = {"tv_behavior": defender}
    with limit_threads(1):
        env = make_vec_env(
            make_rl_env, n_envs=n_envs, seed=seed, vec_env_cls=DummyVecEnv,
            env_kwargs={"scenario": "blocking", "config": config},
        )  # fmt: skip
        # The baseline's own schedules (its card: 3e-4, clip 0.2), not the inference loader's zeros.
        lr, clip = PPO_DEFAULTS["learning_rate"], PPO_DEFAULTS["clip_range"]
        schedules = {"learning_rate": lr, "lr_schedule": lambda _: lr, "clip_range": lambda _: clip}
        model = sb3.PPO.load(start_from, env=env, device="cpu", custom_objects=schedules)
        model.set_random_seed(seed)
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps, reset_num_timesteps=False, progress_bar=False)
        wall = time.perf_counter() - t0
    out_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(out_path)
    card = {
        "name": out_path.stem, "algo": "ppo", "sb3_class": sb3.PPO.__name__, "start_from": str(start_from.name),
        "opponent": defender, "scenario": "blocking", "timesteps": timesteps, "n_envs": n_envs, "seed": seed,
        "wall_time_s": round(wall, 1), "versions": versions(), "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
    }  # fmt: skip
    out_path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    env.close()
    return card


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.defender", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--timesteps", type=positive_int, default=200_000)
    parser.add_argument(
        "--attackers", default=",".join(DEFAULT_ATTACKERS), help="comma-separated agent names"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=positive_int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="model directory (default: the shipped one's)")
    parser.add_argument("--log-dir", type=Path, default=None)
    parser.add_argument("--docs-dir", type=Path, default=None)
    parser.add_argument(
        "--retrain-attacker", type=Path, default=None, metavar="OUT.zip",
        help="instead: fine-tune the shipped PPO EV against the shipped defender for --timesteps, into OUT.zip",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.retrain_attacker is not None:
        card = retrain_attacker(args.timesteps, args.retrain_attacker, seed=args.seed)
        print(json.dumps({k: card[k] for k in ("timesteps", "wall_time_s", "opponent")}))
        return 0
    card = train(
        args.timesteps, tuple(a for a in args.attackers.split(",") if a), args.seed, args.n_envs,
        args.out, args.log_dir, args.docs_dir,
    )  # fmt: skip
    print(json.dumps({k: card[k] for k in ("timesteps", "wall_time_s", "attackers", "shipped")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.defender"))
