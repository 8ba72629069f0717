"""Fit the GP opponent model's hyperparameters offline and ship them.

``python -m experiments.gp_fit [--episodes 15] [--out agents/models/gp_hyperparameters.json]``

1. Record a corpus (:mod:`experiments.gp_corpus`): ``gp_smpc`` in closed loop on the *training*
   families and seeds (benchmark seed :data:`TRAINING_SEED` = 1; the benchmark's default seed 0
   and the calibration study's 2026 give other episodes, so nothing reported is fitted on).
2. From each episode, the GP's training pairs (features, residual targets of the
   constant-velocity prior) computed as the agent computes them.
3. Fit the tied SE-ARD model by the summed per-episode marginal likelihood
   (:func:`agents.gp.hyperparams.fit_shared_hyperparameters`; every episode is a fresh GP, as
   online), in two stages:

   * the shared lengthscales and noise ratio on the *lateral* outputs ``(dy, dvy)``. The
     training opponents hold their speed exactly (their longitudinal residuals are 0 to
     rounding), so the longitudinal outputs carry no information about the kernel's shape and
     would only pull the shared lengthscales to their bounds;
   * then the velocity outputs' signal variances in closed form
     (:func:`~agents.gp.hyperparams.signal_variance_mle`), floored at the lower edge of the
     bounds around the hand-set prior (``sf2_0 / signal_factor``): data from opponents that
     never change speed cannot show that one might, and the floor keeps that possibility in the
     prediction (a deliberate, documented over-width in ``x``). The position outputs' follow:
     the residual is ``B u``, so ``sf2_dx = (dt/2)^2 sf2_dvx`` (and alike in ``y``), which makes
     the paired draws of :class:`~agents.smpc.predictors.GPPredictor` exact.

   The bounds are wide (``WIDE_BOUNDS``): a corpus of thousands of points can move the
   parameters far from the hand-set values; online refits keep the default, narrow bounds
   around the *shipped* values.
4. Write the hyperparameters with the fit's metadata (families, seeds, counts, objective,
   version, date): :mod:`agents.gp.shipped` loads them as ``gp_smpc``'s default.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.gp_corpus import RecordedEpisode, load_corpus, record_corpus, save_corpus
from experiments.usage import as_usage_error, positive_int

TRAINING_FAMILIES = ("blocking", "multi_blocker", "late_blocker", "weaver", "passive")
"""Noise-free families only: under sensor noise the targets carry the state estimate's error,
which the agent adds to the GP's noise itself (``TVPredictor.set_estimate_error``)."""
TRAINING_SEED = 1


def training_datasets(
    corpus: Sequence[RecordedEpisode], dt: float = 0.2
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per episode, the GP's ``(X, Y)`` exactly as :class:`~agents.smpc.predictors.GPPredictor` builds them."""
    from agents.gp import prior_mean as make_prior
    from agents.gp import training_pair

    prior = make_prior("constant_velocity", dt)
    out = []
    for e in corpus:
        X, Y = training_pair(e.ev[:-1], e.tv_estimate[:-1], e.tv_estimate[1:], prior)
        out.append((X, Y))
    return out


def fit(corpus: Sequence[RecordedEpisode], dt: float = 0.2) -> tuple[Any, dict[str, Any]]:
    """The two-stage fit of the module doc; returns ``(hyperparameters, fit metadata)``."""
    from agents.gp import GPHyperparameters
    from agents.gp.hyperparams import FitBounds, fit_shared_hyperparameters, signal_variance_mle

    datasets = training_datasets(corpus, dt)
    prior = GPHyperparameters()
    wide = FitBounds(
        ell_factor=100.0, signal_factor=1e4, noise_factor=1e6,
        ell_prior_std=3.0, signal_prior_std=5.0, noise_prior_std=5.0,
    )  # fmt: skip
    lateral = [(X, Y[:, [2, 3, 2, 3]]) for X, Y in datasets]
    t0 = time.perf_counter()
    shape, nll = fit_shared_hyperparameters(lateral, prior, bounds=wide)
    ratio = float(shape.noise_var[0] / shape.signal_var[0])
    floor = prior.signal_var / FitBounds().signal_factor
    mle = signal_variance_mle(datasets, shape)
    # The residual of the constant-velocity prior is B u: dx = dt/2 dvx and dy = dt/2 dvy exactly,
    # so the position outputs' variances follow from the velocity outputs' (which paired draws need).
    velocity = np.maximum(mle[[1, 3]], floor[[1, 3]])
    signal_var = np.repeat(velocity, 2) * np.tile([(dt / 2) ** 2, 1.0], 2)
    fitted = GPHyperparameters(
        lengthscales=shape.lengthscales, signal_var=signal_var, noise_var=ratio * signal_var
    )
    meta = {
        "lateral_nll_per_point": nll,
        "signal_var_mle": mle.tolist(),
        "signal_var_floor": floor.tolist(),
        "floored_velocity_outputs": [int(i) for i in (1, 3) if mle[i] < floor[i]],
        "fit_seconds": round(time.perf_counter() - t0, 1),
    }
    return fitted, meta


def main(argv: list[str] | None = None) -> int:
    from agents.gp import GPHyperparameters
    from agents.gp.features import FEATURE_NAMES, OUTPUT_NAMES
    from agents.gp.shipped import SHIPPED_PATH, hyperparameters_to_dict
    from experiments.benchmark.families import episode_seeds
    from gp_overtake_env import __version__

    p = argparse.ArgumentParser(prog="python -m experiments.gp_fit", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--episodes", type=positive_int, default=15, help="training episodes per family (default 15)"
    )
    p.add_argument("--families", default=",".join(TRAINING_FAMILIES))
    p.add_argument("--seed", type=int, default=TRAINING_SEED, help="benchmark seed of the training episodes")
    p.add_argument("--corpus", type=Path, default=None, help="reuse (or write, if missing) this corpus .npz")
    p.add_argument("--out", type=Path, default=SHIPPED_PATH)
    args = p.parse_args(argv)
    families = [f for f in args.families.split(",") if f]
    if args.corpus is not None and args.corpus.exists():
        corpus = load_corpus(args.corpus)
    else:
        # Recorded with the hand-set hyperparameters, so the corpus does not depend on the file it makes.
        corpus = record_corpus(
            families,
            lambda f: episode_seeds(args.seed, f, args.episodes),
            hyperparameters=GPHyperparameters(),
        )
        if args.corpus is not None:
            save_corpus(args.corpus, corpus)
    hyperparameters, meta = fit(corpus)
    card = {
        "hyperparameters": hyperparameters_to_dict(hyperparameters),
        "features": list(FEATURE_NAMES),
        "outputs": list(OUTPUT_NAMES),
        "prior_mean": "constant_velocity",
        "training": {
            "agent": "gp_smpc with the hand-set hyperparameters",
            "families": sorted({e.family for e in corpus}),
            "benchmark_seed": args.seed,
            "episodes": len(corpus),
            "episode_seeds": {
                f: [e.seed for e in corpus if e.family == f] for f in sorted({e.family for e in corpus})
            },
            "points": int(sum(len(e.ev) - 1 for e in corpus)),
        },
        "fit": meta,
        "version": __version__,
        "date": datetime.date.today().isoformat(),
        "command": " ".join(["python -m experiments.gp_fit", *(sys.argv[1:] if argv is None else argv)]),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(card, indent=1) + "\n")
    h = hyperparameters
    print(f"wrote {args.out}: lengthscales {np.round(h.lengthscales[0], 3).tolist()}")
    print(
        f"  signal std {np.sqrt(h.signal_var).round(5).tolist()}  noise ratio {h.noise_var[0] / h.signal_var[0]:.3g}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(as_usage_error(main, "python -m experiments.gp_fit"))
