"""Opponents as policies: a small protocol, a registry, and trained SB3 policies as opponents.

An opponent policy drives one TV. The env calls ``reset(seed, config)`` at every episode start
(``config`` is that opponent's own :class:`~gp_overtake_env.config.OvertakeConfig`: the shared
fields plus its entry of ``opponents``, so ``config.tv_init`` is its start and ``config.track``
its road) and ``act(observation)`` every step, which returns its input ``[ux, uy]`` [m/s²].
The opponent's observation is the *true* state, ``[ev(4), own(4), others(4 (K - 1))]``, the
others in their configured order (:func:`gp_overtake_env.traffic.opponent_observation`).

A user's opponent is a dozen lines::

    from gp_overtake_env import policies

    class Swerver:
        \"\"\"Steers towards the EV's side, at full lateral authority.\"\"\"

        def reset(self, seed, config):
            self.uy_max = config.tv_u_max[1]

        def act(self, observation):
            ev_d, own_y = observation[1], observation[6]
            return [0.0, self.uy_max if ev_d > own_y else -self.uy_max]

    policies.register("swerver", Swerver)
    env = gym.make("Overtake-v0", scenario="blocking", config={"tv_behavior": "swerver"})

The env validates what ``act`` returns (two finite numbers, else ``ValueError`` naming the
opponent), clips it to ``tv_u_min``/``tv_u_max``, and — for every policy that is not one of
the built-in behaviours — applies the *road keeper* (the TV can always stop laterally before the
road edge) and forbids reversing; with several opponents every one keeps its place in the train
(:mod:`gp_overtake_env.traffic`), so opponents never crash into each other or leave the road, whatever
a policy asks for.

Built-in members: every behaviour of :data:`gp_overtake_env.opponents.BEHAVIORS`, under its
name, and the trained opponents that ship with the package (:data:`SHIPPED_MODELS`:
``learned_defender``). ``"sb3:<path.zip>"`` names a trained stable-baselines3 policy (:class:`SB3Policy`).
**Loading a model file unpickles objects it carries, which can run code**: the env loads only
the shipped models and the paths a user names in ``tv_behavior``, never anything fetched
implicitly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from gp_overtake_env.errors import ConfigError
from gp_overtake_env.opponents import BEHAVIORS, TVBehavior

if TYPE_CHECKING:
    from gp_overtake_env.config import OvertakeConfig

SB3_PREFIX = "sb3:"
"""``tv_behavior`` prefix of a trained stable-baselines3 policy: ``"sb3:<path.zip>"``."""
SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG")
"""The stable-baselines3 classes :class:`SB3Policy` tries, in this order."""


@runtime_checkable
class OpponentPolicy(Protocol):
    """What drives one opponent: ``reset`` at every episode start, ``act`` every step."""

    def reset(self, seed: int | None, config: OvertakeConfig) -> None:
        """Start of an episode: ``seed`` for any randomness of the policy, ``config`` this opponent's."""

    def act(self, observation: np.ndarray) -> Sequence[float] | np.ndarray:
        """The input ``[ux, uy]`` for the true ``observation`` ``[ev, own, others...]``."""
        ...


PolicyFactory = Callable[[], OpponentPolicy]
"""Makes a fresh policy (one per opponent and env)."""


class BehaviorPolicy:
    """A built-in behaviour (:mod:`gp_overtake_env.opponents`) as an :class:`OpponentPolicy`.

    The env drives built-ins through :meth:`control` on its own state tuples (the fast path,
    bit-identical to the one-opponent env); :meth:`act` is the protocol's entry point on an
    observation, for users and the multi-agent API.
    """

    builtin = True

    def __init__(self, behavior_class: type[TVBehavior]) -> None:
        self.behavior_class = behavior_class
        self.behavior: TVBehavior | None = None
        self._started = False

    def reset(self, seed: int | None, config: OvertakeConfig) -> None:
        from gp_overtake_env.circuit import circuit_road  # circuit imports the config

        self.behavior = self.behavior_class(config, circuit_road(config))
        self._started = False

    def control(self, ev_state: tuple[float, ...], tv_state: tuple[float, ...]) -> tuple[float, float]:
        """The behaviour's input for the true states (starts its episode on the first call)."""
        behavior = self.behavior
        if behavior is None:
            raise RuntimeError("reset() the policy before asking it to act")
        if not self._started:  # the behaviour's own start, from the first states it sees
            behavior.reset(tv_state, ev_state)
            self._started = True
        return behavior.control(ev_state, tv_state)

    def act(self, observation: np.ndarray) -> tuple[float, float]:
        obs = [float(v) for v in observation]
        return self.control(tuple(obs[0:4]), tuple(obs[4:8]))


RELATIVE_SCALES = (50.0, 5.0, 0.2, 10.0, 50.0, 5.0, 1.0, 50.0)
"""Scales of :func:`relative_opponent_observation`'s first eight features [m, m, rad, m/s, m/s, m, m/s, m/s]."""


def relative_opponent_observation(observation: np.ndarray) -> np.ndarray:
    """An opponent's observation made translation-invariant and scaled to about ``[-1, 1]`` (for learning).

    From ``[ev(4), own(4), others...]`` (:func:`gp_overtake_env.traffic.opponent_observation`): ``[(x - s) / 50, d / 5,
    phi / 0.2, (v - vx) / 10, vx / 50, y / 5, vy, v / 50]``, then per other opponent
    ``[(x_o - x) / 50, y_o / 5, (vx_o - vx) / 10, vy_o]``; the same shape ``(4 + 4K,)``, float32.
    """
    obs = np.asarray(observation, dtype=np.float64)
    s, d, phi, v, x, vx, y, vy = obs[:8]
    scales = RELATIVE_SCALES
    head = [(x - s) / scales[0], d / scales[1], phi / scales[2], (v - vx) / scales[3], vx / scales[4]]
    head += [y / scales[5], vy / scales[6], v / scales[7]]
    others = obs[8:].reshape(-1, 4)
    rest = np.column_stack(
        [(others[:, 0] - x) / 50.0, others[:, 2] / 5.0, (others[:, 1] - vx) / 10.0, others[:, 3]]
    ).reshape(-1)
    return np.concatenate([head, rest]).astype(np.float32)


OBSERVATIONS = ("raw", "relative")
"""What an SB3 opponent's model takes: the opponent observation as it is, or
:func:`relative_opponent_observation` of it."""


class SB3Policy:
    """A trained stable-baselines3 policy as an opponent (``tv_behavior="sb3:<path.zip>"``).

    The model takes the opponent observation (shape ``(4 + 4K,)``), as it is (``observation=
    "raw"``) or made relative (``"relative"``, :func:`relative_opponent_observation`);
    for ``sb3:<path.zip>`` a model card ``<path>.json`` next to it may say which (its
    ``"observation"`` key; default ``"raw"``). It acts in physical units or, when its action space
    is ``Box(-1, 1, (2,))``, normalised: then the action is mapped linearly to ``[tv_u_min,
    tv_u_max]``. ``predict`` is deterministic (the policy's mean action). The model loads once, at
    construction, on the CPU; torch's global generator is left untouched. Loading unpickles
    objects the file carries: trusted files only.
    """

    builtin = False

    def __init__(self, path: str | os.PathLike[str], observation: str | None = None) -> None:
        self.path = Path(path)
        self.observation = observation if observation is not None else _card_observation(self.path)
        if self.observation not in OBSERVATIONS:
            raise ConfigError(
                f"opponent model {self.path}: observation must be one of {OBSERVATIONS}, got {self.observation!r}"
            )
        self.model = load_sb3_model(self.path)
        space = self.model.action_space
        self.normalised = bool(
            getattr(space, "shape", None) == (2,)
            and np.all(np.asarray(space.low) == -1.0)
            and np.all(np.asarray(space.high) == 1.0)
        )
        self.obs_shape = tuple(getattr(self.model.observation_space, "shape", ()) or ())
        self._lo = np.zeros(2)
        self._hi = np.zeros(2)

    def reset(self, seed: int | None, config: OvertakeConfig) -> None:
        self._lo, self._hi = np.array(config.tv_u_min), np.array(config.tv_u_max)

    def act(self, observation: np.ndarray) -> np.ndarray:
        if self.observation == "relative":
            obs = relative_opponent_observation(observation)
        else:
            obs = np.asarray(observation, dtype=np.float32)
        if self.obs_shape and obs.shape != self.obs_shape:
            raise ValueError(
                f"opponent model {self.path} takes observations of shape {self.obs_shape}, the env gives "
                f"{obs.shape} (4 + 4 per opponent): was it trained with this many opponents?"
            )
        action, _ = self.model.predict(obs, deterministic=True)
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if self.normalised:
            action = self._lo + (np.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (self._hi - self._lo)
        return action


def _card_observation(path: Path) -> str:
    """The ``"observation"`` of the model card ``<path>.json`` next to a model, ``"raw"`` without one."""
    card = path.with_suffix(".json")
    if not card.is_file():
        return "raw"
    try:
        value = json.loads(card.read_text()).get("observation", "raw")
    except (OSError, ValueError, AttributeError) as exc:
        raise ConfigError(f"opponent model card {card} is not a JSON object: {exc}") from None
    return str(value)


def _no_schedule(_progress: float) -> float:
    """The schedules of a model loaded for inference (a function, not a lambda: the model pickles)."""
    return 0.0


def load_for_inference(cls: Any, path: str | os.PathLike[str]) -> Any:
    """``cls.load(path)`` for inference: CPU, schedules replaced (so other SB3 versions load it too),
    every global generator left untouched — torch's (building the policy draws initial weights from
    it, then the saved ones replace them), numpy's and Python's (SB3 reseeds them with the model's
    training seed). Shared by the opponents and :func:`agents.sb3.load_model`."""
    import random

    import numpy as np
    import torch

    custom_objects = {"learning_rate": 0.0, "lr_schedule": _no_schedule, "clip_range": _no_schedule}
    python_state, numpy_state = random.getstate(), np.random.get_state()
    try:
        with torch.random.fork_rng(devices=[]):
            return cls.load(path, device="cpu", custom_objects=custom_objects, print_system_info=False)
    finally:
        random.setstate(python_state)
        np.random.set_state(numpy_state)


def load_sb3_model(path: Path) -> Any:
    """Load the SB3 model at ``path`` (the first of :data:`SB3_ALGOS` that reads it) for inference."""
    if not path.is_file():
        raise ConfigError(f"tv_behavior 'sb3:{path}': no model file there")
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:
        raise ImportError(
            f"an sb3: opponent needs stable-baselines3: pip install 'gp-overtake[rl]'  [{exc}]"
        ) from exc
    errors = []
    for name in SB3_ALGOS:
        try:
            return load_for_inference(getattr(sb3, name), path)
        except Exception as exc:  # noqa: BLE001 - the wrong class for this file: try the next
            errors.append(f"{name}: {type(exc).__name__}")
    raise ConfigError(
        f"tv_behavior 'sb3:{path}': not a model of {', '.join(SB3_ALGOS)} ({'; '.join(errors)})"
    )


_REGISTRY: dict[str, PolicyFactory] = {}

SHIPPED_MODELS: dict[str, Path] = {
    "learned_defender": Path(__file__).resolve().parent / "opponent_models" / "learned_defender.zip",
}
"""Trained opponents that ship with the package, by ``tv_behavior`` name (model cards beside them;
trained by :mod:`experiments.defender`). They need stable-baselines3 (the ``rl`` extra)."""


def register(name: str, factory: PolicyFactory, *, overwrite: bool = False) -> None:
    """Make ``factory`` (no arguments, returns an :class:`OpponentPolicy`) available as ``tv_behavior=name``.

    Names are plain (no ``sb3:`` prefix, no whitespace); re-registering a name raises unless
    ``overwrite``. The built-in behaviours cannot be replaced.
    """
    if not isinstance(name, str) or not name or name != name.strip() or name.startswith(SB3_PREFIX):
        raise ValueError(f"opponent policy name must be a plain non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"register({name!r}, factory): factory must be callable, got {factory!r}")
    if name in BEHAVIORS or name in SHIPPED_MODELS:
        raise ValueError(f"{name!r} is a built-in behaviour and cannot be replaced")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"opponent policy {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = factory


def unregister(name: str) -> None:
    """Remove a user's policy (built-ins stay)."""
    if name in BEHAVIORS:
        raise ValueError(f"{name!r} is a built-in behaviour and cannot be removed")
    _REGISTRY.pop(name, None)


def registered() -> tuple[str, ...]:
    """Every registered name: the built-in behaviours, the shipped trained ones, then the user's."""
    return (*BEHAVIORS, *SHIPPED_MODELS, *_REGISTRY)


def check_name(name: object, field: str = "tv_behavior") -> str:
    """``name`` if it names a policy (registered, or ``sb3:`` with an existing file), else ConfigError."""
    if isinstance(name, str):
        if name in BEHAVIORS or name in _REGISTRY:
            return name
        if name in SHIPPED_MODELS:
            if not SHIPPED_MODELS[name].is_file():
                raise ConfigError(
                    f"config field {field!r}: the shipped model of {name!r} is missing ({SHIPPED_MODELS[name]})"
                )
            return name
        if name.startswith(SB3_PREFIX):
            path = name[len(SB3_PREFIX) :]
            if not os.path.isfile(path):
                raise ConfigError(f"config field {field!r}: no SB3 model file at {path!r}")
            return name
    raise ConfigError(
        f"config field {field!r} must be one of {registered()} or 'sb3:<path.zip>', got {name!r}"
    )


def make_policy(name: str) -> OpponentPolicy:
    """A fresh policy for ``tv_behavior=name``; a user factory's result must follow the protocol."""
    if name in BEHAVIORS:
        return BehaviorPolicy(BEHAVIORS[name])
    if name.startswith(SB3_PREFIX):
        return SB3Policy(name[len(SB3_PREFIX) :])
    if name in SHIPPED_MODELS:
        return SB3Policy(SHIPPED_MODELS[name])
    check_name(name)
    policy = _REGISTRY[name]()
    if not isinstance(policy, OpponentPolicy):
        raise TypeError(f"opponent policy {name!r}: its factory returned {policy!r}, which lacks reset/act")
    return policy
