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
circuit, ``<algo>_traffic.zip`` — trained on three blockers with ``opponent_slots=4`` — against
several opponents on the straight road (``<algo>_circuit_traffic.zip`` on a circuit),
chosen at every ``reset`` from the episode's road and opponents) and ``deterministic`` (the policy's
mean action; with ``False`` the action is sampled from torch's global generator, seeded by
``agent.reset(seed)``). A model is loaded once per agent, on its first use. The observation
follows the model: its JSON record next to the ``.zip`` (``<stem>.json``, written by the training)
names ``track_preview`` and ``opponent_slots``; without one the size decides between the
one-opponent layouts: 8 inputs are the plain features, ``11 + K`` add the road features with ``K``
curvature points (:func:`~gp_overtake_env.wrappers.track_features`, computed on the agent's own
known track). A one-opponent model refuses a race with several opponents (``ValueError`` at
``reset``).

Loading a model file unpickles objects it carries, which can run code: load only the shipped
models and files you trust. Training lives in :mod:`experiments.rl_training`.
"""

from __future__ import annotations

import inspect
import json
import zipfile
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
from gp_overtake_env.wrappers import (
    FEATURE_NAMES,
    MAX_OPPONENT_SLOTS,
    TRACK_FEATURE_NAMES,
    check_opponent_slots,
    check_track_preview,
    observation_size,
    relative_observation,
    track_features,
    traffic_observation,
)

ALGOS = ("ppo", "sac")
SB3_CLASSES = {"ppo": "PPO", "sac": "SAC"}
MODELS_DIR = Path(__file__).resolve().parent / "models"
"""Where the shipped models live: ``<algo>.zip`` (policy) and ``<algo>.json`` (how it was trained)."""
INSTALL_HINT = "pip install 'gp-overtake[rl]'"
TRAIN_HINT = "gp-overtake train --algo {algo}"
CIRCUIT_SUFFIX = "_circuit"
"""The circuit policies are ``<algo>_circuit.zip`` (``gp-overtake train --circuit``)."""
TRAFFIC_SUFFIX = "_traffic"
"""The traffic policies are ``<algo>_traffic.zip`` (``gp-overtake train --traffic``)."""


def model_suffix(circuit: bool = False, traffic: bool = False) -> str:
    """The file-stem suffix of a model trained for that road and opponents (``""``, ``_circuit``,
    ``_traffic`` or ``_circuit_traffic``)."""
    return (CIRCUIT_SUFFIX if circuit else "") + (TRAFFIC_SUFFIX if traffic else "")


def import_sb3() -> Any:
    """``stable_baselines3``, or an ``ImportError`` that says how to install it."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError(
            f"the RL agents need stable-baselines3 (the 'rl' extra): {INSTALL_HINT}  [{exc}]"
        ) from exc
    return stable_baselines3


def default_model_path(algo: str, circuit: bool = False, traffic: bool = False) -> Path:
    """The shipped model of ``algo``: ``agents/models/<algo><suffix>.zip`` (:func:`model_suffix`)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    return MODELS_DIR / f"{algo}{model_suffix(circuit, traffic)}.zip"


def _missing_model(algo: str, path: Path) -> FileNotFoundError:
    traffic = path.stem.endswith(TRAFFIC_SUFFIX)
    circuit = path.stem.removesuffix(TRAFFIC_SUFFIX).endswith(CIRCUIT_SUFFIX)
    hint = TRAIN_HINT.format(algo=algo) + " --circuit" * circuit + " --traffic" * traffic
    return FileNotFoundError(
        f"no {algo.upper()} model at {path}; train one with `{hint}` (or pass model_path=...)"
    )


def track_preview_of(observation_size: int) -> int:
    """How many curvature points a one-opponent policy with this many inputs reads (0: the plain 8 features)."""
    plain, road = len(FEATURE_NAMES), len(FEATURE_NAMES) + len(TRACK_FEATURE_NAMES)
    if observation_size == plain:
        return 0
    if observation_size > road:
        return observation_size - road
    raise ValueError(
        f"a policy input of {observation_size} features is no one-opponent RelativeObservation: {plain} "
        f"(plain) or {road} + K (with K >= 1 curvature points); a several-opponent model needs its JSON record"
    )


def observation_layout(path: Path, size: int) -> tuple[int, int]:
    """``(track_preview, opponent_slots)`` of the model at ``path`` with ``size`` inputs: from its JSON
    record (``<stem>.json``) if it has one that names them, else the one-opponent layout of that size."""
    record = path.with_suffix(".json")
    meta: dict[str, Any] = {}
    if record.is_file():
        try:
            loaded = json.loads(record.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"the model record {record} is not readable JSON: {exc}") from exc
        meta = loaded if isinstance(loaded, dict) else {}
    if "opponent_slots" not in meta:
        return track_preview_of(size), 0
    preview = check_track_preview(meta.get("track_preview", 0))
    slots = check_opponent_slots(meta["opponent_slots"])
    if observation_size(preview, slots) != size:
        raise ValueError(
            f"{record} says track_preview={preview}, opponent_slots={slots} "
            f"({observation_size(preview, slots)} inputs), but the model takes {size}"
        )
    return preview, slots


POLICY_MODULES = {"ppo": "stable_baselines3.common.policies", "sac": "stable_baselines3.sac.policies"}
"""Where each algorithm's built-in policy class lives (what a model's ``data`` record names)."""


def sb3_parameters(algo: str) -> set[str]:
    """The keyword arguments the SB3 class of ``algo`` takes besides its policy and env (empty
    without stable-baselines3: then nothing can be checked, and training will say what is missing)."""
    try:
        import stable_baselines3 as sb3
    except ImportError:
        return set()
    parameters = inspect.signature(getattr(sb3, SB3_CLASSES[algo]).__init__).parameters
    return set(parameters) - {"self", "policy", "env"}


def check_model_file(algo: str, path: Path) -> None:
    """``ValueError`` unless ``path`` looks like an SB3 model of ``algo``: a zip with its ``data`` record
    and ``policy.pth``, whose policy is not another algorithm's built-in one. Cheap (no torch, no
    unpickling), so a wrong file fails at ``agents.make``, not deep inside SB3 at the first ``act``."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            data = json.loads(archive.read("data")) if "data" in names else None
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise ValueError(f"{algo}: model_path {path} is not a stable-baselines3 model (.zip): {exc}") from exc
    if not isinstance(data, dict) or "policy.pth" not in names:
        raise ValueError(
            f"{algo}: model_path {path} is not a stable-baselines3 model (no data record or policy.pth)"
        )
    policy = data.get("policy_class")
    module = policy.get("__module__") if isinstance(policy, dict) else None
    owner = next((name for name, owner_module in POLICY_MODULES.items() if owner_module == module), algo)
    if owner != algo:  # a custom policy class names no built-in module: not judged here
        raise ValueError(
            f"{algo}: model_path {path} holds a {owner.upper()} model; use agents.make({owner!r}, env, ...)"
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
    max_opponents: ClassVar[int] = MAX_OPPONENT_SLOTS  # a model with that many slots; checked at reset

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        import_sb3()  # fail at construction, with the install hint
        self._models: dict[Path, tuple[Any, int, int]] = {}  # path -> (model, curvature points, slots)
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
            else default_model_path(
                self.algo, circuit=self.spec.on_circuit, traffic=self.spec.opponent_count > 1
            )
        )
        if not path.is_file():
            raise _missing_model(self.algo, path)
        if path not in self._models:
            check_model_file(self.algo, path)
        return path

    def _loaded(self) -> tuple[Any, int, int]:
        """The model of :attr:`model_path` and its :func:`observation_layout`, loaded once and cached."""
        if self.model_path not in self._models:
            model = load_model(self.algo, self.model_path)
            size = int(model.observation_space.shape[0])
            self._models[self.model_path] = (model, *observation_layout(self.model_path, size))
        return self._models[self.model_path]

    @property
    def model(self) -> Any:
        """The SB3 model of :attr:`model_path`, loaded on first use and then cached."""
        return self._loaded()[0]

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.model_path = self._model_path()
        count = self.spec.opponent_count
        if count > 1 and not self._loaded()[2]:  # (loads the model: with one opponent it waits for act)
            raise ValueError(
                f"{self.name}: the model {self.model_path.name} sees one opponent and this episode has {count}; "
                f"use a several-opponent model (`{TRAIN_HINT.format(algo=self.algo)} --traffic`)"
            )
        if not self.options.deterministic and seed is not None:
            import torch

            torch.manual_seed(seed)  # SB3 samples actions from torch's global generator

    def observation(self, obs: np.ndarray) -> np.ndarray:
        """The policy's input: :class:`RelativeObservation` of the physical observation (with the
        road features when the model was trained with them)."""
        _, preview, slots = self._loaded()
        if slots:
            features = traffic_observation(obs, self.spec, self.spec.opponent_count, slots)
        else:
            features = relative_observation(obs, self.spec)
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
    """PPO (stable-baselines3), shipped as ``agents/models/ppo.zip``, ``ppo_circuit.zip``, ``ppo_traffic.zip``
    and ``ppo_circuit_traffic.zip``."""

    name: ClassVar[str] = "ppo"
    algo: ClassVar[str] = "ppo"


class SACAgent(SB3Agent):
    """SAC (stable-baselines3), shipped as ``agents/models/sac.zip``, ``sac_circuit.zip``, ``sac_traffic.zip``
    and ``sac_circuit_traffic.zip``."""

    name: ClassVar[str] = "sac"
    algo: ClassVar[str] = "sac"
