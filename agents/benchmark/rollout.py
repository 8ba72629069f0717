"""One episode of one agent in one family -> an :class:`EpisodeRecord` (JSON-able).

:func:`run_episode` follows the agent contract (``env.reset(seed)``, then ``agent.reset(seed)``,
then ``act``/``step`` until the episode ends) and measures, on the *true* states of ``info``:

* ``outcome``: ``collision``, ``off_road``, ``overtaken`` (the first that comes up ends the
  episode; in that priority when several come up at the same step), ``timeout`` (truncated by the step limit) or ``error`` (the agent
  or the env raised; ``error`` holds ``"ExceptionType: message"``);
* ``time_to_overtake`` [s]: ``steps * dt`` at the overtaking step (None unless overtaken);
* ``min_clearance`` [m]: the least body distance (:func:`gp_overtake_env.geometry.rectangle_clearance`,
  0 on overlap) over the initial state and the state after every step; the TV's heading is
  ``atan2(vy, vx)``; 0 on a collision (the env may detect one between two steps);
* ``fallbacks`` / ``qp_failures``: from ``agent.diagnostics.counters`` at the last step (episode
  totals; ``fallbacks`` sums every counter whose name starts with ``fallback``); 0 without;
* ``mean_abs_da`` / ``mean_abs_ddelta``: mean ``|u_t - u_{t-1}|`` per step of the applied input,
  with ``u_{-1} = 0`` (the env's and the MPC's convention);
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
  censored (only the steps within it count).

Env and agent are cached per process (key: agent name, options, family): a worker builds each
once and only resets it per episode. An agent that raised is dropped from the cache.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from agents.benchmark.families import Family, get_family
from gp_overtake_env.geometry import rectangle_clearance

OUTCOMES = ("overtaken", "collision", "off_road", "timeout", "error")
TIMING_FIELDS = ("act_ms_median", "act_ms_p95", "gp_ms_median", "qp_ms_median", "wall_s")
"""Fields that measure wall time: they differ between runs; everything else is reproducible."""
MAX_STEPS_WITHOUT_LIMIT = 10_000
"""Safety stop for an env without a step limit (the registered one has 150)."""


@dataclass
class EpisodeRecord:
    """What one episode did (see the module doc for the definitions)."""

    agent: str
    """Label of the agent (its registered name unless two entries share it)."""
    family: str
    seed: int
    outcome: str
    steps: int = 0
    time_to_overtake: float | None = None
    min_clearance: float | None = None
    fallbacks: int = 0
    qp_failures: int = 0
    mean_abs_da: float | None = None
    mean_abs_ddelta: float | None = None
    act_ms_median: float | None = None
    act_ms_p95: float | None = None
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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EpisodeRecord:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def comparable(self) -> dict[str, Any]:
        """The record without its timing fields (what must be identical between runs)."""
        return {k: v for k, v in self.to_dict().items() if k not in TIMING_FIELDS}


def options_key(options: Mapping[str, Any] | None) -> str:
    """A canonical string of an options mapping (cache key, labels)."""
    return json.dumps(dict(options or {}), sort_keys=True, default=repr)


# --- per-process cache -------------------------------------------------------------------
_CACHE: dict[tuple[str, str, str], tuple[Any, Any]] = {}


def _cached(agent_name: str, options: Mapping[str, Any], family: Family) -> tuple[Any, Any]:
    import agents

    key = (agent_name, options_key(options), family.name)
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
    entry = _CACHE.pop((agent_name, options_key(options), family.name), None)
    if entry is not None:
        with contextlib.suppress(Exception):  # closing a broken env
            entry[0].close()


def clear_cache() -> None:
    """Close and forget every cached env and agent of this process."""
    for key in list(_CACHE):
        _drop(key[0], json.loads(key[1]), get_family(key[2]))


# --- diagnostics access ------------------------------------------------------------------
def _field(diag: Any, name: str) -> Any:
    if diag is None:
        return None
    if isinstance(diag, Mapping):
        return diag.get(name)
    return getattr(diag, name, None)


def _prediction(diag: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """``(mean (N+1, 2), std (N+1, 2), eta)`` of the TV position, if the agent predicts one."""
    mean, var, eta = _field(diag, "tv_mean"), _field(diag, "tv_var"), _field(diag, "eta")
    if mean is None or var is None or eta is None:
        return None
    mean, var = np.asarray(mean, dtype=float), np.asarray(var, dtype=float)
    if mean.ndim != 2 or mean.shape[1] != 4 or var.shape != mean.shape or len(mean) < 2:
        return None
    return mean[:, [0, 2]].copy(), np.sqrt(np.maximum(var[:, [0, 2]], 0.0)), float(eta)


def coverage_counts(
    predictions: list[tuple[np.ndarray, np.ndarray, float] | None], tv_true: np.ndarray
) -> list[list[int]] | None:
    """Per-horizon-step ``[covered, total]`` of the predictions made at steps ``t = 0..T-1``.

    ``predictions[t]`` is ``(mean, std, eta)`` of the TV position ``(x, y)`` at ``t + 0..N`` (or
    None); ``tv_true[j]`` the true TV state after ``j`` steps. See the module doc.
    """
    horizon = max((len(p[0]) - 1 for p in predictions if p is not None), default=0)
    if horizon == 0:
        return None
    counts = np.zeros((horizon, 2), dtype=np.int64)
    last = len(tv_true) - 1
    for t, pred in enumerate(predictions):
        if pred is None:
            continue
        mean, std, eta = pred
        n_k = min(len(mean) - 1, last - t)
        if n_k <= 0:
            continue
        ks = np.arange(1, n_k + 1)
        sx, sy = std[ks, 0], std[ks, 1]
        valid = (sx > 0.0) & (sy > 0.0) & np.isfinite(sx) & np.isfinite(sy)
        if not valid.any():
            continue
        truth = tv_true[t + ks][:, [0, 2]]
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = ((truth[:, 0] - mean[ks, 0]) / sx) ** 2 + ((truth[:, 1] - mean[ks, 1]) / sy) ** 2
        inside = valid & (r2 <= eta)
        counts[ks - 1, 0] += inside
        counts[ks - 1, 1] += valid
    if counts[:, 1].sum() == 0:
        return None
    return counts.tolist()


def _pose_tv(tv: np.ndarray) -> tuple[float, float, float]:
    x, vx, y, vy = (float(z) for z in tv)
    heading = math.atan2(vy, vx) if abs(vx) > 1e-3 else 0.0
    return (x, y, heading)


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


# --- the episode ---------------------------------------------------------------------------
def run_episode(
    agent_name: str,
    agent_options: Mapping[str, Any] | None,
    family: str | Family,
    seed: int,
    *,
    label: str | None = None,
) -> EpisodeRecord:
    """Run one episode; never raises for a failing agent (outcome ``error``)."""
    options = dict(agent_options or {})
    fam = get_family(family)
    record = EpisodeRecord(
        agent=label or agent_name, family=fam.name, seed=int(seed), outcome="error",
        agent_name=agent_name, agent_options=json.loads(options_key(options)),
    )  # fmt: skip
    t_start = time.perf_counter()
    try:
        env, agent = _cached(agent_name, options, fam)
        _episode(env, agent, int(seed), record)
    except Exception as exc:  # an agent or env failure is a result, not a crash of the sweep
        record.outcome = "error"
        record.error = f"{type(exc).__name__}: {exc}"
        _drop(agent_name, options, fam)
    record.wall_s = time.perf_counter() - t_start
    return record


def _episode(env: Any, agent: Any, seed: int, record: EpisodeRecord) -> None:
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    cfg = env.unwrapped.config
    length, width = cfg.veh_length, cfg.veh_width

    ev, tv = np.asarray(info["ev_state"], float), np.asarray(info["tv_state"], float)
    tv_true = [tv.copy()]
    clearance = rectangle_clearance((ev[0], ev[1], ev[2]), _pose_tv(tv), length, width)
    act_ms: list[float] = []
    gp_ms: list[float] = []
    qp_ms: list[float] = []
    predictions: list[tuple[np.ndarray, np.ndarray, float] | None] = []
    u_prev = np.zeros(2)
    abs_du = np.zeros(2)
    speed_sum, reward, steps, diag = 0.0, 0.0, 0, None
    outcome: str | None = None
    beta = None
    spec = getattr(env, "spec", None)
    limit = getattr(spec, "max_episode_steps", None) or MAX_STEPS_WITHOUT_LIMIT

    while steps < limit + 1:
        t0 = time.perf_counter()
        action = agent.act(obs, info)
        act_ms.append((time.perf_counter() - t0) * 1e3)
        diag = agent.diagnostics
        timings = _field(diag, "timings_ms") or {}
        if "gp_update" in timings or "sampling" in timings:
            gp_ms.append(float(timings.get("gp_update", 0.0)) + float(timings.get("sampling", 0.0)))
        if "qp" in timings:
            qp_ms.append(float(timings["qp"]))
        predictions.append(_prediction(diag))
        if beta is None and _field(diag, "beta") is not None:
            beta = float(_field(diag, "beta"))

        obs, r, terminated, truncated, info = env.step(action)
        steps += 1
        reward += float(r)
        applied = np.asarray(info.get("action_applied", action), dtype=float)
        abs_du += np.abs(applied - u_prev)
        u_prev = applied
        ev, tv = np.asarray(info["ev_state"], float), np.asarray(info["tv_state"], float)
        tv_true.append(tv.copy())
        speed_sum += float(ev[3])
        clearance = min(clearance, rectangle_clearance((ev[0], ev[1], ev[2]), _pose_tv(tv), length, width))
        if info.get("collision"):
            outcome = "collision"
            clearance = 0.0  # also when the env found the overlap between two steps (swept test)
        elif info.get("off_road"):
            outcome = "off_road"
        elif info.get("overtaken"):
            outcome = "overtaken"
            record.time_to_overtake = steps * cfg.dt
        # The first event decides (also when the env is configured not to terminate on it).
        if terminated or truncated or outcome is not None:
            break

    record.outcome = outcome or "timeout"
    record.steps = steps
    record.min_clearance = float(clearance)
    counters = _field(diag, "counters") or {}
    record.fallbacks = int(sum(v for k, v in counters.items() if str(k).startswith("fallback")))
    record.qp_failures = int(counters.get("qp_failures", 0))
    if steps:
        record.mean_abs_da = float(abs_du[0] / steps)
        record.mean_abs_ddelta = float(abs_du[1] / steps)
        record.mean_speed = speed_sum / steps
    record.act_ms_median = _median(act_ms)
    record.act_ms_p95 = float(np.percentile(act_ms, 95)) if act_ms else None
    record.gp_ms_median = _median(gp_ms)
    record.qp_ms_median = _median(qp_ms)
    record.total_reward = reward
    record.beta = beta
    record.coverage = coverage_counts(predictions, np.array(tv_true))
