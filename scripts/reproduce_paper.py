#!/usr/bin/env python
"""Reproduce the paper's overtake (``results.tex``): GP-SMPC on the ``paper`` scenario.

Writes to ``--out``:

* ``shots.png`` — the paper's Fig. "shots": frames with fading past boxes, the predicted EV
  path (dashed blue), TV samples and mean (red), the gray 2-sigma band of the TV's lateral
  motion and the active collision constraint;
* ``states.png`` — the paper's Fig. "states": EV states and inputs over time, the shot steps
  shaded gray;
* ``episode.mp4`` — the rendered episode with the overlays (needs the ``video`` extra);
* ``summary.json`` / ``summary.md`` — first attempt side, switch step, pass step and side,
  minimum clearance, collisions, fallbacks and the controller timing table.

    python scripts/reproduce_paper.py --out outputs/paper
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from gp_overtake_env.geometry import rectangle_clearance  # noqa: E402

PHASES = ("gp_update", "sampling", "constraints", "qp", "total")


@dataclass
class EpisodeLog:
    """Everything recorded along one closed-loop episode (one entry per control step)."""

    ev: list[np.ndarray] = field(default_factory=list)
    tv: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    diagnostics: list[Any] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    outcome: str = "timeout"


def run_episode(agent_name: str, options: dict[str, Any], seed: int, render: bool) -> tuple[EpisodeLog, Any]:
    env = gym.make("Overtake-v0", scenario="paper", render_mode="rgb_array" if render else None)
    agent = agents.make(agent_name, env, **options)
    log = EpisodeLog()
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    log.ev.append(info["ev_state"])
    log.tv.append(info["tv_state"])
    while True:
        action = agent.act(obs, info)
        log.actions.append(action)
        log.diagnostics.append(agent.diagnostics)
        if render:
            env.unwrapped.set_overlay(agent.overlay())
            log.frames.append(env.render())
        obs, _, terminated, truncated, info = env.step(action)
        log.ev.append(info["ev_state"])
        log.tv.append(info["tv_state"])
        if terminated or truncated:
            for flag in ("collision", "off_road", "overtaken"):
                if info[flag]:
                    log.outcome = flag
                    break
            break
    config = env.unwrapped.config
    env.close()
    return log, config


def summarize(log: EpisodeLog, config: Any) -> dict[str, Any]:
    """The quantities the paper's text reports, measured on the episode."""
    ev, tv = np.array(log.ev), np.array(log.tv)
    sides = [d.side if d.case != "A" else None for d in log.diagnostics]
    first_side = next((s for s in sides if s is not None), None)
    switch_step = next((k for k, s in enumerate(sides) if s is not None and s != first_side), None)
    # Step of the pass: the EV's centre reaches the TV's; its side is the sign of d - y there.
    alongside = next((k for k in range(len(ev)) if ev[k, 0] >= tv[k, 0]), None)
    pass_side = None if alongside is None else ("left" if ev[alongside, 1] > tv[alongside, 2] else "right")
    poses_tv = [(x, y, np.arctan2(vy, vx)) for x, vx, y, vy in tv]
    clearance = [
        rectangle_clearance((e[0], e[1], e[2]), p, config.veh_length, config.veh_width)
        for e, p in zip(ev, poses_tv, strict=True)
    ]
    last = log.diagnostics[-1]
    timings = {phase: np.array([d.timings_ms.get(phase, 0.0) for d in log.diagnostics]) for phase in PHASES}
    return {
        "outcome": log.outcome,
        "steps": len(log.actions),
        "first_attempt_side": first_side,
        "switch_step": switch_step,
        "pass_step": alongside,
        "pass_side": pass_side,
        "overtaken_step": len(log.actions) if log.outcome == "overtaken" else None,
        "min_clearance_m": float(np.min(clearance)),
        "collision": log.outcome == "collision",
        "off_road": log.outcome == "off_road",
        "speed_min": float(ev[:, 3].min()),
        "speed_max": float(ev[:, 3].max()),
        "qp_failures": last.counters["qp_failures"],
        "fallback_shifted": last.counters["fallback_shifted"],
        "fallback_safe": last.counters["fallback_safe"],
        "max_slack_m": float(
            np.nanmax([np.nanmax(d.slack) if np.any(np.isfinite(d.slack)) else 0.0 for d in log.diagnostics])
        ),
        "cases": "".join(d.case for d in log.diagnostics),
        "timing_ms": {
            phase: {
                "median": float(np.median(v)),
                "p95": float(np.percentile(v, 95)),
                "p99": float(np.percentile(v, 99)),
                "max": float(np.max(v)),
            }
            for phase, v in timings.items()
        },
    }


def summary_markdown(summary: dict[str, Any]) -> str:
    rows = [
        ("outcome", summary["outcome"]),
        ("first attempt side", summary["first_attempt_side"]),
        ("strategy switch at step", summary["switch_step"]),
        ("EV alongside the TV (s >= x) at step", summary["pass_step"]),
        ("passed on the", summary["pass_side"]),
        ("overtake complete (s - x >= l_veh) at step", summary["overtaken_step"]),
        ("minimum body clearance [m]", f"{summary['min_clearance_m']:.3f}"),
        ("EV speed range [m/s]", f"{summary['speed_min']:.2f} - {summary['speed_max']:.2f}"),
        ("QP failures / shifted-plan / safe fallbacks",
         f"{summary['qp_failures']} / {summary['fallback_shifted']} / {summary['fallback_safe']}"),
        ("largest collision-row slack [m]", f"{summary['max_slack_m']:.4f}"),
        ("constraint case per step", summary["cases"]),
    ]  # fmt: skip
    lines = ["| quantity | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    lines += ["", "| phase | median ms | p95 ms | p99 ms | max ms |", "|---|---|---|---|---|"]
    for phase, t in summary["timing_ms"].items():
        lines.append(f"| {phase} | {t['median']:.3f} | {t['p95']:.3f} | {t['p99']:.3f} | {t['max']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/paper"))
    parser.add_argument("--agent", default="gp_smpc")
    parser.add_argument("--options", default="{}", help="agent options as JSON, e.g. '{\"beta\": 0.99}'")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--shots", default="auto", help="comma-separated steps for the shots figure, or 'auto'"
    )
    parser.add_argument("--no-video", action="store_true", help="skip the mp4 even if moviepy is installed")
    args = parser.parse_args(argv)

    from agents.plotting import pick_shot_steps, plot_shots, plot_states, save_video

    args.out.mkdir(parents=True, exist_ok=True)
    render = not args.no_video
    log, config = run_episode(args.agent, json.loads(args.options), args.seed, render=render)
    summary = summarize(log, config)
    shots = (
        pick_shot_steps(summary, len(log.actions))
        if args.shots == "auto"
        else [int(s) for s in args.shots.split(",")]
    )
    plot_shots(log, config, shots, args.out / "shots.png")
    plot_states(log, config, shots, args.out / "states.png")
    video = save_video(log.frames, config, args.out) if render else None
    summary["figures"] = {
        "shots": str(args.out / "shots.png"),
        "states": str(args.out / "states.png"),
        "video": video,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    (args.out / "summary.md").write_text(summary_markdown(summary))
    print(f"GP-SMPC on the paper scenario ({args.agent}, seed {args.seed})")
    print(summary_markdown(summary))
    print(f"figures: {args.out / 'shots.png'}, {args.out / 'states.png'}" + (f", {video}" if video else ""))
    return 0 if summary["outcome"] == "overtaken" else 1


if __name__ == "__main__":
    sys.exit(main())
