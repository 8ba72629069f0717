"""The learning curves of a training run: SB3's ``progress.csv`` and ``evaluations.npz`` as a plot.

Used by :mod:`experiments.rl_training` (and re-exported there).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def read_evaluations(path: Path) -> list[dict[str, Any]]:
    """The evaluations of SB3's ``EvalCallback`` (``evaluations.npz``), one dict per evaluation."""
    if not path.is_file():
        return []
    data = np.load(path)
    out = []
    for i, step in enumerate(data["timesteps"]):
        row = {
            "timesteps": int(step),
            "mean_reward": round(float(np.mean(data["results"][i])), 3),
            "std_reward": round(float(np.std(data["results"][i])), 3),
            "mean_ep_length": round(float(np.mean(data["ep_lengths"][i])), 1),
        }
        if "successes" in data.files and len(data["successes"]):
            row["success_rate"] = round(float(np.mean(data["successes"][i])), 3)
        out.append(row)
    return out


def plot_learning_curve(
    log_dir: str | Path, path: str | Path, algo: str = "", title: str | None = None
) -> Path:
    """Episode return and success rate vs environment steps: training (``progress.csv``) and evaluation."""
    import pandas as pd
    from matplotlib.figure import Figure

    log_dir, path = Path(log_dir), Path(path)
    progress = pd.read_csv(log_dir / "progress.csv")
    evaluations = read_evaluations(log_dir / "evaluations.npz")
    fig = Figure(figsize=(7, 6))  # the object API: no pyplot, no backend selection
    ax_r, ax_s = fig.subplots(2, 1, sharex=True)
    steps = progress.get("time/total_timesteps")
    if steps is not None and "rollout/ep_rew_mean" in progress:
        rows = progress["rollout/ep_rew_mean"].notna()
        ax_r.plot(steps[rows], progress["rollout/ep_rew_mean"][rows], label="training (last 100 episodes)")
        if "rollout/success_rate" in progress:
            ax_s.plot(
                steps[rows], progress["rollout/success_rate"][rows], label="training (last 100 episodes)"
            )
    if evaluations:
        t = np.array([e["timesteps"] for e in evaluations])
        m = np.array([e["mean_reward"] for e in evaluations])
        s = np.array([e["std_reward"] for e in evaluations])
        ax_r.plot(t, m, "o-", ms=3, label="evaluation (deterministic, ±1 std)")
        ax_r.fill_between(t, m - s, m + s, alpha=0.2, color="C1")
        best = int(np.argmax(m))  # the checkpoint EvalCallback keeps as best_model.zip (first maximum)
        ax_r.plot(t[best], m[best], "*", ms=14, color="C3", label="best evaluation (best_model.zip)")
        if "success_rate" in evaluations[0]:
            rate = np.array([e["success_rate"] for e in evaluations])
            ax_s.plot(t, rate, "o-", ms=3, label="evaluation (deterministic)")
            ax_s.plot(t[best], rate[best], "*", ms=14, color="C3", label="best evaluation")
    ax_r.set_ylabel("episode return")
    ax_s.set_ylabel("overtake success rate")
    ax_s.set_ylim(-0.02, 1.02)
    ax_s.set_xlabel("environment steps")
    ax_r.set_title(title if title is not None else f"{algo.upper()} on Overtake-v0".strip())
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
