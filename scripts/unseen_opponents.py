"""The MPC agents and ``rule`` against opponents that no family, issue or tuning run names.

Seven opponents written as a user would write them (the policy protocol of
:mod:`gp_overtake_env.policies`, registered here, not shipped), raced on the ``circuit`` scenario
(a seeded circuit, start and top speed per episode; episode *i* of every opponent starts from
seed ``--seed + i``) for the registered 150 steps. The first four were written to find and tune
0.12.5's pressure while following (:mod:`agents.smpc.pressure`); the last three only after it was
fixed, to report on. Prints a Markdown table: overtaken / collisions / off-road / time limits and
the mean time to overtake per agent and opponent.

    python scripts/unseen_opponents.py                                  # all, 40 episodes each
    python scripts/unseen_opponents.py --agents gp_smpc --opponents moody --option follow_pressure=false
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

import gymnasium as gym  # noqa: E402

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402,F401  (registers Overtake-v0)
from agents.episode import run_episode  # noqa: E402
from experiments.usage import as_usage_error, positive_int  # noqa: E402
from gp_overtake_env import policies  # noqa: E402


def _pd(target: float, y: float, vy: float, kp: float, kd: float, u_max: float) -> float:
    return max(-u_max, min(u_max, kp * (target - y) - kd * vy))


def _block_uy(obs: np.ndarray, u_max: float) -> float:
    """Steer onto the EV's lateral position while it is behind (PD with the env's TV gains)."""
    target = obs[1] if obs[0] < obs[4] else obs[6]
    return _pd(target, obs[6], obs[7], 0.63, 1.15, u_max)


class SpeedChanger:
    """Blocks (``_block_uy``); every 2–5 s a new speed in ``[v0 - 10, v0]``, tracked at <= 4 m/s²."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.rng = np.random.default_rng(seed)
        self.v0, self.uy, self.dt = config.tv_init[1], config.tv_u_max[1], config.dt
        self.t = self.next = 0
        self.vref = self.v0

    def act(self, obs: np.ndarray) -> list[float]:
        if self.t >= self.next:
            self.vref = self.v0 - self.rng.uniform(0, 10)
            self.next = self.t + int(self.rng.uniform(2, 5) / self.dt)
        self.t += 1
        return [max(-4.0, min(4.0, 0.8 * (self.vref - obs[5]))), _block_uy(obs, self.uy)]


class BrakeBlocker:
    """Blocks; when the EV is 5–25 m behind in its lane, brakes at −5 m/s² for 1 s (then 4 s calm)."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.v0, self.uy, self.w = config.tv_init[1], config.tv_u_max[1], config.veh_width
        self.brake = self.cool = 0

    def act(self, obs: np.ndarray) -> list[float]:
        gap, lateral = obs[4] - obs[0], abs(obs[6] - obs[1])
        if self.brake == 0 and self.cool == 0 and 5 < gap < 25 and lateral < self.w:
            self.brake, self.cool = 5, 25
        self.cool = max(0, self.cool - 1)
        if self.brake:
            self.brake -= 1
            ux = -5.0
        else:
            ux = max(-4.0, min(3.0, 0.8 * (self.v0 - obs[5])))
        return [ux, _block_uy(obs, self.uy)]


class Surger:
    """Blocks; while the EV is beside it (``-2 < x - s < 10`` m) speeds up to ``v0 + 6`` at 3 m/s²."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.v0, self.uy = config.tv_init[1], config.tv_u_max[1]

    def act(self, obs: np.ndarray) -> list[float]:
        vref = self.v0 + 6 if -2 < obs[4] - obs[0] < 10 else self.v0
        return [max(-3.0, min(3.0, 0.8 * (vref - obs[5]))), _block_uy(obs, self.uy)]


class Swerver:
    """The docs' example: full lateral authority towards the EV's side."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.uy = config.tv_u_max[1]

    def act(self, obs: np.ndarray) -> list[float]:
        return [0.0, self.uy if obs[1] > obs[6] else -self.uy]


class DelayedMirror:
    """Steers onto the EV's lateral position of 3 steps ago (PD 0.4 / 0.9); holds its speed."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.uy = config.tv_u_max[1]
        self.history: list[float] = []

    def act(self, obs: np.ndarray) -> list[float]:
        self.history.append(obs[1])
        d = self.history[-4] if len(self.history) >= 4 else obs[6]
        return [0.0, _pd(d if obs[0] < obs[4] else obs[6], obs[6], obs[7], 0.4, 0.9, self.uy)]


class LateMirror:
    """Holds its line until the EV is within 20 m behind, then mirrors it; holds its speed."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.uy = config.tv_u_max[1]
        self.line: float | None = None

    def act(self, obs: np.ndarray) -> list[float]:
        if self.line is None:
            self.line = float(obs[6])
        gap = obs[4] - obs[0]
        target = obs[1] if 0 < gap < 20 else (self.line if gap >= 20 else obs[6])
        return [0.0, _pd(target, obs[6], obs[7], 0.63, 1.15, self.uy)]


class Moody:
    """Every 2–4 s a new mood — mirror the EV, hold a random line, or drift — and a new speed in
    ``[v0 - 6, v0]``."""

    def reset(self, seed: int | None, config: Any) -> None:
        self.rng = np.random.default_rng(seed)
        self.uy, self.v0, self.dt = config.tv_u_max[1], config.tv_init[1], config.dt
        self.t = self.until = self.mood = 0
        self.line, self.vref = 0.0, self.v0

    def act(self, obs: np.ndarray) -> list[float]:
        if self.t >= self.until:
            self.mood = int(self.rng.integers(3))
            self.line = float(self.rng.uniform(-2.5, 2.5))
            self.vref = self.v0 - float(self.rng.uniform(0, 6))
            self.until = self.t + int(self.rng.uniform(2, 4) / self.dt)
        self.t += 1
        behind = obs[0] < obs[4]
        target = obs[1] if (self.mood == 0 and behind) else (self.line if self.mood == 1 else obs[6])
        ux = max(-3.0, min(3.0, 0.8 * (self.vref - obs[5])))
        return [ux, _pd(target, obs[6], obs[7], 0.63, 1.15, self.uy)]


TUNING: dict[str, Callable[[], policies.OpponentPolicy]] = {
    "speed_changer": SpeedChanger,
    "brake_blocker": BrakeBlocker,
    "surger": Surger,
    "swerver_probe": Swerver,
}
"""Written to find and tune 0.12.5's pressure while following."""
HELD_OUT: dict[str, Callable[[], policies.OpponentPolicy]] = {
    "delayed_mirror": DelayedMirror,
    "late_mirror": LateMirror,
    "moody": Moody,
}
"""Written after it was fixed: the report set."""


def race(
    opponent: str,
    agent_name: str,
    episodes: int,
    seed: int,
    options: dict[str, Any],
    scenario: str = "circuit",
) -> dict[str, Any]:
    """Outcome counts and the mean time to overtake of ``episodes`` seeded ``scenario`` episodes."""
    env = gym.make("Overtake-v0", scenario=scenario, config={"tv_behavior": opponent})
    agent = agents.make(agent_name, env, **(options if agent_name != "rule" else {}))
    outcomes: Counter[str] = Counter()
    times = []
    for i in range(episodes):
        episode = run_episode(env, agent, seed + i)
        outcomes[episode.outcome] += 1
        if episode.outcome == "overtaken":
            times.append(len(episode.actions) * episode.dt)
    env.close()
    return {"outcomes": dict(outcomes), "time_to_overtake": float(np.mean(times)) if times else float("nan")}


def _option(text: str) -> tuple[str, Any]:
    """``--option KEY=JSON`` as ``(key, value)`` (argparse reports a malformed one)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"KEY=JSON is needed, got {text!r}")
    try:
        return key, json.loads(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: the value is not JSON, got {value!r}") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--agents", default="gp_smpc,smpc_fixed,mpc,rule")
    p.add_argument("--opponents", default=",".join([*TUNING, *HELD_OUT]))
    p.add_argument("--episodes", type=positive_int, default=40)
    p.add_argument("--seed", type=int, default=2000, help="episode i starts from seed + i (default 2000)")
    p.add_argument("--scenario", default="circuit", help="the starts to race from (default circuit)")
    p.add_argument(
        "--option", type=_option, action="append", default=[], help="KEY=JSON agent option for the MPC agents"
    )
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args(argv)
    for name, cls in {**TUNING, **HELD_OUT}.items():
        policies.register(name, cls)
    options = dict(args.option)
    agent_names = [a for a in args.agents.split(",") if a]
    results: dict[str, dict[str, Any]] = {}
    print("| opponent | set | " + " | ".join(f"`{a}`" for a in agent_names) + " |")
    print("|---|---|" + "---|" * len(agent_names))
    for opponent in [o for o in args.opponents.split(",") if o]:
        cells = []
        for name in agent_names:
            r = results.setdefault(opponent, {})[name] = race(
                opponent, name, args.episodes, args.seed, options, args.scenario
            )
            o = r["outcomes"]
            counts = " / ".join(str(o.get(k, 0)) for k in ("overtaken", "collision", "off_road", "timeout"))
            cells.append(f"{counts} ({r['time_to_overtake']:.1f} s)")
        kind = "tuning" if opponent in TUNING else "held out"
        print(f"| `{opponent}` | {kind} | " + " | ".join(cells) + " |", flush=True)
    print(
        f"\nPer cell: overtaken / collisions / off-road / time limits of {args.episodes}, mean time to overtake."
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "unseen_opponents.py"))
