"""One episode of one agent in one family -> an :class:`EpisodeRecord` (JSON-able).

:func:`record_episode` runs the episode with :func:`agents.episode.run_episode` (the one closed
loop) and measures, on the *true* states of ``info``:

* ``outcome``: ``collision``, ``off_road``, ``overtaken`` (the first that comes up ends the
  episode; in that priority when several come up at the same step), ``timeout`` (truncated by
  the step limit) or ``error`` (the agent or the env raised; ``error`` holds
  ``"ExceptionType: message"``);
* ``time_to_overtake`` [s]: ``steps * dt`` at the overtaking step (None unless overtaken);
* ``min_clearance`` [m]: the least body distance (:func:`gp_overtake_env.geometry.rectangle_clearance`,
  0 on overlap) over the initial state and the state after every step, with the poses of
  :func:`~gp_overtake_env.geometry.ev_pose` and :func:`~gp_overtake_env.geometry.tv_pose`; 0 on
  a collision (the env may detect one between two steps);
* ``fallbacks`` / ``qp_failures``: from ``agent.diagnostics.counters`` at the last step (episode
  totals; ``fallbacks`` sums every counter whose name starts with ``fallback``); 0 without;
* ``mean_abs_da`` / ``mean_abs_ddelta``: mean ``|u_t - u_{t-1}|`` per step of the applied input,
  with ``u_{-1} = 0`` (the env's and the MPC's convention);
* ``mean_speed``: mean EV speed over the states after every step;
* ``act_ms_median`` / ``act_ms_p95``: wall time of ``agent.act`` (``time.perf_counter``);
  ``gp_ms_median`` (``timings_ms["gp_update"] + ["sampling"]``) and ``qp_ms_median``
  (``timings_ms["qp"]``) when the agent reports them, else None;
* ``coverage``: for agents whose diagnostics carry ``tv_mean``/``tv_var`` ``(N+1, 4)`` and ``eta``:
  for the prediction made at step ``t`` and each horizon step ``k = 1..N`` with ``t + k`` still
  in the episode, whether the TRUE TV position at ``t + k`` lies in the predicted ellipse
  ``(x - x̄_k)² / σx_k² + (y - ȳ_k)² / σy_k² <= eta`` (``eta = chi2.ppf(beta, 2)``: probability
  ``beta`` under the Gaussian prediction). Entries with ``σx_k = 0`` or ``σy_k = 0`` are skipped
  (a deterministic prediction has no region). ``coverage[k-1] = [covered, total]``; None for
  agents without such predictions. Predictions whose horizon runs past the episode's end are
  censored (only the steps within it count). All steps count, at the agent's own ``beta``.
  Several opponents: every opponent's prediction (``opponent_means`` / ``opponent_vars``) against
  its own true path, the counts summed; a rough stand-in (``opponent_rough``: an opponent that
  could not constrain the plan) is left out;
* ``calibration``: the SPEC §8 calibration table (:mod:`experiments.benchmark.calibration`):
  per ``k = 1..N`` ``[n, out_0.9, out_0.95, out_0.99, sum z_x², sum z_y²]`` over the steps whose
  GP holds >= 20 points (an agent whose ``gp_size`` is 0 at every step has no GP: all its steps
  count) — the share outside the ``β``-ellipse for ``β`` in 0.9, 0.95, 0.99 and the per-axis
  RMS of ``z = (true - μ) / σ``; several opponents pooled as for ``coverage``. None exactly when
  ``coverage`` is None;
* ``calibration_ahead``: the same table over the predictions made while their opponent was still
  ahead of the EV (not passed: ``s - x < veh_length``), the opponents a plan must still clear. With
  one opponent it equals ``calibration`` (the episode ends when the TV is passed); in traffic the
  passed opponents, braking behind the EV to keep their distance to it, are most of the difference;
* ``collision_rows``: ``soft`` or ``hard``, the agent's ``soft_collision`` option (MPC agents);
  None for agents without collision rows.

Env and agent are cached per process (key: agent name, options, family): a worker builds each
once and only resets it per episode. An agent that raised is dropped from the cache.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal, get_args

import gymnasium as gym
import numpy as np

from agents.base import Agent, Diagnostics
from agents.episode import Episode, Step, run_episode
from experiments.benchmark.calibration import CALIBRATION_BETAS, calibration_counts, pool_tables, squared_z
from experiments.benchmark.families import Family, get_family
from gp_overtake_env.geometry import ev_pose, rectangle_clearance, tv_pose

RecordOutcome = Literal["overtaken", "collision", "off_road", "timeout", "error"]
"""An episode's :data:`agents.episode.Outcome`, or ``error``."""
OUTCOMES: tuple[RecordOutcome, ...] = get_args(RecordOutcome)
TIMING_FIELDS = ("act_ms_median", "act_ms_p95", "gp_ms_median", "qp_ms_median", "wall_s")
"""Fields that measure wall time: they differ between runs; everything else is reproducible."""

Prediction = tuple[np.ndarray, np.ndarray, float]
"""``(mean (N+1, 2), std (N+1, 2), eta)`` of a predicted TV position."""


@dataclass
class EpisodeRecord:
    """What one episode did (see the module doc for the definitions)."""

    agent: str
    """Label of the agent (its registered name unless two entries share it)."""
    family: str
    seed: int
    outcome: RecordOutcome
    steps: int = 0
    time_to_overtake: float | None = None
    min_clearance: float | None = None
    fallbacks: int = 0
    act_ms_median: float | None = None
    act_ms_p95: float | None = None
    qp_failures: int = 0
    mean_abs_da: float | None = None
    mean_abs_ddelta: float | None = None
    gp_ms_median: float | None = None
    qp_ms_median: float | None = None
    beta: float | None = None
    coverage: list[list[int]] | None = None
    """Per horizon step ``k = 1..N``: ``[covered, total]``."""
    total_reward: float = 0.0
    mean_speed: float | None = None
    wall_s: float | None = None
    agent_name: str = ""
    """The registered agent name (``agent`` is the label)."""
    agent_options: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    max_slack: float | None = None
    """Largest collision-row slack of any solved QP in the episode [m]; None for agents without one."""
    near_miss: bool = False
    """The true bodies came closer than :data:`NEAR_MISS_CLEARANCE` without a collision."""
    planned_violation: bool = False
    """Some solved QP needed more than :data:`PLANNED_VIOLATION_SLACK` of collision-row slack:
    the controller planned through its own safety rectangle (soft rows must not hide it)."""
    calibration: list[list[float]] | None = None
    """Per horizon step ``k = 1..N``: ``[n, out_0.9, out_0.95, out_0.99, sum_zx2, sum_zy2]``
    (:func:`~experiments.benchmark.calibration.calibration_counts`; counts as integers)."""
    calibration_ahead: list[list[float]] | None = None
    """``calibration`` over the predictions made while the opponent was not yet passed (module doc)."""
    collision_rows: str | None = None
    """``soft`` / ``hard`` (the ``soft_collision`` option), None for an agent without collision rows."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EpisodeRecord:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def comparable(self) -> dict[str, Any]:
        """The record without its timing fields (what must be identical between runs)."""
        return {k: v for k, v in self.to_dict().items() if k not in TIMING_FIELDS}


NEAR_MISS_CLEARANCE = 0.25
"""[m] A near miss: true body clearance below half the controller's ``eps_safe`` (0.5 m)."""
PLANNED_VIOLATION_SLACK = 0.05
"""[m] A planned violation: a solved QP used more collision-row slack than this."""

RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EpisodeRecord))
"""The record's field names, in order (the CSV columns; the order of the former hand-written list)."""


def options_key(options: Mapping[str, Any] | None) -> str:
    """A canonical string of an options mapping (cache key, labels)."""
    return json.dumps(dict(options or {}), sort_keys=True, default=repr)


# --- per-process cache -------------------------------------------------------------------
_CACHE: dict[tuple[str, str, str], tuple[gym.Env, Agent]] = {}


def _cached(agent_name: str, options: Mapping[str, Any], family: Family) -> tuple[gym.Env, Agent]:
    import agents

    key = (agent_name, options_key(options), family.key())
    if key not in _CACHE:
        env = family.make_env()
        try:
            agent = agents.make(agent_name, env, **dict(options))
        except BaseException:
            env.close()
            raise
        _CACHE[key] = (env, agent)
    return _CACHE[key]


def _drop(agent_name: str, options: Mapping[str, Any], family: Family) -> None:
    entry = _CACHE.pop((agent_name, options_key(options), family.key()), None)
    if entry is not None:
        with contextlib.suppress(Exception):  # closing a broken env
            entry[0].close()


def clear_cache() -> None:
    """Close and forget every cached env and agent of this process."""
    for key in list(_CACHE):
        env, _ = _CACHE.pop(key)
        with contextlib.suppress(Exception):  # closing a broken env
            env.close()


# --- diagnostics access ------------------------------------------------------------------
def _field(diag: Diagnostics | Mapping[str, Any] | None, name: str) -> Any:
    if diag is None:
        return None
    if isinstance(diag, Mapping):
        return diag.get(name)
    return getattr(diag, name, None)


def _prediction(diag: Diagnostics | Mapping[str, Any] | None) -> Prediction | None:
    """``(mean (N+1, 2), std (N+1, 2), eta)`` of the TV position, if the agent predicts one (not for a
    rough stand-in, ``tv_rough``: the opponent could not constrain the plan)."""
    mean, var, eta = _field(diag, "tv_mean"), _field(diag, "tv_var"), _field(diag, "eta")
    if mean is None or var is None or eta is None or _field(diag, "tv_rough"):
        return None
    mean, var = np.asarray(mean, dtype=float), np.asarray(var, dtype=float)
    if mean.ndim != 2 or mean.shape[1] != 4 or var.shape != mean.shape or len(mean) < 2:
        return None
    return mean[:, [0, 2]].copy(), np.sqrt(np.maximum(var[:, [0, 2]], 0.0)), float(eta)


def _opponent_predictions(diag: Diagnostics | Mapping[str, Any] | None) -> list[Prediction | None]:
    """Every opponent's :func:`_prediction`, in opponent order (several opponents: the agent's
    ``opponent_means`` / ``opponent_vars``); otherwise the one of ``tv_mean``."""
    means, variances = _field(diag, "opponent_means"), _field(diag, "opponent_vars")
    if means is None or variances is None:
        return [_prediction(diag)]
    rough = tuple(_field(diag, "opponent_rough") or ())
    eta = _field(diag, "eta")
    return [
        _prediction({"tv_mean": mean, "tv_var": var, "eta": eta, "tv_rough": i < len(rough) and rough[i]})
        for i, (mean, var) in enumerate(zip(means, variances, strict=True))
    ]


def stack_predictions(
    predictions: list[Prediction | None],
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(means (T, N+1, 2), stds (T, N+1, 2), etas (T,))`` of the per-step predictions, NaN where a
    step has none (or a shorter horizon); None if no step has one."""
    horizon = max((len(p[0]) - 1 for p in predictions if p is not None), default=0)
    if horizon == 0:
        return None
    shape = (len(predictions), horizon + 1, 2)
    means, stds, etas = np.full(shape, np.nan), np.full(shape, np.nan), np.full(len(predictions), np.nan)
    for t, pred in enumerate(predictions):
        if pred is not None:
            mean, std, eta = pred
            means[t, : len(mean)], stds[t, : len(std)], etas[t] = mean, std, eta
    return means, stds, etas


def coverage_counts(predictions: list[Prediction | None], tv_true: np.ndarray) -> list[list[int]] | None:
    """Per-horizon-step ``[covered, total]`` of the predictions made at steps ``t = 0..T-1``.

    ``predictions[t]`` is ``(mean, std, eta)`` of the TV position ``(x, y)`` at ``t + 0..N`` (or
    None); ``tv_true[j]`` the true TV state after ``j`` steps. See the module doc.
    """
    stacked = stack_predictions(predictions)
    if stacked is None:
        return None
    means, stds, etas = stacked
    valid, zx2, zy2 = squared_z(means, stds, np.asarray(tv_true, dtype=float)[:, [0, 2]])
    inside = valid & (zx2 + zy2 <= etas[:, None])
    counts = np.column_stack([inside.sum(axis=0), valid.sum(axis=0)]).astype(np.int64)
    if counts[:, 1].sum() == 0:
        return None
    return counts.tolist()


def calibration_record(
    predictions: list[Prediction | None], gp_sizes: list[int | None], tv_true: np.ndarray
) -> list[list[float]] | None:
    """The record's ``calibration`` table of one episode (see the module doc); None without predictions.

    ``gp_sizes[t]``: the agent's ``gp_size`` at step ``t`` (None: it reports none). An agent whose
    ``gp_size`` is 0 (or None) at every step has no GP: every step counts.
    """
    stacked = stack_predictions(predictions)
    if stacked is None:
        return None
    means, stds, _ = stacked
    sizes = np.array([0 if s is None else s for s in gp_sizes], dtype=float)
    table = calibration_counts(
        means, stds, np.asarray(tv_true, dtype=float)[:, [0, 2]], sizes if sizes.any() else None
    )
    return _as_record_table(table)


def _as_record_table(table: np.ndarray) -> list[list[float]]:
    """A calibration table as the record stores it: the counts as integers, the z sums as floats."""
    n_counts = 1 + len(CALIBRATION_BETAS)
    return [[*(int(v) for v in row[:n_counts]), *(float(v) for v in row[n_counts:])] for row in table]


def _gp_size(diag: Diagnostics | Mapping[str, Any] | None) -> int | None:
    size = _field(diag, "gp_size")
    if size is None:
        return None
    return int(np.min(size))  # several opponents: (K,); the least-informed GP decides


def _collision_rows(agent: Agent) -> str | None:
    """``soft`` / ``hard``: the agent's collision rows as its QP resolved them (``soft_collision``;
    None, the default, is hard), else its flat option; None if it has none."""
    from agents.base import flat_options

    resolved = getattr(getattr(agent, "qp", None), "soft_collision", None)
    if isinstance(resolved, bool):
        return "soft" if resolved else "hard"
    try:
        soft = flat_options(agent.options).get("soft_collision")
    except TypeError:  # options that are not a dataclass: no such option
        return None
    return None if soft is None else ("soft" if soft else "hard")


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


class StepLog:
    """The per-step diagnostics a record needs (a :func:`run_episode` callback)."""

    def __init__(self) -> None:
        self.max_slack: float | None = None
        self.gp_ms: list[float] = []
        self.qp_ms: list[float] = []
        self.predictions: list[list[Prediction | None]] = []
        """Per step, every opponent's prediction (:func:`_opponent_predictions`)."""
        self.gp_sizes: list[int | None] = []
        self.beta: float | None = None
        self.last: Diagnostics | None = None

    def __call__(self, step: Step) -> None:
        diag = step.diagnostics
        timings = _field(diag, "timings_ms") or {}
        if "gp_update" in timings or "sampling" in timings:
            self.gp_ms.append(float(timings.get("gp_update", 0.0)) + float(timings.get("sampling", 0.0)))
        if "qp" in timings:
            self.qp_ms.append(float(timings["qp"]))
        self.predictions.append(_opponent_predictions(diag))
        self.gp_sizes.append(_gp_size(diag))
        slack = _field(diag, "slack")
        if slack is not None and np.any(np.isfinite(slack)):  # NaN: the QP was not solved
            worst = float(np.nanmax(slack))
            self.max_slack = worst if self.max_slack is None else max(self.max_slack, worst)
        if self.beta is None and _field(diag, "beta") is not None:
            self.beta = float(_field(diag, "beta"))
        self.last = diag


def min_clearance(episode: Episode, length: float, width: float) -> float:
    """Least body clearance to any opponent over the episode's true states; 0 after a collision."""
    if episode.outcome == "collision":
        return 0.0  # also when the env found the overlap between two steps (swept test)
    opponents = episode.opponent_states
    if opponents is None:
        opponents = episode.tv_states[:, None, :]
    return min(
        rectangle_clearance(ev_pose(ev), tv_pose(tv), length, width)
        for ev, tvs in zip(episode.ev_states, opponents, strict=True)
        for tv in tvs
    )


def fill_record(record: EpisodeRecord, episode: Episode, log: StepLog, length: float, width: float) -> None:
    """Set the measured fields of ``record`` from a finished ``episode`` (see the module doc)."""
    steps = episode.steps
    record.outcome = episode.outcome
    record.steps = steps
    record.time_to_overtake = episode.time_to_overtake
    record.min_clearance = float(min_clearance(episode, length, width))
    counters = _field(log.last, "counters") or {}
    record.fallbacks = int(sum(v for k, v in counters.items() if str(k).startswith("fallback")))
    record.qp_failures = int(counters.get("qp_failures", 0))
    if steps:
        abs_du = np.abs(np.diff(episode.applied, axis=0, prepend=np.zeros((1, 2)))).sum(axis=0)
        record.mean_abs_da = float(abs_du[0] / steps)
        record.mean_abs_ddelta = float(abs_du[1] / steps)
        record.mean_speed = float(episode.ev_states[1:, 3].sum() / steps)
    act_ms = episode.act_ms.tolist()
    record.act_ms_median = _median(act_ms)
    record.act_ms_p95 = float(np.percentile(act_ms, 95)) if act_ms else None
    record.gp_ms_median = _median(log.gp_ms)
    record.qp_ms_median = _median(log.qp_ms)
    record.total_reward = episode.total_reward
    record.beta = log.beta
    # Every opponent the agent predicts, each against its own true path, pooled (one opponent: it)
    opponents = (
        episode.opponent_states if episode.opponent_states is not None else episode.tv_states[:, None, :]
    )
    predicted = min((len(p) for p in log.predictions), default=0)
    per_opponent = [
        ([p[i] for p in log.predictions], opponents[:, i]) for i in range(min(predicted, opponents.shape[1]))
    ]
    coverage = pool_tables(coverage_counts(preds, truth) for preds, truth in per_opponent)
    record.coverage = None if coverage is None else coverage.astype(np.int64).tolist()
    if record.coverage is not None:
        pooled = pool_tables(calibration_record(preds, log.gp_sizes, truth) for preds, truth in per_opponent)
        record.calibration = None if pooled is None else _as_record_table(pooled)
        s = episode.ev_states[:, 0]
        ahead = pool_tables(
            calibration_record(
                [p if s[t] - truth[t, 0] < length else None for t, p in enumerate(preds)], log.gp_sizes, truth
            )
            for preds, truth in per_opponent
        )
        record.calibration_ahead = None if ahead is None else _as_record_table(ahead)
    record.max_slack = log.max_slack
    record.near_miss = episode.outcome != "collision" and record.min_clearance < NEAR_MISS_CLEARANCE
    record.planned_violation = log.max_slack is not None and log.max_slack > PLANNED_VIOLATION_SLACK


# --- the episode ---------------------------------------------------------------------------
def record_episode(
    agent_name: str,
    agent_options: Mapping[str, Any] | None,
    family: str | Family,
    seed: int,
    *,
    label: str | None = None,
) -> EpisodeRecord:
    """Run one episode with the cached env and agent; never raises for a failing agent (outcome ``error``)."""
    options = dict(agent_options or {})
    fam = get_family(family)
    record = EpisodeRecord(
        agent=label or agent_name, family=fam.name, seed=int(seed), outcome="error",
        agent_name=agent_name, agent_options=json.loads(options_key(options)),
    )  # fmt: skip
    t_start = time.perf_counter()
    try:
        env, agent = _cached(agent_name, options, fam)
        measure(env, agent, int(seed), record)
    except Exception as exc:  # an agent or env failure is a result, not a crash of the sweep
        record.outcome = "error"
        record.error = f"{type(exc).__name__}: {exc}"
        _drop(agent_name, options, fam)
    record.wall_s = time.perf_counter() - t_start
    return record


def measure(env: gym.Env, agent: Agent, seed: int, record: EpisodeRecord) -> None:
    """Run the episode ``seed`` of ``agent`` in ``env`` and fill ``record``; exceptions propagate."""
    log = StepLog()
    episode = run_episode(env, agent, seed, callback=log)
    cfg: Any = env.unwrapped
    fill_record(record, episode, log, cfg.config.veh_length, cfg.config.veh_width)
    record.collision_rows = _collision_rows(agent)
