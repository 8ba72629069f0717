"""RL-facing views of ``Overtake-v0``.

:class:`RelativeObservation` replaces the physical observation by a float32,
translation-invariant, roughly unit-scaled one (each feature clipped to ``[-10, 10]``):

| idx | feature                    | formula                   |
|-----|----------------------------|---------------------------|
| 0   | gap to the TV              | ``(x - s) / 50``          |
| 1   | speed relative to the TV   | ``(vx - v) / 10``         |
| 2   | EV speed error             | ``(v - v_ref) / 10``      |
| 3   | EV lateral position        | ``d / d_max``             |
| 4   | TV lateral position        | ``y / d_max``             |
| 5   | lateral offset TV - EV     | ``(y - d) / d_max``       |
| 6   | EV heading                 | ``phi / 0.2``             |
| 7   | TV lateral speed           | ``vy / 2``                |

For the action use Gymnasium's own wrapper: ``RescaleAction(env, -1.0, 1.0)``.
:func:`make_rl_env` applies both.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gp_overtake_env.env import OvertakeEnv

FEATURE_NAMES = ("gap", "rel_speed", "speed_error", "d", "y", "lateral_offset", "phi", "vy")
FEATURE_LIMIT = 10.0


class ObservationScales(Protocol):
    """What :func:`relative_observation` reads of a config (an ``OvertakeConfig`` has both)."""

    @property
    def d_max(self) -> float: ...

    @property
    def ev_v_ref(self) -> float: ...


def relative_observation(obs: np.ndarray, config: ObservationScales) -> np.ndarray:
    """The :class:`RelativeObservation` features of one physical observation (pure function)."""
    s, d, phi, v, x, vx, y, vy = (float(z) for z in obs)
    d_max = config.d_max
    features = np.array(
        (
            (x - s) / 50.0,
            (vx - v) / 10.0,
            (v - config.ev_v_ref) / 10.0,
            d / d_max,
            y / d_max,
            (y - d) / d_max,
            phi / 0.2,
            vy / 2.0,
        ),
        dtype=np.float32,
    )
    return np.clip(features, -FEATURE_LIMIT, FEATURE_LIMIT)


class RelativeObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Float32, translation-invariant, normalised observation (see the module table)."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # lets env.spec re-create the wrapper stack
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.unwrapped, OvertakeEnv):
            raise TypeError(f"RelativeObservation wraps Overtake-v0, got {type(env.unwrapped).__name__}")
        self._overtake = env.unwrapped  # its config changes at each reset: read it per observation
        self.observation_space = spaces.Box(
            low=-FEATURE_LIMIT, high=FEATURE_LIMIT, shape=(len(FEATURE_NAMES),), dtype=np.float32
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return relative_observation(observation, self._overtake.config)


def make_rl_env(scenario: str = "random", config: dict[str, Any] | None = None, **kwargs: Any) -> gym.Env:
    """``Overtake-v0`` with :class:`RelativeObservation` and ``RescaleAction`` to ``[-1, 1]``."""
    env = gym.make("Overtake-v0", scenario=scenario, config=config, **kwargs)
    env = RelativeObservation(env)
    # Gymnasium documents (and accepts) Python floats here; its annotation lists only numpy types.
    return gym.wrappers.RescaleAction(env, min_action=-1.0, max_action=1.0)  # type: ignore[arg-type]
