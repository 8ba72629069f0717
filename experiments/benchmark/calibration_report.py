"""Calibration outputs (SPEC §8): per-``k`` tables, the verdict, and the two figures.

From the :class:`~experiments.benchmark.metrics.Summary` groups (their ``calibration``, one
:class:`~experiments.benchmark.metrics.CalibrationAtK` per horizon step):

* :func:`calibration_markdown` — per family a table agent × ``k``: ``n``, the share of true TV
  positions outside the ``β``-ellipse at ``β`` = 0.9 / 0.95 / 0.99 with 95 % intervals, RMS
  ``z_x`` / ``z_y``, then the verdict per agent ("within ``1 - β ± 3`` points at every ``k``");
* :func:`overview_markdown` — one row per family × agent (the README's): the 0.95 share at
  every ``k``, the range over ``k`` at 0.9 and 0.99, RMS ``z`` at ``k = 1`` and ``N``, verdicts;
* :func:`write_calibration_csv` — ``calibration.csv``, one row per family × agent × ``k``;
* :func:`not_yet_passed` — the same groups counted over the opponents not yet passed only (their
  ``calibration_ahead``), where that differs: in traffic a passed opponent is still predicted;
* :func:`plot_calibration` — a panel per family: share vs ``k``, one colour per ``β`` with its
  target band ``1 - β ± 3`` points shaded, one line style per agent;
* :func:`plot_rms_z` — a panel per family: RMS ``z`` vs ``k``, ``x`` solid and ``y`` dashed,
  one colour per agent, the calibrated value 1 marked.

Groups without calibration (agents without stochastic predictions, e.g. ``mpc``, ``rule``) and
the pooled ``all`` family are left out: calibration is per family.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from experiments.benchmark.calibration import CALIBRATION_BETAS, TOLERANCE, Verdict, share_verdict
from experiments.benchmark.metrics import CalibrationAtK, Summary

BETA_COLORS = {0.9: "tab:blue", 0.95: "tab:green", 0.99: "tab:red"}
AGENT_STYLES = ("-", "--", ":", "-.")


def calibrated(summaries: Sequence[Summary]) -> list[Summary]:
    """The per-family groups that have a calibration table."""
    return [s for s in summaries if s.calibration and s.family != "all"]


def shares(rows: Sequence[CalibrationAtK], betas: Sequence[float] = CALIBRATION_BETAS) -> np.ndarray:
    """``(N, B)`` violation shares (NaN where ``n = 0``)."""

    def rate(r: CalibrationAtK, beta: float) -> float:
        value = r.violation[f"{beta:g}"].rate
        return math.nan if value is None else value

    return np.array([[rate(r, b) for b in betas] for r in rows], dtype=float).reshape(len(rows), len(betas))


def verdicts(summary: Summary, tolerance: float = TOLERANCE) -> list[Verdict]:
    """Per ``β``: within ``1 - β ± tolerance`` at every ``k`` (point estimates)?"""
    return share_verdict(shares(summary.calibration), CALIBRATION_BETAS, tolerance)


def _pct(rate: float | None, digits: int = 1) -> str:
    return "–" if rate is None or math.isnan(rate) else f"{100 * rate:.{digits}f}"


def _num(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join([*lines, *("| " + " | ".join(r) + " |" for r in rows)])


def _band(beta: float, tolerance: float = TOLERANCE) -> str:
    lo, hi = max(0.0, 1.0 - beta - tolerance), 1.0 - beta + tolerance
    return f"{100 * lo:g}–{100 * hi:g} %"


def calibration_markdown(summaries: Sequence[Summary], heading: str = "##") -> str:
    """Per family: the per-``k`` table and the verdicts (see the module doc); ``""`` if no group has one."""
    groups = calibrated(summaries)
    if not groups:
        return ""
    header = ["agent", "k", "n", *(f"out {b:g} [95 % CI] %" for b in CALIBRATION_BETAS), "RMS z_x", "RMS z_y"]
    bands = ", ".join(f"{b:g}: {_band(b)}" for b in CALIBRATION_BETAS)
    out = [
        f"{heading} Calibration of the TV prediction (SPEC §8)",
        "",
        "Share of true TV positions at t+k outside the predicted β-ellipse, over the control steps whose GP "
        "holds ≥ 20 points (agents without a GP: all steps), with 95 % intervals (Wilson; they treat the "
        "overlapping predictions as independent, so they are optimistic), and the RMS of z = (true − μ)/σ "
        f"per axis (1 when calibrated). Target: 1 − β ± 3 points at every k ({bands}).",
        "",
    ]
    families: list[str] = []
    for s in groups:
        if s.family not in families:
            families.append(s.family)
    for family in families:
        rows = []
        mine = [s for s in groups if s.family == family]
        for s in mine:
            for r in s.calibration:
                rows.append(
                    [s.agent, str(r.k), str(r.n)]
                    + [r.violation[f"{b:g}"].percent().replace("%", "") for b in CALIBRATION_BETAS]
                    + [_num(r.rms_zx), _num(r.rms_zy)]
                )
        out += [f"{heading}# {family}", "", _table(header, rows), ""]
        for s in mine:
            text = "; ".join(f"β = {v.beta:g}: {v.text()}" for v in verdicts(s))
            out.append(f"- `{s.agent}`: {text}")
        out.append("")
    return "\n".join(out)


OVERVIEW_HEADER = (
    "family", "agent", "n (k=1)", "out 0.95 % at k = 1…N", "out 0.9 % (min–max)", "out 0.99 % (min–max)",
    "RMS z_x k=1 / N", "RMS z_y k=1 / N", "verdict 0.9 / 0.95 / 0.99",
)  # fmt: skip


def overview_rows(summaries: Sequence[Summary]) -> list[list[str]]:
    """One row per family × agent with calibration (:data:`OVERVIEW_HEADER`)."""
    rows = []
    for s in calibrated(summaries):
        sh = shares(s.calibration)
        first, last = s.calibration[0], s.calibration[-1]

        def span(j: int, sh: np.ndarray = sh) -> str:
            col = sh[:, j][~np.isnan(sh[:, j])]
            return "–" if not len(col) else f"{100 * col.min():.1f}–{100 * col.max():.1f}"

        marks = " / ".join({"pass": "✓", "fail": "✗"}.get(v.status, "–") for v in verdicts(s))
        rows.append(
            [
                s.family, s.agent, str(first.n), " ".join(_pct(x, 0) for x in sh[:, 1]), span(0), span(2),
                f"{_num(first.rms_zx)} / {_num(last.rms_zx)}", f"{_num(first.rms_zy)} / {_num(last.rms_zy)}", marks,
            ]
        )  # fmt: skip
    return rows


def overview_markdown(summaries: Sequence[Summary]) -> str:
    return _table(OVERVIEW_HEADER, overview_rows(summaries))


def not_yet_passed(summaries: Sequence[Summary]) -> list[Summary]:
    """The summaries whose opponents-not-yet-passed calibration differs from the whole one (several
    opponents: a passed one is still predicted), each with ``calibration`` set to that part."""
    return [
        replace(s, calibration=s.calibration_ahead)
        for s in calibrated(summaries)
        if s.calibration_ahead and s.calibration_ahead != s.calibration
    ]


CSV_HEADER = (
    "family", "agent", "collision_rows", "k", "n",
    *(f"{what}_{b:g}" for b in CALIBRATION_BETAS for what in ("out", "share", "lo", "hi")),
    "rms_zx", "rms_zy",
)  # fmt: skip


def write_calibration_csv(summaries: Sequence[Summary], path: str | Path) -> Path:
    """``calibration.csv``: one row per family × agent × ``k`` (:data:`CSV_HEADER`)."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_HEADER)
        for s in calibrated(summaries):
            for r in s.calibration:
                cells: list[object] = [s.family, s.agent, s.collision_rows or "", r.k, r.n]
                for b in CALIBRATION_BETAS:
                    v = r.violation[f"{b:g}"]
                    cells += [v.k, *("" if x is None else repr(x) for x in (v.rate, v.lo, v.hi))]
                cells += ["" if x is None else repr(x) for x in (r.rms_zx, r.rms_zy)]
                writer.writerow(cells)
    return path


# --- figures -------------------------------------------------------------------------------------
def _panels(n: int, width: float = 3.6, height: float = 2.8):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(max(n, 1), 4)
    rows = max(1, math.ceil(n / cols))
    fig = Figure(figsize=(width * cols, height * rows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(max(n, 1))]
    return fig, axes


def _by_family(summaries: Sequence[Summary]) -> tuple[list[str], list[str], dict[tuple[str, str], Summary]]:
    groups = calibrated(summaries)
    families, agents = [], []
    for s in groups:
        if s.family not in families:
            families.append(s.family)
        if s.agent not in agents:
            agents.append(s.agent)
    return families, agents, {(s.family, s.agent): s for s in groups}


def _empty(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)


def plot_calibration(summaries: Sequence[Summary], path: str | Path, tolerance: float = TOLERANCE) -> Path:
    """Violation share vs ``k`` per family, target bands shaded (see the module doc)."""
    families, agents, table = _by_family(summaries)
    fig, axes = _panels(len(families))
    top = 0.15
    for ax, family in zip(axes, families, strict=False):
        for b in CALIBRATION_BETAS:
            color = BETA_COLORS.get(b, "gray")
            ax.axhspan(
                100 * max(0.0, 1 - b - tolerance), 100 * (1 - b + tolerance), color=color, alpha=0.12, lw=0
            )
            ax.axhline(100 * (1 - b), color=color, lw=0.6, alpha=0.6)
        for i, agent in enumerate(agents):
            s = table.get((family, agent))
            if s is None:
                continue
            sh = shares(s.calibration)
            ks = [r.k for r in s.calibration]
            top = max(top, float(np.nanmax(sh, initial=0.0)))
            for j, b in enumerate(CALIBRATION_BETAS):
                ax.plot(ks, 100 * sh[:, j], color=BETA_COLORS.get(b, "gray"), ls=AGENT_STYLES[i % 4], marker=".",
                        label=f"{agent}, β = {b:g}")  # fmt: skip
        ax.set_title(family, fontsize="medium")
        ax.set_xlabel("horizon step k")
        ax.set_ylabel("outside β-ellipse [%]")
        ax.grid(alpha=0.3)
    for ax in axes:
        ax.set_ylim(0.0, 100 * min(1.0, top * 1.1 + 0.01))
    if not families:
        _empty(axes[0], "no agent with stochastic TV predictions")
    else:
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize="small")
    fig.suptitle(f"calibration: shaded = target 1 − β ± {100 * tolerance:g} points")
    fig.savefig(path, dpi=110)
    return Path(path)


def plot_rms_z(summaries: Sequence[Summary], path: str | Path) -> Path:
    """RMS ``z`` per axis vs ``k`` per family (1 = calibrated)."""
    families, agents, table = _by_family(summaries)
    fig, axes = _panels(len(families))
    colors = [f"C{i}" for i in range(10)]
    for ax, family in zip(axes, families, strict=False):
        ax.axhline(1.0, color="k", lw=0.8)
        for i, agent in enumerate(agents):
            s = table.get((family, agent))
            if s is None:
                continue
            ks = [r.k for r in s.calibration]
            for axis, ls in (("x", "-"), ("y", "--")):
                values = [
                    np.nan if getattr(r, f"rms_z{axis}") is None else getattr(r, f"rms_z{axis}")
                    for r in s.calibration
                ]
                ax.plot(ks, values, color=colors[i % 10], ls=ls, marker=".", label=f"{agent}, z_{axis}")
        ax.set_title(family, fontsize="medium")
        ax.set_xlabel("horizon step k")
        ax.set_ylabel("RMS z")
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    if not families:
        _empty(axes[0], "no agent with stochastic TV predictions")
    else:
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize="small")
    fig.suptitle("RMS of z = (true − μ) / σ per axis (1 = calibrated; > 1 overconfident)")
    fig.savefig(path, dpi=110)
    return Path(path)
