"""The closed loop, written once: :func:`run_episode` drives one episode of an agent in an env.

In the spirit of stable-baselines3's ``evaluate_policy``, but for one seeded episode and with
everything the experiments need kept: the true states, the actions, the rewards, the wall time
of every ``act`` and (optionally) the agent's diagnostics and rendered frames. The benchmark,
the paper reproduction, the controller-speed script and the tests all use it.

The contract it follows (:mod:`agents.base`): ``env.reset(seed)``, then ``agent.reset(seed)``,
then ``act``/``step`` until the episode ends. The episode ends at the first *event*
(collision, off-road, overtaken: in that priority when several come up at the same step), also
when the env is configured not to terminate on it, or when the env truncates it (``timeout``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from agents.base import Agent, Diagnostics

Outcome = Literal["overtaken", "collision", "off_road", "timeout"]
EVENTS: tuple[Outcome, ...] = ("collision", "off_road", "overtaken")
"""The events that end an episode, in priority order."""
MAX_STEPS_WITHOUT_LIMIT = 10_000
"""Safety stop for an env without a step limit (the registered one has 150)."""


@dataclass(frozen=True)
class Step:
    """One control step, as a :func:`run_episode` callback sees it (after ``env.step``)."""

    index: int
    """0 for the first step."""
    obs: np.ndarray
    """The observation the agent acted on."""
    info: Mapping[str, Any]
    """The ``info`` that came with ``obs``."""
    action: np.ndarray
    """What the agent returned."""
    diagnostics: Diagnostics | None
    """``agent.diagnostics`` right after ``act``."""
    act_ms: float
    next_obs: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    next_info: Mapping[str, Any]


@dataclass
class Episode:
    """What one episode did. Arrays are over steps; states include the initial one."""

    seed: int | None
    outcome: Outcome
    dt: float
    ev_states: np.ndarray
    """``(steps + 1, 4)`` true EV states ``[s, d, phi, v]``."""
    tv_states: np.ndarray
    """``(steps + 1, 4)`` true TV states ``[x, vx, y, vy]`` (the first opponent's)."""
    actions: np.ndarray
    """``(steps, 2)`` the agent's actions."""
    applied: np.ndarray
    """``(steps, 2)`` the inputs the env applied (after clipping)."""
    rewards: np.ndarray
    act_ms: np.ndarray
    """``(steps,)`` wall time of every ``agent.act`` [ms]."""
    final_info: dict[str, Any]
    diagnostics: list[Diagnostics | None] = field(default_factory=list)
    """Per step, with ``keep_diagnostics=True``."""
    frames: list[np.ndarray] = field(default_factory=list)
    """Per step (before it) and after the last, with ``render=True``."""
    opponent_states: np.ndarray | None = None
    """``(steps + 1, K, 4)`` true states of every opponent (``info["tv_states"]``)."""

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def total_reward(self) -> float:
        return float(self.rewards.sum())

    @property
    def time_to_overtake(self) -> float | None:
        """``steps * dt`` if the episode ended overtaken, else None."""
        return self.steps * self.dt if self.outcome == "overtaken" else None


def event_of(info: Mapping[str, Any]) -> Outcome | None:
    """The event flagged in a step's ``info`` (highest priority first), or None."""
    return next((event for event in EVENTS if info.get(event)), None)


def run_episode(
    env: gym.Env,
    agent: Agent,
    seed: int | None = None,
    *,
    render: bool = False,
    keep_diagnostics: bool = False,
    callback: Callable[[Step], None] | None = None,
    max_steps: int | None = None,
) -> Episode:
    """Run one episode of ``agent`` in ``env`` from ``env.reset(seed=seed)``.

    ``render``: hand the agent's overlay to the renderer and keep ``env.render()`` frames (the
    env must have ``render_mode="rgb_array"``). ``callback(step)`` is called after every env step.
    ``max_steps``: a step limit of its own (default: the env's registered limit). Exceptions of
    the agent or env propagate.
    """
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
    ):
        raise ValueError(f"max_steps must be a positive int or None, got {max_steps!r}")
    made_for = getattr(agent, "env", None)
    if made_for is not None and made_for.unwrapped is not env.unwrapped:
        # its spec (road, opponents, limits) is read from the env it was made for: on another one
        # it drove the wrong road without a word (0.12.6)
        raise ValueError(
            f"{getattr(agent, 'name', type(agent).__name__)} was made for another env: make it for this "
            "one (agents.make(name, env)) or run it on its own"
        )
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    spec = getattr(env, "spec", None)
    limit = max_steps or getattr(spec, "max_episode_steps", None) or MAX_STEPS_WITHOUT_LIMIT
    unwrapped: Any = env.unwrapped

    ev_states = [np.asarray(info["ev_state"], dtype=float).copy()]
    tv_states = [np.asarray(info["tv_state"], dtype=float).copy()]
    opponents = [np.asarray(info.get("tv_states", [info["tv_state"]]), dtype=float).copy()]
    actions: list[np.ndarray] = []
    applied: list[np.ndarray] = []
    rewards: list[float] = []
    act_ms: list[float] = []
    diagnostics: list[Diagnostics | None] = []
    frames: list[np.ndarray] = []
    outcome: Outcome = "timeout"

    for index in range(limit):
        t0 = time.perf_counter()
        action = np.asarray(agent.act(obs, info), dtype=float)
        elapsed_ms = (time.perf_counter() - t0) * 1e3
        diag = agent.diagnostics
        if render:
            unwrapped.set_overlay(agent.overlay())
            frames.append(env.render())  # type: ignore[arg-type]
        next_obs, reward, terminated, truncated, next_info = env.step(action)

        actions.append(action.copy())
        applied.append(np.asarray(next_info.get("action_applied", action), dtype=float))
        rewards.append(float(reward))
        act_ms.append(elapsed_ms)
        ev_states.append(np.asarray(next_info["ev_state"], dtype=float).copy())
        tv_states.append(np.asarray(next_info["tv_state"], dtype=float).copy())
        opponents.append(np.asarray(next_info.get("tv_states", [next_info["tv_state"]]), dtype=float).copy())
        if keep_diagnostics:
            diagnostics.append(diag)
        if callback is not None:
            callback(
                Step(
                    index=index, obs=obs, info=info, action=action, diagnostics=diag, act_ms=elapsed_ms,
                    next_obs=next_obs, reward=float(reward), terminated=bool(terminated),
                    truncated=bool(truncated), next_info=next_info,
                )
            )  # fmt: skip
        obs, info = next_obs, next_info
        event = event_of(info)
        if event is not None:
            outcome = event
            break
        if terminated or truncated:
            break

    if render:
        unwrapped.set_overlay(None)
        frames.append(env.render())  # type: ignore[arg-type]
    return Episode(
        seed=seed, outcome=outcome, dt=float(unwrapped.config.dt),
        ev_states=np.array(ev_states), tv_states=np.array(tv_states),
        actions=np.array(actions).reshape(-1, 2), applied=np.array(applied).reshape(-1, 2),
        rewards=np.array(rewards), act_ms=np.array(act_ms), final_info=dict(info),
        diagnostics=diagnostics, frames=frames, opponent_states=np.array(opponents),
    )  # fmt: skip
