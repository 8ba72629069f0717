"""Benchmark of the GP core (agents.gp): add, predict, trajectory sampling, hyperparameter fit.

One thread everywhere: BLAS/OpenMP and torch are limited with
:func:`agents.threads.limit_threads` for the whole run. Each case reports the median and the 95th percentile over
many repetitions. Modes: ``shared`` = the default hyperparameters (same lengthscales and
noise ratio for all 4 outputs -> one Cholesky factor), ``per-output`` = distinct ones
(4 factors), as after an untied hyperparameter fit.

    .venv/bin/python scripts/bench_gp.py            # full table (slow: the naive sampler)
    .venv/bin/python scripts/bench_gp.py --quick    # fewer repetitions
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import numpy as np
import torch

from agents.gp import (
    GPHyperparameters,
    OnlineGP,
    fit_hyperparameters,
    gp_features,
    prior_mean,
    sample_tv_trajectories,
)
from agents.threads import limit_threads

MODES = ("shared", "per-output")
DT, N = 0.2, 10


def transitions(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """n GP points from a blocking-like TV (the paper's double integrator) and a weaving EV."""
    rng = np.random.default_rng(seed)
    prior = prior_mean("constant_velocity", DT)
    tv, ev = np.array([25.0, 58.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 60.0])
    X, Y = [], []
    for i in range(n):
        ux = np.clip(-0.55 * (tv[1] - 58.0) + 0.5 * np.sin(i / 4), -15, 10)
        uy = np.clip(-0.63 * (tv[2] - 3.0 * np.sin(i / 9)) - 1.15 * tv[3], -0.4, 0.4)
        nxt = tv + np.array([DT * tv[1] + 0.02 * ux, DT * ux, DT * tv[3] + 0.02 * uy, DT * uy])
        X.append(gp_features(ev, tv))
        Y.append(nxt - tv - prior(ev, tv))
        ev = ev + np.array([DT * ev[3], 0.05 * np.sin(i / 5) + 0.01 * rng.standard_normal(), 0.0, 0.0])
        ev[2] = 0.02 * np.sin(i / 5)
        tv = nxt
    return np.array(X), np.array(Y), ev, tv


def hyperparameters(mode: str) -> GPHyperparameters:
    if mode == "shared":
        return GPHyperparameters()
    base = np.array([20.0, 2.0, 0.2, 10.0, 10.0, 2.0, 1.0])
    sf = np.array([0.02, 0.1, 0.02, 0.08])
    return GPHyperparameters(
        lengthscales=np.stack([base * f for f in (1.0, 0.7, 1.3, 0.9)]),
        signal_var=sf**2,
        noise_var=(np.array([1e-3, 2e-3, 5e-4, 1e-3]) * sf) ** 2,
    )


def timeit(fn: Callable[[], object], reps: int, warmup: int = 2) -> tuple[float, float]:
    """(median, p95) wall time in ms."""
    for _ in range(warmup):
        fn()
    ts = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts) * 1e3), float(np.percentile(ts, 95) * 1e3)


def bench_case(mode: str, n: int, M: int, reps: int, naive_reps: int, rows: list[tuple]) -> None:
    h = hyperparameters(mode)
    X, Y, ev, tv = transitions(n + 400, seed=n)
    gp = OnlineGP(h, capacity=n)
    for x, y in zip(X[:n], Y[:n], strict=True):
        gp.add(x, y)
    stream = iter(zip(X[n:], Y[n:], strict=True))

    def add() -> None:  # at capacity: includes the FIFO eviction
        nonlocal stream
        try:
            x, y = next(stream)
        except StopIteration:
            stream = iter(zip(X[n:], Y[n:], strict=True))
            x, y = next(stream)
        gp.add(x, y)

    rows.append((mode, n, M, "add (evict+append)", *timeit(add, min(reps * 2, 400))))
    gp2 = OnlineGP(h, capacity=n)  # fixed data for the rest
    for x, y in zip(X[:n], Y[:n], strict=True):
        gp2.add(x, y)
    Xq = X[n - M : n] + 0.1
    rows.append((mode, n, M, f"predict {M} points", *timeit(lambda: gp2.predict(Xq), reps)))
    plan = np.array([ev + np.array([DT * ev[3] * (k + 1), 0.1 * (k + 1), 0.01, 0.0]) for k in range(N)])
    eps = np.random.default_rng(1).standard_normal((N, M, 4))
    prior = prior_mean("constant_velocity", DT)
    batched = timeit(lambda: sample_tv_trajectories(gp2, tv, plan, eps, prior), reps)
    rows.append((mode, n, M, "sample batched (exact)", *batched))
    rng = np.random.default_rng(2)
    for F in (256, 512):

        def pathwise(features: int = F) -> object:
            return sample_tv_trajectories(
                gp2, tv, plan, eps, prior, method="pathwise", rng=rng, n_features=features
            )

        rows.append((mode, n, M, f"sample pathwise F={F}", *timeit(pathwise, max(reps // 2, 5))))
    a = sample_tv_trajectories(gp2, tv, plan, eps, prior, method="naive")
    b = sample_tv_trajectories(gp2, tv, plan, eps, prior, method="batched")
    naive_reps = 1 if n >= 500 else naive_reps  # the naive sampler is slowest at n = 500
    naive = timeit(
        lambda: sample_tv_trajectories(gp2, tv, plan, eps, prior, method="naive"), naive_reps, warmup=0
    )
    rows.append((mode, n, M, f"sample naive  [|naive-batched|max={np.abs(a - b).max():.1e}]", *naive))
    rows.append((mode, n, M, "  -> naive / batched (median)", naive[0] / batched[0], float("nan")))


def bench_fit(rows: list[tuple], reps: int) -> None:
    X, Y, _, _ = transitions(200)
    init = GPHyperparameters()
    fit_hyperparameters(X, Y, init, iters=5)  # torch / autograd warm-up (the first call is slow)
    fit_hyperparameters(X, Y, init, iters=5, tie_outputs=True)
    for tie in (True, False):
        for iters in (10, 30):
            name = f"fit {'tied' if tie else 'per-output'} L-BFGS iters={iters}"

            def fit(t: bool = tie, i: int = iters) -> object:
                return fit_hyperparameters(X, Y, init, iters=i, tie_outputs=t)

            rows.append(("fit", 200, "-", name, *timeit(fit, reps, 1)))


def cpu_name() -> str:
    """``platform.processor()``, which is empty on many Linux systems; then /proc/cpuinfo."""
    name = platform.processor()
    if not name or name in ("x86_64", "aarch64"):
        try:
            with open("/proc/cpuinfo") as f:
                name = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), name)
        except OSError:
            pass
    return name or "?"


def _modes(text: str) -> list[str]:
    """``--modes``: comma-separated, each of :data:`MODES` (argparse reports anything else)."""
    modes = [m for m in text.split(",") if m]
    unknown = [m for m in modes if m not in MODES]
    if not modes or unknown:
        raise argparse.ArgumentTypeError(f"choose from {', '.join(MODES)}, got {text!r}")
    return modes


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument(
        "--modes", type=_modes, default=["shared", "per-output"], help="comma-separated: shared, per-output"
    )
    args = ap.parse_args(argv)
    with limit_threads(1):
        run(args)


def run(args: argparse.Namespace) -> None:
    reps, naive_reps, fit_reps = (30, 1, 3) if args.quick else (200, 3, 10)
    print(
        f"machine: processor={platform.processor()!r} ({cpu_name()}) cpu_count={os.cpu_count()} "
        f"platform={platform.platform()} python={platform.python_version()}"
    )
    print(
        f"numpy {np.__version__}, torch {torch.__version__}; threads: torch={torch.get_num_threads()}, "
        "BLAS/OpenMP limited to 1 (threadpoolctl)"
    )
    print(f"N={N} steps, dt={DT}; times in ms (median, p95)\n")
    rows: list[tuple] = []
    for mode in args.modes:
        for n, M in ((50, 20), (200, 50), (500, 50)):
            bench_case(mode, n, M, reps, naive_reps, rows)
    bench_fit(rows, fit_reps)
    print(f"| {'mode':10} | {'n':>4} | {'M':>3} | {'case':55} | {'median':>9} | {'p95':>9} |")
    print(f"|{'-' * 12}|{'-' * 6}|{'-' * 5}|{'-' * 57}|{'-' * 11}|{'-' * 11}|")
    for mode, n, M, case, med, p95 in rows:
        if case.startswith("  ->"):
            print(f"| {mode:10} | {n:>4} | {M:>3} | {case:55} | {med:>8.0f}x | {'':>9} |")
        else:
            print(f"| {mode:10} | {n:>4} | {M!s:>3} | {case:55} | {med:>9.3f} | {p95:>9.3f} |")


if __name__ == "__main__":
    main()
