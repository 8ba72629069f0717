"""Figures of the paper (``results.tex``) from a recorded SMPC episode, with matplotlib.

* :func:`plot_shots` — Fig. "shots": fading past boxes, predicted EV path (dashed blue), TV
  sample trajectories and mean (red), the gray 2-sigma band of the TV's lateral motion and
  the active collision constraint.
* :func:`plot_states` — Fig. "states": EV states and inputs over the steps, the steps shown
  in the shots shaded gray.
* :func:`save_video` — the rendered frames as ``episode.mp4``.

``episode`` is an :class:`agents.episode.Episode` run with ``keep_diagnostics=True``. The
prediction overlays need an SMPC agent's diagnostics (:class:`agents.smpc.agent.SMPCDiagnostics`:
``tv_mean``/``tv_var``/``tv_samples``, ``plan_states``, ``constraint_rows``, ``case``); for
another agent each panel shows what its diagnostics have (at least the vehicles). The figures are drawn with matplotlib's
object API (:class:`~matplotlib.figure.Figure`, no pyplot): no backend is selected and no
global state changes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from agents.episode import Episode
from gp_overtake_env.geometry import rectangle_corners, tv_pose

EV_COLOR = "tab:blue"
TV_COLOR = "tab:red"


def pick_shot_steps(summary: dict[str, Any], n_steps: int, count: int = 6) -> list[int]:
    """Steps worth showing: first constraint, before/at/after the switch, the pass, the end."""
    cases = summary.get("cases") or ""
    first_active = next((k for k, c in enumerate(cases) if c != "A"), 0)
    switch = summary.get("switch_step") or (first_active + n_steps) // 2
    passing = summary.get("pass_step") or n_steps - 1
    wanted = [first_active + 1, switch, switch + 3, (switch + passing) // 2, passing - 1, n_steps - 1]
    steps = sorted({int(np.clip(s, 0, n_steps - 1)) for s in wanted})
    return steps[:count]


def _box(
    ax: Axes, s: float, d: float, heading: float, cfg: Any, color: str, alpha: float, fill: bool = True
) -> None:
    corners = rectangle_corners(s, d, heading, cfg.veh_length, cfg.veh_width)
    ax.add_patch(
        Polygon(corners, closed=True, facecolor=color if fill else "none", edgecolor=color, alpha=alpha, lw=1)
    )


def _road_edges(cfg: Any, s: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """On a circuit, the road's edges ``(-w_right(s), w_left(s))``; ``None`` on the straight road."""
    if not cfg.on_circuit:
        return None
    from gp_overtake_env.circuit import circuit_road

    road = circuit_road(cfg)
    assert road is not None
    return -np.asarray(road.track.width_right(s)), np.asarray(road.track.width_left(s))


def _draw_road(ax: Axes, cfg: Any, s_lo: float, s_hi: float) -> None:
    s = np.linspace(s_lo, s_hi, 200)
    edges = _road_edges(cfg, s)
    if edges is not None:  # a circuit, unrolled along its centre line: (s, d) with the local widths
        lo, hi = edges
        ax.fill_between(s, lo, hi, color="0.93", zorder=0)
        ax.plot(s, lo, color="k", lw=1.2)
        ax.plot(s, hi, color="k", lw=1.2)
        ax.axhline(0.0, color="0.6", lw=0.8, ls=(0, (6, 6)))
        ax.set_xlim(s_lo, s_hi)
        ax.set_ylim(float(lo.min()) - 0.5, float(hi.max()) + 0.5)
        return
    half = cfg.road_width / 2.0
    ax.axhspan(-half, half, color="0.93", zorder=0)
    for y in (-half, half):
        ax.axhline(y, color="k", lw=1.2)
    lane = cfg.road_width / cfg.lane_count
    for i in range(1, cfg.lane_count):
        ax.axhline(-half + i * lane, color="0.6", lw=0.8, ls=(0, (6, 6)))
    ax.set_xlim(s_lo, s_hi)
    ax.set_ylim(-half - 0.5, half + 0.5)


def _draw_constraint(ax: Axes, row: np.ndarray, s_lo: float, s_hi: float) -> None:
    q_y, q_x, q_t = row
    if abs(q_y) < 1e-9:
        if abs(q_x) > 1e-9:
            ax.axvline(-q_t / q_x, color="k", ls="--", lw=1)
        return
    s = np.array([s_lo, s_hi])
    ax.plot(s, -(q_x * s + q_t) / q_y, color="k", ls="--", lw=1, label="constraint (step 1)")


def _draw_prediction(ax: Axes, diag: Any, s_lo: float, s_hi: float) -> None:
    """The SMPC overlays of one step, those the diagnostics have: TV band, samples and mean, EV plan, constraint."""
    mean, var = getattr(diag, "tv_mean", None), getattr(diag, "tv_var", None)
    if mean is not None and var is not None:
        # 2-sigma band of the TV's lateral motion along its predicted mean.
        sigma = np.sqrt(np.maximum(var, 0.0))
        ax.fill_between(
            mean[:, 0],
            mean[:, 2] - 2 * sigma[:, 2],
            mean[:, 2] + 2 * sigma[:, 2],
            color="0.55",
            alpha=0.45,
            lw=0,
            label="TV 2σ (lateral)",
        )
        samples = getattr(diag, "tv_samples", None)
        for sample in samples[:20] if samples is not None else []:
            ax.plot(sample[:, 0], sample[:, 2], color=TV_COLOR, lw=0.4, alpha=0.35)
        ax.plot(mean[:, 0], mean[:, 2], color=TV_COLOR, ls="--", lw=1.2, label="TV prediction")
    plan = getattr(diag, "plan_states", None)
    if plan is not None:
        ax.plot(plan[:, 0], plan[:, 1], color=EV_COLOR, ls="--", lw=1.2, marker=".", ms=3, label="EV plan")
    rows = getattr(diag, "constraint_rows", None)
    if rows is not None:
        active = np.flatnonzero(np.any(rows != 0, axis=1))
        if len(active):
            _draw_constraint(ax, rows[active[0]], s_lo, s_hi)


def plot_shots(episode: Episode, cfg: Any, steps: list[int], path: Path, fade: int = 6) -> None:
    """The shots figure: one panel per step in ``steps``."""
    ev, tv = episode.ev_states, episode.tv_states
    fig = Figure(figsize=(9, 1.55 * len(steps) + 0.6))
    axes = np.atleast_1d(fig.subplots(len(steps), 1, sharey=True, squeeze=False)[:, 0])
    for ax, k in zip(axes, steps, strict=True):
        diag: Any = episode.diagnostics[k] if k < len(episode.diagnostics) else None
        s_lo, s_hi = ev[k, 0] - 15.0, max(ev[k, 0], tv[k, 0]) + 75.0
        _draw_road(ax, cfg, s_lo, s_hi)
        _draw_prediction(ax, diag, s_lo, s_hi)
        for j in range(max(0, k - fade), k + 1):
            alpha = 0.15 + 0.85 * (j - (k - fade)) / fade if j < k else 1.0
            _box(ax, ev[j, 0], ev[j, 1], ev[j, 2], cfg, EV_COLOR, alpha * 0.6)
            _box(ax, *tv_pose(tv[j]), cfg, TV_COLOR, alpha * 0.6)
        ax.set_ylabel("d [m]")
        case = getattr(diag, "case", None)
        label = f"step {k}" + (f"  case {case}" if case else "")
        ax.text(0.005, 0.92, label, transform=ax.transAxes, fontsize=8, va="top",
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})  # fmt: skip
        ax.set_aspect("auto")
    axes[-1].set_xlabel("s [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=140)


def plot_states(episode: Episode, cfg: Any, shot_steps: list[int], path: Path) -> None:
    """EV states ``d, phi, v`` and inputs ``a, delta`` over time; shot steps shaded gray."""
    ev, tv, u = episode.ev_states, episode.tv_states, episode.actions
    steps = np.arange(len(ev))
    panels = [
        ("d [m]", steps, ev[:, 1]),
        ("φ [rad]", steps, ev[:, 2]),
        ("v [m/s]", steps, ev[:, 3]),
        ("a [m/s²]", steps[:-1], u[:, 0]),
        ("δ [rad]", steps[:-1], u[:, 1]),
    ]
    fig = Figure(figsize=(7, 8))
    axes = fig.subplots(len(panels), 1, sharex=True)
    for ax, (label, x, y) in zip(axes, panels, strict=True):
        for k in shot_steps:
            ax.axvspan(k - 0.5, k + 0.5, color="0.85", lw=0)
        if label.startswith(("a", "δ")):
            ax.step(x, y, where="post", color=EV_COLOR)
        else:
            ax.plot(x, y, color=EV_COLOR)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
    axes[0].plot(steps, tv[:, 2], color=TV_COLOR, lw=1, ls="--", label="TV y")
    edges = _road_edges(cfg, ev[:, 0])
    if edges is None:
        axes[0].axhline(cfg.d_max, color="k", lw=0.8)
        axes[0].axhline(-cfg.d_max, color="k", lw=0.8)
    else:  # the EV centre's limits where it is
        half = cfg.veh_width / 2.0
        axes[0].plot(steps, edges[1] - half, color="k", lw=0.8)
        axes[0].plot(steps, edges[0] + half, color="k", lw=0.8)
    axes[0].legend(fontsize=8, loc="best")
    v_lo, v_hi = axes[2].get_ylim()  # a nearly constant speed should look constant
    axes[2].set_ylim(min(v_lo, cfg.ev_v_ref - 5.0), max(v_hi, cfg.ev_v_ref + 5.0))
    axes[3].axhline(cfg.ev_u_min[0], color="0.4", lw=0.6, ls=":")
    axes[3].axhline(cfg.ev_u_max[0], color="0.4", lw=0.6, ls=":")
    axes[4].axhline(cfg.ev_u_min[1], color="0.4", lw=0.6, ls=":")
    axes[4].axhline(cfg.ev_u_max[1], color="0.4", lw=0.6, ls=":")
    axes[-1].set_xlabel("step k")
    fig.tight_layout()
    fig.savefig(path, dpi=140)


def plot_frames(frames: list[np.ndarray], steps: list[int], path: Path) -> bool:
    """The rendered frames at ``steps`` stacked into one PNG (a circuit's shots in world
    coordinates, as the env draws them); False (nothing written) without frames."""
    chosen = [(k, frames[k]) for k in steps if 0 <= k < len(frames)]
    if not chosen:
        return False
    height, width = chosen[0][1].shape[:2]
    fig = Figure(figsize=(width / 100.0, len(chosen) * height / 100.0 * 1.08))
    axes = fig.subplots(len(chosen), 1, squeeze=False)[:, 0]
    for ax, (k, frame) in zip(axes, chosen, strict=True):
        ax.imshow(frame)
        ax.set_axis_off()
        ax.set_title(f"step {k}", fontsize=8, loc="left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return True


def save_video(frames: list[np.ndarray], cfg: Any, out_dir: Path) -> str | None:
    """``episode.mp4`` via Gymnasium's ``save_video`` (moviepy); None without the video extra."""
    try:
        import moviepy  # noqa: F401
    except ImportError:
        print("moviepy not installed (pip install 'gp-overtake[video]'): skipping the mp4")
        return None
    from gymnasium.utils.save_video import save_video as gym_save_video

    from gp_overtake_env.env import render_fps

    fps = render_fps(cfg.dt)  # the env's own frame rate, real time
    gym_save_video(frames, str(out_dir), name_prefix="episode", fps=fps, episode_trigger=lambda _: True)
    produced = out_dir / "episode-episode-0.mp4"
    target = out_dir / "episode.mp4"
    if produced.exists():
        produced.replace(target)
    return str(target)
