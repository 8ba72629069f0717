"""A corpus of recorded closed-loop episodes for fitting and replaying the GP opponent model.

:func:`record_corpus` runs an agent (default ``gp_smpc``) on families and seeds and keeps, per
control step and per opponent (one :class:`RecordedEpisode` each, :func:`record_opponents`), what
its TV predictor was given (the EV state and TV estimate it observed, the EV
plan it predicted along, the extra variance of the state estimate that the agent added) and the
TRUE TV states. From a corpus:

* :func:`transitions` gives the GP's training pairs (features, residual targets) of every
  episode, for fitting hyperparameters offline by marginal likelihood (:mod:`experiments.gp_fit`);
* :func:`replay` feeds any :class:`~agents.smpc.predictors.TVPredictor` the recorded stream and
  returns its per-step predictions, to measure calibration open-loop in seconds instead of
  re-running the closed loop (the final numbers come from closed-loop benchmark runs).

Open-loop replay is exact for the predictor but not for the loop: a different prediction would
have made the EV drive differently. It is a development tool; the README's calibration tables
come from closed-loop runs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.smpc.agent import SMPCAgent
from agents.smpc.predictors import TVPrediction, TVPredictor


@dataclass
class RecordedEpisode:
    """One episode's predictor inputs and true TV states (arrays over control steps ``t``)."""

    family: str
    seed: int
    ev: np.ndarray
    """``(T, 4)`` the EV state observed at step t."""
    tv_estimate: np.ndarray
    """``(T, 4)`` the TV estimate the predictor observed and predicted from."""
    ev_plan: np.ndarray
    """``(T, N, 4)`` the EV states the predictor's inputs used along the horizon."""
    extra_var: np.ndarray
    """``(T, N+1, 4)`` variance the agent added to the prediction (the state estimate's)."""
    tv_true: np.ndarray
    """``(T+1, 4)`` true TV states after 0..T steps."""
    gp_hyperparameters: Any = None
    opponent: int = 0
    """Which opponent of the episode (several opponents: one recorded episode each)."""


class _RecordingPredictor(TVPredictor):
    """Wraps the agent's predictor and keeps its inputs (the agent never notices)."""

    def __init__(self, inner: TVPredictor) -> None:
        super().__init__(inner.dt, inner.horizon)
        self.inner = inner
        self.ev: list[np.ndarray] = []
        self.tv: list[np.ndarray] = []
        self.plans: list[np.ndarray] = []
        self.pred_var: list[np.ndarray] = []

    def __getattr__(self, name: str) -> Any:  # gp, timings, ...
        return getattr(self.inner, name)

    def reset(self, rng: np.random.Generator) -> None:
        self.inner.reset(rng)

    def set_estimate_error(self, var: np.ndarray) -> None:
        self.inner.set_estimate_error(var)

    def observe(self, ev_state: np.ndarray, tv_state: np.ndarray) -> None:
        self.ev.append(np.array(ev_state, dtype=float))
        self.tv.append(np.array(tv_state, dtype=float))
        self.inner.observe(ev_state, tv_state)

    def predict(self, tv_state: np.ndarray, ev_plan: np.ndarray) -> TVPrediction:
        self.plans.append(np.array(ev_plan, dtype=float))
        prediction = self.inner.predict(tv_state, ev_plan)
        self.pred_var.append(prediction.var.copy())
        self.timings = self.inner.timings
        return prediction


def record_episode(family: str, seed: int, agent_name: str = "gp_smpc", **options: Any) -> RecordedEpisode:
    """Run one closed-loop episode and record the (first) predictor's stream (see the module doc)."""
    return record_opponents(family, seed, agent_name, **options)[0]


def record_opponents(
    family: str, seed: int, agent_name: str = "gp_smpc", **options: Any
) -> list[RecordedEpisode]:
    """Run one closed-loop episode and record every opponent's predictor stream, in opponent order
    (one :class:`RecordedEpisode` each, ``opponent`` its index; one opponent: one entry)."""
    import agents
    from agents.episode import run_episode
    from experiments.benchmark.families import get_family

    env = get_family(family).make_env()
    try:
        agent = agents.make(agent_name, env, **options)
        if not isinstance(agent, SMPCAgent):
            raise TypeError(f"{agent_name!r} has no TV predictor to record (an MPC agent is needed)")
        # The agent builds its predictors once per env spec (a circuit family draws the track per
        # episode): reset to the episode first, so the recorders put in their place stay for it.
        env.reset(seed=seed)
        agent.reset(seed)
        models = agent.opponent_models
        recorders = [_RecordingPredictor(model.predictor) for model in models]
        for model, rec in zip(models, recorders, strict=True):
            model.predictor = rec
        diag_var: list[np.ndarray] = []
        episode = run_episode(
            env, agent, seed, callback=lambda step: diag_var.append(_tv_vars(step.diagnostics))
        )
        if any(model.predictor is not rec for model, rec in zip(models, recorders, strict=True)):
            raise RuntimeError("the agent rebuilt its predictors during the episode; nothing was recorded")
        truth = episode.opponent_states if episode.opponent_states is not None else episode.tv_states[:, None]
        variances = np.array(diag_var)  # (T, K, N+1, 4)
        return [
            RecordedEpisode(
                family=family,
                seed=int(seed),
                ev=np.array(rec.ev),
                tv_estimate=np.array(rec.tv),
                ev_plan=np.array(rec.plans),
                extra_var=variances[:, i] - np.array(rec.pred_var),
                tv_true=np.asarray(truth[:, i], dtype=float),
                opponent=i,
            )  # fmt: skip
            for i, rec in enumerate(recorders)
        ]
    finally:
        env.close()


def _tv_vars(diagnostics: Any) -> np.ndarray:
    """``(K, N+1, 4)`` every opponent's variance the agent used (one opponent: ``tv_var``)."""
    several = getattr(diagnostics, "opponent_vars", None)
    if several is not None:
        return np.asarray(several, dtype=float)
    return np.asarray(diagnostics.tv_var, dtype=float)[None]


def record_corpus(
    families: Sequence[str], seeds: Iterable[int] | Callable[[str], Iterable[int]], agent_name: str = "gp_smpc",
    **options: Any,
) -> list[RecordedEpisode]:  # fmt: skip
    """Record every ``(family, seed)``, every opponent of it; ``seeds`` may depend on the family."""
    out = []
    for family in families:
        for seed in seeds(family) if callable(seeds) else seeds:
            out.extend(record_opponents(family, int(seed), agent_name, **options))
    return out


def save_corpus(path: Path, corpus: Sequence[RecordedEpisode]) -> None:
    """One ``.npz`` with the episodes' arrays (``e{i}_<field>``) and their family/seed."""
    arrays: dict[str, np.ndarray] = {
        "families": np.array([e.family for e in corpus]),
        "seeds": np.array([e.seed for e in corpus]),
        "opponents": np.array([e.opponent for e in corpus]),
    }
    for i, e in enumerate(corpus):
        for name in ("ev", "tv_estimate", "ev_plan", "extra_var", "tv_true"):
            arrays[f"e{i}_{name}"] = getattr(e, name)
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


def load_corpus(path: Path) -> list[RecordedEpisode]:
    with np.load(path) as data:
        opponents = data["opponents"] if "opponents" in data else np.zeros(len(data["seeds"]), dtype=int)
        return [
            RecordedEpisode(
                family=str(f),
                seed=int(s),
                opponent=int(opponents[i]),
                **{
                    name: data[f"e{i}_{name}"]
                    for name in ("ev", "tv_estimate", "ev_plan", "extra_var", "tv_true")
                },
            )  # fmt: skip
            for i, (f, s) in enumerate(zip(data["families"], data["seeds"], strict=True))
        ]


def replay(
    predictor: TVPredictor, episode: RecordedEpisode, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predictions of ``predictor`` along a recorded episode.

    Returns ``(mean (T, N+1, 4), var (T, N+1, 4), gp_size (T,))``; ``var`` includes the
    recorded state-estimate variance.
    """
    predictor.reset(np.random.default_rng(seed))
    means, variances, sizes = [], [], []
    for t in range(len(episode.ev)):
        predictor.observe(episode.ev[t], episode.tv_estimate[t])
        prediction = predictor.predict(episode.tv_estimate[t], episode.ev_plan[t])
        means.append(prediction.mean)
        variances.append(prediction.var + episode.extra_var[t])
        gp = getattr(predictor, "gp", None)
        sizes.append(0 if gp is None else gp.n)
    return np.array(means), np.array(variances), np.array(sizes)
