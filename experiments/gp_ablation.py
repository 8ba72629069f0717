"""Ablation of the GP opponent model's calibration, replayed open-loop on held-out episodes.

``python -m experiments.gp_ablation --corpus outputs/gp/heldout.npz [--readme README.md]``
(records the held-out corpus first when the file is missing)

Each variant's predictor is fed the recorded stream of every held-out episode
(:func:`experiments.gp_corpus.replay`; the corpus is recorded with :func:`~experiments.gp_corpus.record_corpus`
on benchmark seed 2026, which neither the fit (seed 1) nor the benchmark (seed 0) uses), and its
per-k calibration table is computed with :func:`experiments.benchmark.calibration.calibration_counts`
(steps with a GP of >= 20 points). Open loop isolates the model: every variant sees the same EV
behaviour (the closed-loop numbers are the calibration study's, ``experiments.calibration``).

Variants, each changing one thing from the row above:

=======================  ===============================================================
``hand-set (0.2.0)``     hand-set hyperparameters, independent draws of the four outputs
``shipped fit``          the offline marginal-likelihood fit (:mod:`experiments.gp_fit`)
``+ paired draws``       ``(dx, dvx)`` and ``(dy, dvy)`` drawn with one normal (the default)
``+ online refit``       the default refit by marginal likelihood every 5 steps (bounded)
=======================  ===============================================================
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.benchmark.calibration import calibration_counts, pool_tables, rms_z, violation_shares
from experiments.gp_corpus import RecordedEpisode, load_corpus, record_corpus, replay, save_corpus
from experiments.usage import as_usage_error, positive_int

REGION = "gp-ablation"
HELD_OUT_SEED = 2026
"""Benchmark seed of the held-out episodes: neither the fit's (1) nor the benchmark's (0)."""
HELD_OUT_FAMILIES = ("blocking", "multi_blocker", "late_blocker", "weaver", "passive", "noisy")


def variants() -> dict[str, Callable[[], Any]]:
    """Name -> predictor factory (see the module doc)."""
    from agents.gp import GPHyperparameters
    from agents.smpc.options import GPOptions
    from agents.smpc.predictors import GPPredictor

    def make(hyperparameters: Any = None, **options: Any) -> Callable[[], GPPredictor]:
        return lambda: GPPredictor(0.2, 10, GPOptions(**options), hyperparameters)

    return {
        "hand-set (0.2.0)": make(GPHyperparameters(), paired_draws=False),
        "shipped fit": make(paired_draws=False),
        "+ paired draws": make(),
        "+ online refit": make(fit_every=5),
    }


def episode_table(factory: Callable[[], Any], episode: RecordedEpisode) -> np.ndarray:
    """The calibration table of one replayed episode."""
    predictor = factory()
    estimate_var = episode.extra_var[-1, 0]  # the filter's steady-state variance, 0 without noise
    if np.any(estimate_var > 0):
        predictor.set_estimate_error(estimate_var)
    mean, var, sizes = replay(predictor, episode, seed=episode.seed)
    std = np.sqrt(np.maximum(var, 0.0))
    return calibration_counts(mean[:, :, [0, 2]], std[:, :, [0, 2]], episode.tv_true[:, [0, 2]], sizes)


def ablation(
    corpus: Sequence[RecordedEpisode], names: Sequence[str] | None = None
) -> dict[tuple[str, str], np.ndarray]:
    """``(variant, family) -> pooled table`` over the corpus."""
    out: dict[tuple[str, str], np.ndarray] = {}
    for name, factory in variants().items():
        if names and name not in names:
            continue
        for family in dict.fromkeys(e.family for e in corpus):
            tables = [episode_table(factory, e) for e in corpus if e.family == family]
            pooled = pool_tables(tables)
            if pooled is not None:
                out[(name, family)] = pooled
    return out


def markdown(results: dict[tuple[str, str], np.ndarray]) -> str:
    """Per family and variant: β=0.95 violation at k = 1, 5, 10 and its range; 0.9/0.99 pooled; RMS z."""
    lines = [
        "| family | variant | viol. 95 % at k=1 / 5 / 10 | min–max over k | 90 % / 99 % (all k) | RMS z_y k=1 / 5 / 10 | RMS z_x k=5 |",
        "|---|---|---|---|---|---|---|",
    ]
    families = list(dict.fromkeys(f for _, f in results))
    for family in families:
        for (name, fam), table in results.items():
            if fam != family:
                continue
            share = 100 * violation_shares(table)  # (N, 3)
            z = rms_z(table)  # (N, 2)
            total = table.sum(axis=0)
            pooled = 100 * total[1:4] / max(total[0], 1)
            lines.append(
                f"| {family} | {name} | {share[0, 1]:.1f} / {share[4, 1]:.1f} / {share[9, 1]:.1f} "
                f"| {share[:, 1].min():.1f}–{share[:, 1].max():.1f} | {pooled[0]:.1f} / {pooled[2]:.1f} "
                f"| {z[0, 1]:.2f} / {z[4, 1]:.2f} / {z[9, 1]:.2f} | {z[4, 0]:.2f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m experiments.gp_ablation", description=__doc__.split("\n\n")[0]
    )
    p.add_argument(
        "--corpus", type=Path, required=True,
        help="the held-out corpus .npz (recorded here first if missing: HELD_OUT_SEED, --episodes per family)",
    )  # fmt: skip
    p.add_argument(
        "--episodes", type=positive_int, default=12, help="episodes per family when recording (default 12)"
    )
    p.add_argument("--variants", default="", help="comma-separated subset of the variants")
    p.add_argument("--readme", type=Path, default=None, help="also write the README's marked region")
    args = p.parse_args(argv)
    from experiments.readme import region_problem, write_region

    problem = None if args.readme is None else region_problem(args.readme, REGION)
    if problem:
        p.error(problem)
    chosen = [v for v in args.variants.split(",") if v]
    unknown = sorted(set(chosen) - set(variants()))
    if unknown:
        p.error(f"--variants: unknown {', '.join(unknown)}; choose from {', '.join(variants())}")
    if not args.corpus.exists():
        from experiments.benchmark.families import episode_seeds

        recorded = record_corpus(HELD_OUT_FAMILIES, lambda f: episode_seeds(HELD_OUT_SEED, f, args.episodes))
        args.corpus.parent.mkdir(parents=True, exist_ok=True)
        save_corpus(args.corpus, recorded)
    corpus = load_corpus(args.corpus)
    table = markdown(ablation(corpus, chosen))
    print(table)
    if args.readme is not None:
        write_region(args.readme, REGION, table)
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.gp_ablation"))
