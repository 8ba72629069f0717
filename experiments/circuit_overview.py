"""A whole-circuit picture: the road, both cars' traces, start/finish and the overtake point.

    python -m experiments.circuit_overview --track Monza --out outputs/circuits

draws the bare circuit (``circuit_<name>.png``). From code::

    circuit_overview(track, ev_trace, tv_trace, "overview.png", title="Monza", overtake=(s, d))

Traces are Frenet by default: ``(n, 2)`` rows ``(s, d)`` (``s`` may be unwrapped, i.e. exceed
the lap length), or the env's full states, ``(n, 4)``: the EV's ``(s, d, phi, v)`` (columns 0
and 1) and the TV's ``(x, vx, y, vy)`` (columns 0 and 2). With ``frame="world"`` they are world
``(X, Y)`` rows instead. Drawn with matplotlib's object API (``Figure`` + Agg canvas, no pyplot):
no backend is selected and no global state changes.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
from numpy.typing import ArrayLike

from experiments.usage import as_usage_error
from gp_overtake_env import tracks

__all__ = ["circuit_overview", "main", "trace_xy"]

EV_COLOR = "tab:blue"
TV_COLOR = "tab:red"
ROAD_COLOR = "0.55"
GRASS_COLOR = "#cfe3c4"
_STEP = 2.0
"""Sampling of the drawn road [m]."""


def _track(track: tracks.Track | str) -> tracks.Track:
    return tracks.load(track) if isinstance(track, str) else track


def trace_xy(
    track: tracks.Track, trace: ArrayLike | None, which: str = "ev", frame: str = "frenet"
) -> np.ndarray:
    """World ``(n, 2)`` points of a trace (see the module docstring); rows with NaN are dropped.

    ``which`` (``"ev"`` or ``"tv"``) picks the columns of a 4-column state array;
    ``frame`` is ``"frenet"`` or ``"world"``. ``ValueError`` for any other shape.
    """
    if trace is None:
        return np.zeros((0, 2))
    arr = np.asarray(trace, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 4):
        raise ValueError(f"a trace must be (n, 2) or (n, 4), got shape {arr.shape}")
    if arr.shape[1] == 4:
        if frame != "frenet":
            raise ValueError("a 4-column trace is a Frenet state array; use frame='frenet'")
        arr = arr[:, [0, 1]] if which == "ev" else arr[:, [0, 2]]
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    if frame == "world":
        return arr
    if frame != "frenet":
        raise ValueError(f"frame must be 'frenet' or 'world', got {frame!r}")
    if len(arr) == 0:
        return np.zeros((0, 2))
    x, y, _ = track.to_world(arr[:, 0], arr[:, 1])
    return np.column_stack([x, y])


def _road(track: tracks.Track) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre line, left and right edges, ``(n, 2)`` each, closed (the last row is the first)."""
    n = max(int(np.ceil(track.length / _STEP)), 16)
    s = np.linspace(0.0, track.length, n + 1)
    centre = np.asarray(track.position(s), dtype=np.float64)
    left = np.column_stack(track.to_world(s, track.width_left(s))[:2])
    right = np.column_stack(track.to_world(s, -np.asarray(track.width_right(s)))[:2])
    return centre, left, right


def circuit_overview(
    track: tracks.Track | str,
    ev_trace: ArrayLike | None,
    tv_trace: ArrayLike | None,
    path: str | os.PathLike[str],
    title: str | None = None,
    overtake: Sequence[float] | None = None,
    frame: str = "frenet",
    dpi: int = 150,
) -> Path:
    """Write a PNG of the whole circuit to ``path`` (its folder is made) and return the path.

    Draws the road (grey between its edges, dashed centre line), the start/finish line at
    ``s = 0`` with an arrow in the driving direction, each trace as a line from a circle (its
    first point) to a square (its last), and a star at ``overtake`` (a point in ``frame``
    coordinates) if given. ``track`` is a :class:`~gp_overtake_env.tracks.Track` or a name for
    :func:`gp_overtake_env.tracks.load`; ``title`` defaults to the track's name.
    """
    trk = _track(track)
    centre, left, right = _road(trk)
    extent = np.ptp(centre, axis=0)
    aspect = float(np.clip(extent[1] / max(extent[0], 1.0), 0.5, 1.6))
    fig = Figure(figsize=(7.0, 7.0 * aspect), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_facecolor(GRASS_COLOR)
    # The road: one polygon per ~100 m piece, so a lap that crosses itself still fills correctly.
    per = max(int(100.0 / _STEP), 2)
    for a in range(0, len(centre) - 1, per):
        b = min(a + per, len(centre) - 1) + 1
        poly = np.vstack([left[a:b], right[a:b][::-1]])
        ax.add_patch(Polygon(poly, closed=True, facecolor=ROAD_COLOR, edgecolor="none", zorder=1))
    # At a whole-lap scale the road is a few pixels wide: a thick grey line keeps it visible.
    ax.plot(centre[:, 0], centre[:, 1], color=ROAD_COLOR, lw=3.0, solid_capstyle="round", zorder=1)
    ax.plot(left[:, 0], left[:, 1], color="0.2", lw=0.5, zorder=2)
    ax.plot(right[:, 0], right[:, 1], color="0.2", lw=0.5, zorder=2)
    ax.plot(centre[:, 0], centre[:, 1], color="white", lw=0.4, ls=(0, (4, 4)), alpha=0.8, zorder=2)
    # Start/finish line and the driving direction.
    ax.plot([right[0, 0], left[0, 0]], [right[0, 1], left[0, 1]], color="black", lw=2.5, zorder=3)
    psi = float(trk.heading(0.0))
    reach = 0.08 * float(np.ptp(centre, axis=0).max())
    normal = np.array([-np.sin(psi), np.cos(psi)])
    tail = centre[0] + 0.25 * reach * normal
    tip = tail + reach * np.array([np.cos(psi), np.sin(psi)])
    ax.annotate("", xy=tuple(tip), xytext=tuple(tail), arrowprops={"arrowstyle": "->", "lw": 1.2}, zorder=6)
    label_at = tail + 0.3 * reach * normal
    ax.text(
        float(label_at[0]), float(label_at[1]), "start/finish", fontsize=8, ha="center", va="center", zorder=6
    )
    for trace, which, color, label in ((tv_trace, "tv", TV_COLOR, "TV"), (ev_trace, "ev", EV_COLOR, "EV")):
        xy = trace_xy(trk, trace, which, frame)
        if len(xy) == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.6, alpha=0.85, label=label, zorder=4)
        ax.plot(*xy[0], "o", color=color, ms=6, mec="black", zorder=5)
        ax.plot(*xy[-1], "s", color=color, ms=6, mec="black", zorder=5)
    if overtake is not None:
        point = trace_xy(trk, np.asarray([overtake[:2]], dtype=np.float64), "ev", frame)
        if len(point):
            ax.plot(*point[0], "*", color="gold", ms=16, mec="black", zorder=6, label="overtake")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(title if title is not None else f"{trk.name} ({trk.length / 1000:.2f} km)")
    pad = 0.03 * float(np.ptp(left, axis=0).max())
    lo, hi = np.minimum(left.min(axis=0), right.min(axis=0)), np.maximum(left.max(axis=0), right.max(axis=0))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.circuit_overview --track NAME [--out DIR]``: the bare circuit."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="Monza", help="a shipped circuit name or a CSV path")
    parser.add_argument("--out", default="outputs/circuits", help="output folder")
    args = parser.parse_args(argv)
    trk = tracks.load(args.track)
    out = circuit_overview(trk, None, None, Path(args.out) / f"circuit_{trk.name}.png")
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.circuit_overview"))
