"""The shipped circuits at a glance: a markdown table and an overview figure (SPEC §9).

    python -m experiments.track_check                   # print the table
    python -m experiments.track_check --out outputs/tracks   # also tracks.md and tracks.png

Per circuit (after smoothing, :mod:`gp_overtake_env.tracks.smoothing`): raw points, lap length,
total width min–max, ``max |κ|`` and the matching minimum radius, the raw data's ``max |κ|``
(circumcircles of consecutive points) for comparison, the largest distance of a raw point
from the smoothed centre line, and the lap's total turn. ``tracks.png`` draws every centre line
coloured by ``|κ|``. Writes nothing outside ``--out``; exit status 0, 2 on bad flags.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from experiments.usage import as_usage_error
from gp_overtake_env import tracks
from gp_overtake_env.tracks import SmoothedTrack

COLUMNS = (
    "Circuit",
    "Points",
    "Length [m]",
    "Width min–max [m]",
    "max \\|κ\\| [1/m]",
    "Min radius [m]",
    "Raw max \\|κ\\| [1/m]",
    "Max dev. [m]",
    "Turn",
)


def raw_max_curvature(xy: np.ndarray) -> float:
    """``max |κ|`` of the raw closed polyline from circumcircles of consecutive points."""
    a, c = np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0)
    cross = (xy - a)[:, 0] * (c - xy)[:, 1] - (xy - a)[:, 1] * (c - xy)[:, 0]
    norms = np.linalg.norm(xy - a, axis=1) * np.linalg.norm(c - xy, axis=1) * np.linalg.norm(c - a, axis=1)
    return float(np.max(np.abs(2.0 * cross / norms)))


def table_rows(names: Sequence[str]) -> list[tuple[str, ...]]:
    """One row of :data:`COLUMNS` per shipped circuit."""
    rows: list[tuple[str, ...]] = []
    for name in names:
        track = tracks.load(name)
        assert isinstance(track, SmoothedTrack)
        raw = tracks.read_track_csv(tracks.data_dir() / f"{name}.csv")
        total = track.width_left(track.s_grid) + track.width_right(track.s_grid)
        turn = round(track.total_turn / (2 * math.pi))
        rows.append(
            (
                name,
                str(len(raw.xy)),
                f"{track.length:.0f}",
                f"{total.min():.1f}–{total.max():.1f}",
                f"{track.max_curvature:.3f}",
                f"{1.0 / track.max_curvature:.1f}",
                f"{raw_max_curvature(raw.xy):.3f}",
                f"{track.raw_deviation:.2f}",
                "0 (figure eight)" if turn == 0 else f"{'+' if turn > 0 else '−'}2π",
            )
        )
    return rows


def markdown_table(rows: Sequence[tuple[str, ...]]) -> str:
    """The rows as a GitHub markdown table (numbers right-aligned)."""
    head = "| " + " | ".join(COLUMNS) + " |"
    rule = "|" + "|".join(["---"] + ["---:"] * (len(COLUMNS) - 1)) + "|"
    body = ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join([head, rule, *body]) + "\n"


def overview_figure(names: Sequence[str], path: Path, k_max: float = 0.05) -> None:
    """All centre lines in a grid, coloured by ``|κ|`` (clipped at ``k_max``), saved as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    cols = 5
    rows = math.ceil(len(names) / cols)
    fig = Figure(figsize=(3.2 * cols, 3.2 * rows + 0.6))
    FigureCanvasAgg(fig)
    norm = Normalize(0.0, k_max)
    collection = None
    for i, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, i + 1)
        track = tracks.load(name)
        s = np.append(track.s_grid[::4], track.length)
        p = track.position(s)
        segments = np.stack([p[:-1], p[1:]], axis=1)
        k = np.abs(track.curvature(s[:-1] + 1.0))
        collection = LineCollection(list(segments), array=k, cmap="plasma", norm=norm, linewidths=2.2)
        ax.add_collection(collection)
        ax.plot(*p[0], "r.", ms=5)
        ax.autoscale()
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{name} ({track.length / 1000:.2f} km, R≥{1 / track.max_curvature:.0f} m)", fontsize=9)
    if collection is not None:
        fig.colorbar(collection, ax=fig.axes, shrink=0.6, label="|κ| [1/m] (red dot: s = 0)")
    fig.savefig(path, dpi=90)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.track_check", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="write tracks.md (and tracks.png) into this directory"
    )
    parser.add_argument("--no-plot", action="store_true", help="with --out: skip the PNG overview")
    args = parser.parse_args(argv)
    names = tracks.available()[:-1]
    table = markdown_table(table_rows(names))
    sys.stdout.write(table)
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            parser.exit(2, f"cannot create --out {str(args.out)!r}: {exc}\n")
        (args.out / "tracks.md").write_text(table, encoding="utf-8")
        if not args.no_plot:
            overview_figure(names, args.out / "tracks.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.track_check"))
