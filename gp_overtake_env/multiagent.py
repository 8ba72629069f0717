"""``overtake_v0``: ``Overtake-v0`` as a PettingZoo ``ParallelEnv``, the EV and its opponents all agents.

``parallel_env(scenario="train")`` races the same episodes as ``gym.make("Overtake-v0",
scenario="train")``, but every opponent (TV) is driven by an agent instead of its own policy, so
the EV and the opponents can be trained together. One :class:`~gp_overtake_env.env.OvertakeEnv`
(``env.core``) does the physics; its :meth:`~gp_overtake_env.env.OvertakeEnv.joint_step` takes the
opponents' inputs. Needs the ``multiagent`` extra (``pip install 'gp-overtake[multiagent]'``).

## Agents

``possible_agents = ["ev", "tv_0", ..., "tv_{K-1}"]``, ``K`` the scenario's opponents (1 for
``paper``, 3 for ``train``; ``config={"opponents": [...]}`` sets it). Every agent acts every step.

## Spaces (float64, physical units)

| agent  | observation                                                        | action                                  |
|--------|--------------------------------------------------------------------|-----------------------------------------|
| ``ev``   | the core's: ``[s, d, phi, v, tv_0(4), ..., tv_{K-1}(4)]`` (+ preview), TV parts noisy with ``sensor_noise_std`` | ``[a, delta]`` in ``[ev_u_min, ev_u_max]`` |
| ``tv_i`` | ``Box(-inf, inf, (4 + 4K,))``: true ``[ev(4), own(4), others(4 (K-1))]`` (:func:`~gp_overtake_env.traffic.opponent_observation`) | ``[ux, uy]`` [m/s²] in its ``[tv_u_min, tv_u_max]`` |

The spaces are the same objects at every call of ``observation_space(agent)`` and
``action_space(agent)``. A TV's action passes the rules of :mod:`gp_overtake_env.traffic` (clipped
to its bounds, kept on the road, no reversing, the order of the train kept), so what it asks for
and what it gets may differ: ``infos["tv_i"]["tv_action"]`` is the applied input. An EV action is
clipped as in the core. A missing or extra agent's action, or a non-finite or misshaped one,
raises ``ValueError`` naming the agent, before anything moves.

## Rewards

``ev``: the core's reward (``infos["ev"]["rewards"]`` holds its terms). ``tv_i``: a *defender*
reward, the sum of the terms in ``infos["tv_i"]["rewards"]``, weighted by :class:`DefenderReward`:

* ``hold``: ``+hold`` every step on which the EV is behind this TV (``s - x < veh_length``, the
  core's "not passed"), including after a re-pass;
* ``passed``: ``-passed``, once, on the step the EV first passes this TV (``s - x >= veh_length``);
* ``collision``: ``-collision``, once, on the first step with a collision this TV is in
  (``i in collided_with``).

The defaults keep ``collision > passed + hold * max_episode_steps`` (20 > 10 + 0.05 * 150): a
defender never gains by ending the episode in a crash rather than being passed; keep it so when
changing the weights or the step limit. Opponents never collide with each other
or leave the road (the traffic rules), so those need no terms.

## Episode end

When the core terminates (collision, off road, every TV passed: see the core's ``terminate_on_*``)
every agent terminates; at ``max_episode_steps`` every agent is truncated (as gymnasium's
``TimeLimit`` does, also on a terminating step). Then ``agents`` is empty; ``step`` raises
``ResetNeeded`` until ``reset``.

## Infos

``infos["ev"]`` is the core's ``info``; ``infos["tv_i"]``: ``tv_state`` (its true ``[x, vx, y, vy]``),
``tv_action`` (the applied input, zeros at reset), ``passed`` (the EV is ahead of it now),
``collision`` (it is in this step's collision), ``rewards`` (the terms above), ``step``.
``state()`` is the true global state ``[ev(4), tv_0(4), ...]`` (``state_space``), for centralised critics.

## Arguments

``parallel_env(scenario="paper", config=None, render_mode=None, max_episode_steps=150,
defender_reward=None)``: ``scenario``, ``config`` and ``render_mode`` as for ``gym.make("Overtake-v0",
...)`` (the opponents' ``tv_behavior`` policies are made and reset, but not consulted: they are
``env.core.traffic.policies``, e.g. to imitate); ``max_episode_steps`` a positive int or ``None``
(no limit); ``defender_reward`` a :class:`DefenderReward` or a mapping of its fields.
``reset(seed=None, options=None)``: ``seed`` as in the core (the same seed and actions give the same
episode, bit for bit); ``options`` is accepted for PettingZoo's API, and any key is ignored with a
warning (the config is set at construction). ``render()`` and ``close()`` are the core's.

## Example: a training loop with random actions

::

    from gp_overtake_env.multiagent import parallel_env

    env = parallel_env(scenario="train")
    observations, infos = env.reset(seed=0)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        for agent, reward in rewards.items():
            returns[agent] += reward  # a learner would store the transition here
    env.close()

With the opponents' own policies as the TV agents (``env.core.traffic.policies[i].act(
observations[f"tv_{i}"])``) the episode is the single-agent ``Overtake-v0`` episode, bit for bit.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields
from numbers import Integral
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.env import OvertakeEnv
from gp_overtake_env.errors import ConfigError
from gp_overtake_env.step_io import validate_action
from gp_overtake_env.traffic import checked_input, opponent_observation

try:
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover - the extra is installed in development
    raise ImportError(
        f"gp_overtake_env.multiagent needs PettingZoo: pip install 'gp-overtake[multiagent]'  [{exc}]"
    ) from exc

__all__ = ["EV", "DefenderReward", "OvertakeParallelEnv", "parallel_env", "tv_agent"]

EV = "ev"
"""The ego vehicle's agent name."""
DEFENDER_TERMS = ("hold", "passed", "collision")
"""Names of the defender reward terms in ``infos["tv_i"]["rewards"]``: the fields of :class:`DefenderReward`."""


def tv_agent(index: int) -> str:
    """The agent name of opponent ``index``: ``"tv_0"``, ``"tv_1"``, ..."""
    return f"tv_{index}"


@dataclass(frozen=True)
class DefenderReward:
    """Weights of an opponent's defender reward (all ``>= 0``; the module doc gives the terms)."""

    hold: float = 0.05
    """Paid every step on which the EV is behind the TV (``s - x < veh_length``): 7.5 over 150 steps."""
    passed: float = 10.0
    """Charged once, on the step the EV first passes the TV (``s - x >= veh_length``)."""
    collision: float = 20.0
    """Charged once, on the first step with a collision the TV is in; above ``passed`` plus every
    ``hold`` of an episode, so a crash never pays better than being passed."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"DefenderReward.{f.name} must be a finite number, got {value!r}")
            if value < 0.0:
                raise ConfigError(f"DefenderReward.{f.name} must be >= 0 (it is a weight), got {value!r}")
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def coerce(cls, value: DefenderReward | Mapping[str, float] | None) -> DefenderReward:
        """``value`` as weights: itself, the defaults for ``None``, or a mapping of fields (unknown keys rejected)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - set(DEFENDER_TERMS), key=str)
            if unknown:
                raise ConfigError(
                    f"unknown DefenderReward field(s) {unknown}; valid: {', '.join(DEFENDER_TERMS)}"
                )
            return cls(**value)
        raise ConfigError(
            f"defender_reward must be a DefenderReward or a mapping, got {type(value).__name__}"
        )


class OvertakeParallelEnv(ParallelEnv):
    """``Overtake-v0`` with the EV and every opponent as agents (the module doc is the spec)."""

    metadata = {
        "name": "overtake_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 5,
    }

    def __init__(
        self,
        scenario: str = "paper",
        config: Mapping[str, Any] | OvertakeConfig | None = None,
        render_mode: str | None = None,
        max_episode_steps: int | None = 150,
        defender_reward: DefenderReward | Mapping[str, float] | None = None,
    ) -> None:
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, Integral)
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be a positive int or None, got {max_episode_steps!r}")
        self.weights = DefenderReward.coerce(defender_reward)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.core = OvertakeEnv(scenario=scenario, config=config, render_mode=render_mode)
        """The single-agent env doing the physics (its ``traffic``, ``config``, ``np_random``)."""
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.core.metadata["render_fps"]}
        base = self.core.base_config
        count = self.opponent_count = self.core.opponent_count
        tv_names = [tv_agent(i) for i in range(count)]
        self.possible_agents: list[str] = [EV, *tv_names]
        self.agents: list[str] = []
        bounds = base.opponent_configs if base.opponents is not None else (base,) * count
        self._tv_bounds = tuple((c.tv_u_min, c.tv_u_max) for c in bounds)
        tv_obs = (4 + 4 * count,)
        self.observation_spaces: dict[str, spaces.Space[Any]] = {EV: self.core.observation_space}
        self.action_spaces: dict[str, spaces.Space[Any]] = {EV: self.core.action_space}
        for name, (lo, hi) in zip(tv_names, self._tv_bounds, strict=True):
            self.observation_spaces[name] = spaces.Box(-np.inf, np.inf, tv_obs, dtype=np.float64)
            self.action_spaces[name] = spaces.Box(np.array(lo), np.array(hi), dtype=np.float64)
        self.state_space = spaces.Box(-np.inf, np.inf, tv_obs, dtype=np.float64)
        """The space of :meth:`state`: the true ``[ev(4), tv_0(4), ...]``."""
        self._passed = [False] * count  # the EV has passed TV i this episode (its penalty paid)
        self._hit = [False] * count  # TV i has been in a collision this episode (its penalty paid)
        self._info: dict[str, Any] | None = None

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if options is not None and not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be None or a mapping, got {options!r}")
        if options:
            warnings.warn(
                f"overtake_v0 ignores reset options {sorted(map(str, options))}: the config is set at construction",
                stacklevel=2,
            )
        obs, info = self.core.reset(seed=seed)
        for i, (want, opponent) in enumerate(zip(self._tv_bounds, self.core.traffic.configs, strict=True)):
            if want != (opponent.tv_u_min, opponent.tv_u_max):
                raise ConfigError(
                    f"opponent {i} drew input bounds {opponent.tv_u_min}..{opponent.tv_u_max}, but "
                    f"{tv_agent(i)}'s action space was made for {want[0]}..{want[1]}"
                )
        self.agents = list(self.possible_agents)
        self._passed = [False] * self.opponent_count
        self._hit = [False] * self.opponent_count
        zeros = dict.fromkeys(DEFENDER_TERMS, 0.0)
        passed = self._passed_now(info)
        return self._observations(obs, info), self._infos(info, passed, [dict(zeros) for _ in passed])

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise ResetNeeded("the episode is over (no agents left): call reset() before step()")
        ev_action, tv_actions = self._checked_actions(actions)
        obs, ev_reward, terminated, _, info = self.core.joint_step(ev_action, tv_actions)
        truncated = self.max_episode_steps is not None and info["step"] >= self.max_episode_steps
        passed = self._passed_now(info)
        terms = self._defender_terms(passed, info["collided_with"])
        names = self.possible_agents
        rewards = {EV: float(ev_reward)}
        rewards.update({tv_agent(i): sum(t.values()) for i, t in enumerate(terms)})
        terminations = dict.fromkeys(names, bool(terminated))
        truncations = dict.fromkeys(names, bool(truncated))
        observations, infos = self._observations(obs, info), self._infos(info, passed, terms)
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The true global state ``[ev(4), tv_0(4), ..., tv_{K-1}(4)]`` (no sensor noise)."""
        if self._info is None:
            raise ResetNeeded("Cannot call state() before calling reset()")
        return np.concatenate([self._info["ev_state"], self._info["tv_states"].reshape(-1)])

    def render(self) -> np.ndarray | None:
        return self.core.render()

    def close(self) -> None:
        self.core.close()

    # --- helpers ---------------------------------------------------------------------------
    def _checked_actions(self, actions: Mapping[str, Any]) -> tuple[np.ndarray, list[tuple[float, float]]]:
        """The EV's action and the TVs' ``[ux, uy]``; ``ValueError`` naming the agent of a bad one."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"step() takes a dict of actions keyed by agent, got {type(actions).__name__}")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ValueError(
                f"no action for agent(s) {missing}: step() takes one per live agent {self.agents}"
            )
        extra = sorted(map(str, set(actions) - set(self.agents)))
        if extra:
            raise ValueError(
                f"actions for unknown or finished agent(s) {extra}; live agents are {self.agents}"
            )
        try:
            ev_action = validate_action(actions[EV])
        except ValueError as exc:
            raise ValueError(f"the action of agent {EV!r}: {exc}") from None
        tv_actions = [
            checked_input(actions[name], f"the action of agent {name!r}") for name in self.possible_agents[1:]
        ]
        return ev_action, tv_actions

    def _passed_now(self, info: Mapping[str, Any]) -> list[bool]:
        """Is the EV ahead of each TV now (the core's ``info["passed"]``: ``s - x >= veh_length``)."""
        return list(info["passed"])

    def _defender_terms(self, passed: list[bool], collided_with: tuple[int, ...]) -> list[dict[str, float]]:
        """Each TV's defender reward terms for this step (updates the once-per-episode flags)."""
        w, terms = self.weights, []
        for i, ahead in enumerate(passed):
            first_pass = ahead and not self._passed[i]
            first_hit = i in collided_with and not self._hit[i]
            self._passed[i] = self._passed[i] or ahead
            self._hit[i] = self._hit[i] or first_hit
            terms.append(
                {
                    "hold": 0.0 if ahead else w.hold,
                    "passed": -w.passed if first_pass else 0.0,
                    "collision": -w.collision if first_hit else 0.0,
                }
            )
        return terms

    def _observations(self, obs: np.ndarray, info: Mapping[str, Any]) -> dict[str, np.ndarray]:
        ev_state, tv_states = info["ev_state"], info["tv_states"]
        out = {EV: obs}
        out.update({tv_agent(i): opponent_observation(ev_state, tv_states, i) for i in range(len(tv_states))})
        return out

    def _infos(
        self, info: dict[str, Any], passed: list[bool], terms: list[dict[str, float]]
    ) -> dict[str, dict[str, Any]]:
        self._info = info
        collided = info["collided_with"]
        out: dict[str, dict[str, Any]] = {EV: info}
        for i, (ahead, rewards) in enumerate(zip(passed, terms, strict=True)):
            out[tv_agent(i)] = {
                "tv_state": info["tv_states"][i].copy(),
                "tv_action": info["tv_actions"][i].copy(),
                "passed": ahead,
                "collision": i in collided,
                "rewards": rewards,
                "step": info["step"],
            }
        return out


def parallel_env(
    scenario: str = "paper",
    config: Mapping[str, Any] | OvertakeConfig | None = None,
    render_mode: str | None = None,
    max_episode_steps: int | None = 150,
    defender_reward: DefenderReward | Mapping[str, float] | None = None,
) -> OvertakeParallelEnv:
    """The PettingZoo ``ParallelEnv`` of ``Overtake-v0`` (the module doc is the spec)."""
    return OvertakeParallelEnv(
        scenario=scenario,
        config=config,
        render_mode=render_mode,
        max_episode_steps=max_episode_steps,
        defender_reward=defender_reward,
    )
