"""Reproduce the paper's overtake (``results.tex``): GP-SMPC on the ``paper`` scenario — or film
any agent on any scenario or benchmark family.

``gp-overtake paper`` (or ``python scripts/reproduce_paper.py``) writes to ``--out``:

* ``shots.png`` — the paper's Fig. "shots": frames with fading past boxes, the predicted EV
  path (dashed blue), TV samples and mean (red), the gray 2-sigma band of the TV's lateral
  motion and the active collision constraint;
* ``states.png`` — the paper's Fig. "states": EV states and inputs over time, the shot steps
  shaded gray;
* ``episode.mp4`` — the rendered episode with the overlays (needs the ``video`` extra);
* ``summary.json`` / ``summary.md`` — first attempt side, switch step, pass step and side,
  minimum clearance, collisions, fallbacks and the controller timing table.

    gp-overtake paper --out outputs/paper
    gp-overtake paper --agent rule --family noisy --seed 3 --out outputs/rule_noisy
    gp-overtake paper --agent ppo --scenario weaver --seed 1 --out outputs/ppo_weaver

``--scenario`` is an env scenario preset (default ``paper``); ``--family`` a benchmark family
(a preset plus config overrides, e.g. ``noisy``): the episode is the benchmark's episode of that
seed. The SMPC overlays (TV samples and band, EV plan, constraint, case) are drawn for the agents
that report them; for the others the figures show the vehicles, states and inputs, and the
summary leaves out what the agent does not report.

The exit status is 0 if the EV overtook, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import Episode, run_episode
from agents.threads import limit_threads
from experiments.headless import headless_defaults
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.geometry import ev_pose, rectangle_clearance, tv_pose

PHASES = ("gp_update", "sampling", "constraints", "qp", "total")
"""The controller phases of the timing table (``diagnostics.timings_ms``)."""


def run_paper_episode(
    agent_name: str = "gp_smpc",
    options: Mapping[str, Any] | None = None,
    seed: int = 0,
    render: bool = True,
    scenario: str = "paper",
    family: str | None = None,
) -> tuple[Episode, OvertakeConfig]:
    """One episode of ``scenario`` (or of the benchmark ``family``) with diagnostics (and frames if ``render``).

    BLAS/OpenMP and torch run on one thread during the episode (:func:`agents.threads.limit_threads`):
    the timings are those of the single-threaded controller.
    """
    render_mode = "rgb_array" if render else None
    if family is not None:
        from experiments.benchmark.families import get_family

        env = get_family(family).make_env(render_mode=render_mode)
    else:
        env = gym.make("Overtake-v0", scenario=scenario, render_mode=render_mode)
    try:
        agent = agents.make(agent_name, env, **dict(options or {}))
        with limit_threads(1):
            episode = run_episode(env, agent, seed, render=render, keep_diagnostics=True)
        config: OvertakeConfig = env.unwrapped.config  # type: ignore[attr-defined]
    finally:
        env.close()
    return episode, config


def _timing_table(episode: Episode, diagnostics: Sequence[Any]) -> dict[str, dict[str, float]]:
    """Per controller phase the median, p95, p99 and max [ms]; ``total`` is the wall time of ``act``
    for agents that do not report one."""
    timings = {
        phase: np.array([(getattr(d, "timings_ms", None) or {}).get(phase, 0.0) for d in diagnostics])
        for phase in PHASES
        if any(phase in (getattr(d, "timings_ms", None) or {}) for d in diagnostics)
    }
    if "total" not in timings and len(episode.act_ms):
        timings["total"] = np.asarray(episode.act_ms, dtype=float)
    return {
        phase: {
            "median": float(np.median(v)),
            "p95": float(np.percentile(v, 95)),
            "p99": float(np.percentile(v, 99)),
            "max": float(np.max(v)),
        }
        for phase, v in timings.items()
        if len(v)
    }


def summarize(episode: Episode, config: OvertakeConfig) -> dict[str, Any]:
    """The quantities the paper's text reports, measured on the episode; what the agent does not
    report (an SMPC's constraint case, fallbacks, slack) is None."""
    ev, tv = episode.ev_states, episode.tv_states
    diagnostics: list[Any] = list(episode.diagnostics)
    cases = [getattr(d, "case", None) for d in diagnostics]
    sides = [getattr(d, "side", None) if c != "A" else None for d, c in zip(diagnostics, cases, strict=True)]
    first_side = next((s for s in sides if s is not None), None)
    switch_step = next((k for k, s in enumerate(sides) if s is not None and s != first_side), None)
    # Step of the pass: the EV's centre reaches the TV's; its side is the sign of d - y there.
    alongside = next((k for k in range(len(ev)) if ev[k, 0] >= tv[k, 0]), None)
    pass_side = None if alongside is None else ("left" if ev[alongside, 1] > tv[alongside, 2] else "right")
    clearance = [
        rectangle_clearance(ev_pose(e), tv_pose(t), config.veh_length, config.veh_width)
        for e, t in zip(ev, tv, strict=True)
    ]
    last = diagnostics[-1] if diagnostics else None
    counters = getattr(last, "counters", None) or {}
    slacks = [
        float(np.nanmax(d.slack)) if np.any(np.isfinite(d.slack)) else 0.0
        for d in diagnostics
        if getattr(d, "slack", None) is not None and np.size(d.slack)
    ]
    return {
        "outcome": episode.outcome,
        "steps": episode.steps,
        "first_attempt_side": first_side,
        "switch_step": switch_step,
        "pass_step": alongside,
        "pass_side": pass_side,
        "overtaken_step": episode.steps if episode.outcome == "overtaken" else None,
        "min_clearance_m": float(np.min(clearance)),
        "collision": episode.outcome == "collision",
        "off_road": episode.outcome == "off_road",
        "speed_min": float(ev[:, 3].min()),
        "speed_max": float(ev[:, 3].max()),
        "qp_failures": counters.get("qp_failures"),
        "fallback_shifted": counters.get("fallback_shifted"),
        "fallback_safe": counters.get("fallback_safe"),
        "max_slack_m": float(np.nanmax(slacks)) if slacks else None,
        "cases": "".join(str(c) for c in cases) if cases and all(isinstance(c, str) for c in cases) else None,
        "timing_ms": _timing_table(episode, diagnostics),
    }


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """The summary as two Markdown tables: the paper's quantities and the controller timings."""

    def num(value: Any, digits: int) -> str:
        return "–" if value is None else f"{value:.{digits}f}"

    def opt(value: Any) -> str:
        return "–" if value is None else str(value)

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
         f"{opt(summary['qp_failures'])} / {opt(summary['fallback_shifted'])} / {opt(summary['fallback_safe'])}"),
        ("largest collision-row slack [m]", num(summary["max_slack_m"], 4)),
        ("constraint case per step", opt(summary["cases"])),
    ]  # fmt: skip
    lines = ["| quantity | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    lines += ["", "| phase | median ms | p95 ms | p99 ms | max ms |", "|---|---|---|---|---|"]
    for phase, t in summary["timing_ms"].items():
        lines.append(f"| {phase} | {t['median']:.3f} | {t['p95']:.3f} | {t['p99']:.3f} | {t['max']:.3f} |")
    return "\n".join(lines) + "\n"


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/paper"))
    parser.add_argument("--agent", default="gp_smpc", help="any registered agent (default gp_smpc)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scenario", default="paper", help="env scenario preset (default paper)")
    where.add_argument("--family", default=None, help="benchmark family instead (e.g. noisy)")
    parser.add_argument(
        "--options", type=json.loads, default={}, help="agent options as JSON, e.g. '{\"beta\": 0.99}'"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--shots",
        type=_shot_steps,
        default="auto",
        help="comma-separated steps for the shots figure, or 'auto'",
    )
    parser.add_argument("--no-video", action="store_true", help="skip the mp4 even if moviepy is installed")
    return parser


def _shot_steps(text: str) -> str | list[int]:
    """``--shots``: ``auto`` or comma-separated step numbers >= 0 (argparse reports anything else)."""
    if text == "auto":
        return text
    try:
        steps = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated step numbers or 'auto', got {text!r}") from None
    if not steps or min(steps) < 0:
        raise argparse.ArgumentTypeError(f"step numbers must be >= 0, got {text!r}")
    return steps


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.agent not in agents.AGENTS:
        parser.error(f"unknown agent {args.agent!r}; registered agents are: {', '.join(agents.AGENTS)}")
    from experiments.benchmark.families import FAMILIES
    from gp_overtake_env.scenarios import SCENARIOS

    if args.family is not None and args.family not in FAMILIES:
        parser.error(f"unknown family {args.family!r}; valid families are: {', '.join(FAMILIES)}")
    if args.scenario not in SCENARIOS:
        parser.error(f"unknown scenario {args.scenario!r}; valid scenarios are: {', '.join(SCENARIOS)}")
    headless_defaults()
    from experiments.figures import pick_shot_steps, plot_shots, plot_states, save_video

    args.out.mkdir(parents=True, exist_ok=True)
    render = not args.no_video
    episode, config = run_paper_episode(
        args.agent, args.options, args.seed, render=render, scenario=args.scenario, family=args.family
    )
    summary = summarize(episode, config)
    where = f"the {args.family} family" if args.family else f"the {args.scenario} scenario"
    summary["agent"], summary["where"], summary["seed"] = args.agent, where, args.seed
    shots = pick_shot_steps(summary, episode.steps) if args.shots == "auto" else args.shots
    if max(shots) > episode.steps:
        parser.error(f"--shots: the episode ended at step {episode.steps}, got step {max(shots)}")
    plot_shots(episode, config, shots, args.out / "shots.png")
    plot_states(episode, config, shots, args.out / "states.png")
    video = save_video(episode.frames, config, args.out) if render else None
    summary["figures"] = {
        "shots": str(args.out / "shots.png"),
        "states": str(args.out / "states.png"),
        "video": video,
    }
    if config.on_circuit:  # the circuit as the env draws it, and the whole lap with both traces
        from experiments.circuit_overview import circuit_overview
        from experiments.figures import plot_frames

        if plot_frames(episode.frames, shots, args.out / "frames.png"):
            summary["figures"]["frames"] = str(args.out / "frames.png")
        step = summary["overtaken_step"]
        overtake = None if step is None else tuple(float(z) for z in episode.ev_states[step, :2])
        overview = circuit_overview(
            config.track, episode.ev_states, episode.tv_states[:, [0, 2]], args.out / "overview.png",
            overtake=overtake,
        )  # fmt: skip
        summary["figures"]["overview"] = str(overview)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    (args.out / "summary.md").write_text(summary_markdown(summary))
    print(f"{args.agent} on {where} (seed {args.seed})")
    print(summary_markdown(summary))
    extra = [summary["figures"][k] for k in ("frames", "overview") if k in summary["figures"]]
    print(
        f"figures: {', '.join([str(args.out / 'shots.png'), str(args.out / 'states.png'), *extra])}"
        + (f", {video}" if video else "")
    )
    return 0 if summary["outcome"] == "overtaken" else 1
