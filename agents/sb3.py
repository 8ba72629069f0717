"""The stable-baselines3 adapter: trained PPO and SAC policies as agents (``pip install 'gp-overtake[rl]'``).

``agents.make("ppo", env)`` / ``agents.make("sac", env)``. The policies were trained on the RL
view of the env (:func:`gp_overtake_env.wrappers.make_rl_env`:
:class:`~gp_overtake_env.wrappers.RelativeObservation` and ``RescaleAction(env, -1, 1)``), but the
agents drive the *raw* env like every other controller: :meth:`SB3Agent.act` maps the physical
observation through :func:`~gp_overtake_env.wrappers.relative_observation` (the wrapper's own
function, with the episode's config), runs ``model.predict`` and maps the ``[-1, 1]`` action back
to the physical ``[a, delta]`` with Gymnasium's own ``RescaleAction`` transform
(:func:`gymnasium.wrappers.utils.rescale_box` on the env's action space, the very function the
wrapper applies). Options (:class:`RLOptions`): ``model_path`` (default: the shipped
``agents/models/<algo>.zip`` on the straight road, ``<algo>_circuit.zip`` — trained on the
``circuit`` scenario with the road features of ``RelativeObservation(track_preview=12)`` — on a
circuit, chosen at every ``reset`` from the episode's road) and ``deterministic`` (the policy's mean action; with ``False`` the
action is sampled from torch's global generator, seeded by ``agent.reset(seed)``). A model is
loaded once per agent, on its first ``act``. The observation follows the model: 8 inputs are the
plain features, ``11 + K`` add the road features with ``K`` curvature points
(:func:`~gp_overtake_env.wrappers.track_features`, computed on the agent's own known track).

Loading a model file unpickles objects it carries, which can run code: load only the shipped
models and files you trust. Training lives in :mod:`experiments.rl_training`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.wrappers.utils import rescale_box

from agents.base import Agent
from agents.validation import check_bool
from gp_overtake_env.policies import load_for_inference
from gp_overtake_env.wrappers import FEATURE_NAMES, TRACK_FEATURE_NAMES, relative_observation, track_features

ALGOS = ("ppo", "sac")
SB3_CLASSES = {"ppo": "PPO", "sac": "SAC"}
MODELS_DIR = Path(__file__).resolve().parent / "models"
"""Where the shipped models live: ``<algo>.zip`` (policy) and ``<algo>.json`` (how it was trained)."""
INSTALL_HINT = "pip install 'gp-overtake[rl]'"
TRAIN_HINT = "gp-overtake train --algo {algo}"
CIRCUIT_SUFFIX = "_circuit"
"""The circuit policies are ``<algo>_circuit.zip`` (``gp-overtake train --circuit``)."""


def import_sb3() -> Any:
    """``stable_baselines3``, or an ``ImportError`` that says how to install it."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError(
            f"the RL agents need stable-baselines3 (the 'rl' extra): {INSTALL_HINT}  [{exc}]"
        ) from exc
    return stable_baselines3


def default_model_path(algo: str, circuit: bool = False) -> Path:
    """The shipped model of ``algo``: ``agents/models/<algo>.zip``, or ``<algo>_circuit.zip`` for a circuit."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    return MODELS_DIR / f"{algo}{CIRCUIT_SUFFIX if circuit else ''}.zip"


def _missing_model(algo: str, path: Path) -> FileNotFoundError:
    hint = TRAIN_HINT.format(algo=algo) + (" --circuit" if path.stem.endswith(CIRCUIT_SUFFIX) else "")
    return FileNotFoundError(
        f"no {algo.upper()} model at {path}; train one with `{hint}` (or pass model_path=...)"
    )


def track_preview_of(observation_size: int) -> int:
    """How many curvature points a policy with this many inputs reads (0: the plain 8 features)."""
    plain, road = len(FEATURE_NAMES), len(FEATURE_NAMES) + len(TRACK_FEATURE_NAMES)
    if observation_size == plain:
        return 0
    if observation_size > road:
        return observation_size - road
    raise ValueError(
        f"a policy input of {observation_size} features is no RelativeObservation: {plain} (plain) "
        f"or {road} + K (with K >= 1 curvature points)"
    )


def load_model(algo: str, path: str | Path) -> Any:
    """Load an SB3 model for inference (CPU; schedules replaced, so other SB3 versions load it too)."""
    sb3 = import_sb3()
    path = Path(path)
    if not path.is_file():
        raise _missing_model(algo, path)
    return load_for_inference(getattr(sb3, SB3_CLASSES[algo]), path)


@dataclass(frozen=True)
class RLOptions:
    """Options of :class:`PPOAgent` and :class:`SACAgent`."""

    model_path: str | None = None
    """The SB3 ``.zip``; ``None`` means the shipped ``agents/models/<algo>.zip``."""
    deterministic: bool = True
    """Act with the policy's mean (``True``) or sample from it."""

    def __post_init__(self) -> None:
        if self.model_path is not None and not isinstance(self.model_path, (str, Path)):
            raise ValueError(f"model_path must be a path or None, got {self.model_path!r}")
        check_bool("deterministic", self.deterministic)


class SB3Agent(Agent):
    """A trained stable-baselines3 policy driving the raw (physical) ``Overtake-v0``."""

    algo: ClassVar[str] = ""
    Options: ClassVar[type] = RLOptions

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        import_sb3()  # fail at construction, with the install hint
        self._models: dict[Path, tuple[Any, int]] = {}  # path -> (model, its curvature points)
        self.model_path = self._model_path()
        space = env.unwrapped.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (2,):
            raise TypeError(f"{type(self).__name__} needs the raw env's Box(2,) action space, got {space}")
        # Exactly what RescaleAction(env, -1.0, 1.0).action() applies: the same function of the same box.
        _, _, self._to_physical = rescale_box(space, np.full(space.shape, -1.0), np.full(space.shape, 1.0))

    def _model_path(self) -> Path:
        """``model_path``, or the shipped model for the current episode's road; it must exist."""
        path = (
            Path(self.options.model_path)
            if self.options.model_path
            else default_model_path(self.algo, circuit=self.spec.on_circuit)
        )
        if not path.is_file():
            raise _missing_model(self.algo, path)
        return path

    def _loaded(self) -> tuple[Any, int]:
        """The model of :attr:`model_path` and its :func:`track_preview_of`, loaded once and cached."""
        if self.model_path not in self._models:
            model = load_model(self.algo, self.model_path)
            self._models[self.model_path] = (model, track_preview_of(int(model.observation_space.shape[0])))
        return self._models[self.model_path]

    @property
    def model(self) -> Any:
        """The SB3 model of :attr:`model_path`, loaded on first use and then cached."""
        return self._loaded()[0]

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.model_path = self._model_path()
        if not self.options.deterministic and seed is not None:
            import torch

            torch.manual_seed(seed)  # SB3 samples actions from torch's global generator

    def observation(self, obs: np.ndarray) -> np.ndarray:
        """The policy's input: :class:`RelativeObservation` of the physical observation (with the
        road features when the model was trained with them)."""
        features = relative_observation(obs, self.spec)
        preview = self._loaded()[1]
        if not preview:
            return features
        return np.concatenate([features, track_features(obs, self.spec, preview)])

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """The normalised action in ``[-1, 1]`` as the physical ``[a, delta]`` (``RescaleAction``)."""
        return np.asarray(self._to_physical(np.asarray(action)), dtype=np.float64)

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        obs = self.checked_observation(obs)
        action, _ = self.model.predict(self.observation(obs), deterministic=self.options.deterministic)
        return self.to_physical(action)


class PPOAgent(SB3Agent):
    """PPO (stable-baselines3), shipped as ``agents/models/ppo.zip`` and ``ppo_circuit.zip``."""

    name: ClassVar[str] = "ppo"
    algo: ClassVar[str] = "ppo"


class SACAgent(SB3Agent):
    """SAC (stable-baselines3), shipped as ``agents/models/sac.zip`` and ``sac_circuit.zip``."""

    name: ClassVar[str] = "sac"
    algo: ClassVar[str] = "sac"
