"""What the learned defender does, in pictures: seeded episodes of attackers against it.

``python -m experiments.defender_report --out docs/defender`` runs, for each attacker, a few
``blocking`` episodes with ``tv_behavior`` set to the defender (default: the shipped
``learned_defender``) and draws per attacker the lateral positions (EV ``d``, defender ``y``), the
gap ``x - s`` and both speeds over time (``behaviour.png``), plus rendered frames of one episode
(``frames.png``, highway-env's graphics, the first attacker). Prints each attacker's outcomes.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from agents.episode import Episode, run_episode
from experiments.figures import plot_frames
from experiments.usage import as_usage_error


def episodes_against(
    defender: str, attacker: str, seeds: Sequence[int], render: bool = False
) -> list[Episode]:
    """Seeded ``blocking`` episodes of ``attacker`` against the opponent policy ``defender``."""
    env = gym.make(
        "Overtake-v0", scenario="blocking", config={"tv_behavior": defender},
        render_mode="rgb_array" if render else None,
    )  # fmt: skip
    agent = agents.make(attacker, env)
    return [run_episode(env, agent, seed, render=render) for seed in seeds]


def plot_behaviour(results: dict[str, list[Episode]], path: Path, dt: float) -> None:
    """Per attacker (columns): lateral positions, gap and speeds over time for each episode."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.2 * len(results), 8.0))
    axes = fig.subplots(3, len(results), squeeze=False, sharex=True)
    for col, (attacker, episodes) in enumerate(results.items()):
        ax_lat, ax_gap, ax_v = axes[:, col]
        for i, ep in enumerate(episodes):
            t = np.arange(len(ep.ev_states)) * dt
            color = f"C{i}"
            ax_lat.plot(
                t, ep.ev_states[:, 1], color=color, lw=1.2, label=f"seed {ep.seed}: EV d ({ep.outcome})"
            )
            ax_lat.plot(t, ep.tv_states[:, 2], color=color, lw=1.2, ls="--")
            ax_gap.plot(t, ep.tv_states[:, 0] - ep.ev_states[:, 0], color=color, lw=1.2)
            ax_v.plot(t, ep.ev_states[:, 3], color=color, lw=1.2)
            ax_v.plot(t, ep.tv_states[:, 1], color=color, lw=1.2, ls="--")
        ax_lat.set_title(f"{attacker} vs the defender")
        ax_lat.set_ylabel("lateral [m] (solid EV, dashed defender)")
        ax_gap.set_ylabel("gap x - s [m]")
        ax_gap.axhline(-5.0, color="k", lw=0.6, ls=":")
        ax_v.set_ylabel("speed [m/s] (solid EV, dashed defender)")
        ax_v.set_xlabel("t [s]")
        ax_lat.legend(fontsize=7)
        for ax in (ax_lat, ax_gap, ax_v):
            ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _seeds(text: str) -> list[int]:
    """``--seeds``: comma-separated whole numbers (argparse reports anything else)."""
    try:
        seeds = [int(s) for s in text.split(",") if s]
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated whole numbers, got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError("at least one seed")
    return seeds


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.defender_report", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--defender", default="learned_defender", help="tv_behavior of the defender")
    parser.add_argument("--attackers", default="rule,mpc,gp_smpc")
    parser.add_argument("--seeds", type=_seeds, default=[0, 1, 2], help="comma-separated episode seeds")
    parser.add_argument("--out", type=Path, default=Path("docs/defender"))
    args = parser.parse_args(argv)
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = args.seeds
    attackers = [a for a in args.attackers.split(",") if a]
    results = {a: episodes_against(args.defender, a, seeds) for a in attackers}
    for attacker, episodes in results.items():
        print(attacker, [f"{ep.seed}: {ep.outcome} after {ep.steps} steps" for ep in episodes])
    plot_behaviour(results, args.out / "behaviour.png", results[attackers[0]][0].dt)
    shown = episodes_against(args.defender, attackers[0], seeds[:1], render=True)[0]  # the first attacker
    steps = np.linspace(0, len(shown.frames) - 1, 6).round().astype(int).tolist()
    plot_frames(shown.frames, steps, args.out / "frames.png")
    print(f"wrote {args.out / 'behaviour.png'} and {args.out / 'frames.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.defender_report"))
