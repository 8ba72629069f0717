"""One interface for every controller of ``Overtake-v0``, and the registry behind ``agents.make``.

    env = gym.make("Overtake-v0", scenario="paper")
    agent = agents.make("gp_smpc", env, beta=0.95)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)                 # after env.reset: the agent reads the episode's config
    while True:
        action = agent.act(obs, info)   # physical [a, delta]
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    agent.diagnostics                   # the last step's internals (agent-specific dataclass)

``agent.predict(obs, state, episode_start, deterministic)`` follows stable-baselines3's
``BasePolicy.predict`` so ``stable_baselines3.common.evaluation.evaluate_policy`` can drive any
agent (one env at a time for stateful agents). Options are a frozen dataclass per agent, possibly
composed of option groups (small frozen dataclasses); they are passed flat
(``agents.make("gp_smpc", env, beta=0.9, n_samples=20)``) and each name goes to the group that
owns it. An unknown or invalid option raises :class:`AgentOptionError` (a ``ValueError``) naming
the valid ones; an unknown agent :class:`UnknownAgentError`.

An agent is built for an env but reads only a :class:`~agents.spec.ControllerSpec` of it (its
own vehicle, limits, road, ``dt``, sensor model), never the opponent's configuration.
"""

from __future__ import annotations

import dataclasses
import importlib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np

from agents.spec import ControllerSpec
from gp_overtake_env.errors import OvertakeError
from gp_overtake_env.overlay import Overlay

# name -> "module:Class"; imported on first use so that e.g. SB3 is only needed for "ppo".
AGENTS: dict[str, str] = {}


class AgentError(OvertakeError, ValueError):
    """A bad agent name or option; the message names it and lists the valid ones."""


class UnknownAgentError(AgentError):
    """``agents.make(name)`` with a name nobody registered."""


class AgentOptionError(AgentError):
    """An unknown or invalid agent option."""


def register(name: str, target: str) -> None:
    """Register an agent class under ``name`` (``target`` = ``"package.module:Class"``)."""
    AGENTS[name] = target


def agent_class(name: str) -> type[Agent]:
    try:
        target = AGENTS[name]
    except KeyError:
        raise UnknownAgentError(
            f"unknown agent {name!r}; registered agents are: {', '.join(AGENTS)}"
        ) from None
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)


def make(name: str, env: gym.Env, **options: Any) -> Agent:
    """Build the agent ``name`` for ``env`` with validated ``options``."""
    return agent_class(name)(env, **options)


def option_names(options_cls: type) -> list[str]:
    """The flat option names of an options dataclass: its own fields, and those of the option
    groups it composes (a field whose default is itself an options dataclass)."""
    names = []
    for f in dataclasses.fields(options_cls):
        group = _group_default(f)
        names.extend(option_names(type(group)) if group is not None else [f.name])
    return names


def _group_default(f: dataclasses.Field[Any]) -> Any:
    """The default of an option-group field (a dataclass instance), else None."""
    if f.default_factory is dataclasses.MISSING:
        return None
    value = f.default_factory()
    return value if dataclasses.is_dataclass(value) and not isinstance(value, type) else None


def build_options(options_cls: type[OptionsT], options: Mapping[str, Any]) -> OptionsT:
    """``options_cls`` from flat ``options``: each name goes to the field or option group that owns it.

    Unknown names raise :class:`AgentOptionError` listing the valid ones; an invalid value raises
    it with the dataclass's own message.
    """
    valid = option_names(options_cls)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise AgentOptionError(
            f"unknown option(s) {unknown} for {options_cls.__name__}; valid options are: {', '.join(valid)}"
        )
    # numpy scalars as Python ones: an np.int64 from np.arange is an int here (it was refused as one),
    # and the options stay JSON-serialisable (the benchmark records them)
    options = {k: v.item() if isinstance(v, np.generic) else v for k, v in options.items()}
    try:
        return _build(options_cls, options)
    except (TypeError, ValueError) as exc:
        raise AgentOptionError(f"{options_cls.__name__}: {exc}") from exc


def _build(options_cls: type[OptionsT], options: Mapping[str, Any]) -> OptionsT:
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(options_cls):  # type: ignore[arg-type]
        group = _group_default(f)
        if group is not None:
            owned = {k: v for k, v in options.items() if k in option_names(type(group))}
            kwargs[f.name] = dataclasses.replace(group, **owned) if owned else group
        elif f.name in options:
            kwargs[f.name] = options[f.name]
    return options_cls(**kwargs)


def flat_options(options: Any) -> dict[str, Any]:
    """The inverse of :func:`build_options`: every option by its flat name."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        if _group_default(f) is not None:
            out.update(flat_options(value))
        else:
            out[f.name] = value
    return out


OptionsT = TypeVar("OptionsT")


@dataclasses.dataclass(frozen=True)
class NoOptions:
    """For agents without options."""


@dataclasses.dataclass
class Diagnostics:
    """What one control step did (``agent.diagnostics``); agents extend it with their internals."""

    step: int
    """Control steps taken this episode (1 after the first ``act``)."""
    action: np.ndarray
    """The action returned."""
    counters: dict[str, int] = dataclasses.field(default_factory=dict)
    """Episode totals of countable events (e.g. ``qp_failures``, ``fallback_*``)."""
    timings_ms: dict[str, float] = dataclasses.field(default_factory=dict)
    """Wall time of the step's phases [ms] (e.g. ``gp_update``, ``qp``, ``total``)."""


def check_physical_spaces(env: gym.Env) -> None:
    """Agents act on the physical observation and return the physical action: refuse an env
    whose wrappers changed the spaces (e.g. the RL view), which would otherwise drive blind."""
    base = env.unwrapped
    for kind in ("observation_space", "action_space"):
        outer, inner = getattr(env, kind), getattr(base, kind)
        if outer != inner:
            raise AgentError(
                f"agents drive the physical Overtake-v0: the env's {kind} {outer} differs from the "
                f"unwrapped env's {inner}; pass the env without space-changing wrappers"
            )


class Agent(ABC):
    """Base class of all controllers. Subclasses set ``name``, ``Options`` and implement ``act``."""

    name: ClassVar[str] = "agent"
    Options: ClassVar[type] = NoOptions
    max_opponents: ClassVar[int] = 1
    """How many opponents the controller can race (``config["opponents"]``); more raise at ``reset``."""

    def __init__(self, env: gym.Env, **options: Any) -> None:
        check_physical_spaces(env)
        self.env = env
        self.options: Any = build_options(self.Options, options)
        self.diagnostics: Diagnostics | None = None
        self._seed: int | None = None
        self._was_reset = False
        self.spec = self.read_spec()
        """What the controller may know of the current episode (re-read at every reset)."""

    def read_spec(self) -> ControllerSpec:
        """The :class:`ControllerSpec` of the env's current episode (its opponents: the env's count,
        fixed at ``gym.make`` even where a preset draws them at ``reset``)."""
        base = self.env.unwrapped
        spec = ControllerSpec.from_config(base.config)  # type: ignore[attr-defined]
        count = getattr(base, "opponent_count", spec.opponent_count)
        return spec if count == spec.opponent_count else dataclasses.replace(spec, opponent_count=count)

    def reset(self, seed: int | None = None) -> None:
        """Start of an episode; call it after ``env.reset``."""
        self._seed = seed
        self.diagnostics = None
        self.spec = self.read_spec()
        if self.spec.opponent_count > self.max_opponents:
            raise AgentError(
                f"{self.name} races at most {self.max_opponents} opponent(s); this episode has "
                f"{self.spec.opponent_count} (config 'opponents')"
            )
        self._was_reset = True

    def checked_observation(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` as a float array, after the checks every agent makes at the start of ``act``.

        Raises ``RuntimeError`` before the first ``reset`` and ``ValueError`` for an observation
        that is not a finite ``(4 + 4 K + P,)`` vector (``(8,)`` for one opponent; ``P`` the env's
        ``obs_curvature_preview``; the same errors for every agent). Returns the ``4 + 4 K`` car states.
        """
        if not self._was_reset:
            raise RuntimeError(
                f"{type(self).__name__}: call agent.reset() after env.reset() before agent.act()"
            )
        arr = np.asarray(obs, dtype=float)
        cars = 4 + 4 * self.spec.opponent_count
        size = cars + self.spec.obs_curvature_preview
        if arr.shape != (size,):
            raise ValueError(f"observation must be the physical ({size},) vector, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"observation must be finite, got {arr.tolist()}")
        return arr[:cars]

    @abstractmethod
    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        """The physical action ``[a, delta]`` for the measured observation ``obs``."""

    def overlay(self) -> Overlay | None:
        """Drawings of the last step for the env renderer (``env.unwrapped.set_overlay``), or None."""
        return None

    # --- stable-baselines3 compatibility ------------------------------------------------
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style ``predict``: batched observations ``(n_env, 8)`` in, actions ``(n_env, 2)`` out."""
        obs = np.asarray(observation, dtype=float)
        batched = obs.ndim == 2
        obs = obs.reshape(-1, obs.shape[-1])
        if len(obs) != 1:
            raise ValueError(
                f"{type(self).__name__}.predict drives one env at a time, got {len(obs)} observations"
            )
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset(self._seed)  # the VecEnv has already reset the env for this episode
        action = self.act(obs[0], {})
        return (action[None, :] if batched else action), state
