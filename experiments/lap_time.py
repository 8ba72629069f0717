"""Lap times without an opponent against the time the grip allows (issue 11).

    python -m experiments.lap_time [--agents gp_smpc,mpc,rule] [--tracks Monza,Spa,...] [--readme README.md]

(by default every shipped circuit and four procedural laps: ~6 min on one core)

For each circuit and agent: one flying lap from ``track_start = 0`` at the car's grip-limited
speed there, the TV parked far ahead in the unwrapped arc length (``x = 10^6`` m: it never comes
near, so no constraint is ever active), the ``circuit`` preset's car. The env reports
``info["lap_time"]`` when the EV's ``s`` passes the start again.

The reference is the **grip-limited centre-line lap**: ``T_grip = Σ ds / v(s)`` over the lap,
``v`` the largest speed profile with ``v ≤ sqrt(ev_a_lat_max / |κ|)``, braking at the car's full
``|ev_u_min[0]|`` and accelerating at ``ev_u_max[0]``, capped at ``ev_v_ref``
(:func:`gp_overtake_env.circuit.car_speed_profile`): the fastest a kinematic car that follows
the centre line can lap within its grip (a racing line would cut corners and be faster; no
controller here drives one). The ratio ``T / T_grip`` says how much of the grip a controller
leaves unused; an episode that leaves the road or runs out of steps has no lap time.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

from experiments.usage import as_usage_error
from gp_overtake_env.circuit import car_speed_profile
from gp_overtake_env.scenarios import CIRCUIT_OVERRIDES
from gp_overtake_env.tracks import available, load

REGION = "lap-times"
PROCEDURAL_TRACKS = tuple(f"procedural:{seed}" for seed in range(1, 5))
"""The procedural laps of the table (the benchmark races 1 and 2)."""
DEFAULT_AGENTS = ("gp_smpc", "mpc", "rule")
FAR = 1.0e6
"""[m] Where the TV is parked, ahead in the unwrapped arc length."""


def grip_lap_time(track_name: str) -> float:
    """``T_grip`` [s] of the ``circuit`` preset's car on a track (see the module doc)."""
    from gp_overtake_env.config import OvertakeConfig

    cfg = OvertakeConfig.from_dict(dict(CIRCUIT_OVERRIDES))
    assert cfg.ev_a_lat_max is not None
    track, speed = car_speed_profile(
        track_name, cfg.ev_a_lat_max, -cfg.ev_u_min[0], cfg.ev_u_max[0], cfg.ev_v_ref
    )
    return float(np.sum(track.ds / speed))


def solo_lap(agent_name: str, track_name: str) -> tuple[float, str, float]:
    """``(lap_time or nan, outcome, ms per control step)`` of one flying lap (see the module doc)."""
    import agents

    cfg = solo_lap_config(track_name)
    dt = cfg["dt"]
    assert isinstance(dt, float)
    steps = int(math.ceil(2.0 * grip_lap_time(track_name) / dt))
    env = gym.make("Overtake-v0", scenario="circuit", config=cfg, max_episode_steps=steps)
    agent = agents.make(agent_name, env)
    obs, info = env.reset(seed=0)
    agent.reset(seed=0)
    elapsed = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        action = agent.act(obs, info)
        elapsed += time.perf_counter() - t0
        obs, _, terminated, truncated, info = env.step(action)
        if "lap_time" in info:
            return float(info["lap_time"]), "lap", elapsed / max(info["step"], 1) * 1e3
        if terminated or truncated:
            outcome = "off_road" if info["off_road"] else "collision" if info["collision"] else "timeout"
            return math.nan, outcome, elapsed / max(info["step"], 1) * 1e3
    return math.nan, "timeout", elapsed / steps * 1e3


def solo_lap_config(track_name: str) -> dict[str, object]:
    """The env config of a solo lap: start at 0 at the car's profile speed, the TV parked far ahead."""
    from agents.road import agent_road
    from agents.spec import ControllerSpec
    from gp_overtake_env.config import OvertakeConfig

    base = OvertakeConfig.from_dict({**CIRCUIT_OVERRIDES, "track": track_name})
    v0 = agent_road(ControllerSpec.from_config(base)).speed_limit(0.0)
    return {
        "track": track_name,
        "track_start": 0.0,
        "ev_init": (0.0, 0.0, 0.0, v0),
        "tv_init": (FAR, 0.0, 0.0, 0.0),
        "tv_behavior": "passive",
        "tv_vx_ref": 0.0,
        "dt": base.dt,
    }


def default_tracks() -> list[str]:
    """Every shipped circuit (:func:`gp_overtake_env.tracks.available`, the straight road aside) and
    :data:`PROCEDURAL_TRACKS`."""
    return [name for name in available() if name != "straight"] + list(PROCEDURAL_TRACKS)


def lap_table(agent_names: Sequence[str], track_names: Sequence[str]) -> str:
    """Markdown: per track ``T_grip`` and each agent's lap time and ratio."""
    head = (
        "| circuit | length [m] | T_grip [s] | "
        + " | ".join(f"`{a}` lap [s] (× T_grip)" for a in agent_names)
        + " |"
    )
    lines = [head, "|---|---|---|" + "---|" * len(agent_names)]
    for name in track_names:
        t_grip = grip_lap_time(name)
        cells = []
        for agent in agent_names:
            lap, outcome, _ = solo_lap(agent, name)
            cells.append(f"{lap:.1f} ({lap / t_grip:.3f})" if outcome == "lap" else outcome)
        lines.append(f"| {name} | {load(name).length:.0f} | {t_grip:.1f} | " + " | ".join(cells) + " |")
    legend = (
        "\nOne flying lap each, no opponent (the TV parked out of reach), the `circuit` preset's car "
        "(15 m/s² grip, ±0.6 rad steering); T_grip: the grip-limited centre-line lap (full braking "
        "15 m/s², acceleration 10 m/s², top speed 60 m/s), `python -m experiments.lap_time`.\n"
    )
    return "\n".join(lines) + "\n" + legend


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lap_time", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--agents", default=",".join(DEFAULT_AGENTS), help="comma-separated agents")
    parser.add_argument(
        "--tracks",
        default=None,
        help="comma-separated tracks (default: every shipped circuit and procedural:1-4)",
    )
    parser.add_argument("--readme", type=Path, default=None, help="also write the table into README's region")
    args = parser.parse_args(argv)
    from experiments.readme import region_problem, write_region

    problem = None if args.readme is None else region_problem(args.readme, REGION)
    if problem:
        parser.error(problem)
    from experiments.benchmark.cli import csv_list
    from experiments.headless import headless_defaults

    headless_defaults()
    tracks = csv_list(args.tracks) if args.tracks else default_tracks()
    table = lap_table(csv_list(args.agents), tracks)
    print(table)
    if args.readme is not None:
        write_region(args.readme, REGION, table)
        print(f"wrote the {REGION!r} region of {args.readme}")
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.lap_time"))
