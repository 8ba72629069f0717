"""Aggregation of episode records per (agent, family): the benchmark's metrics. Pure functions.

Definitions. ``episodes`` = all records of the group; ``errors`` = those with outcome ``error``
(the agent raised, the episode timed out, or its worker died): they are not trials — they say
nothing about the controller's driving — and are counted apart, never as failures. ``n`` =
the **distinct trials** among the others (:func:`distinct_trials`): on a deterministic family
(:attr:`~experiments.benchmark.families.Family.deterministic`, e.g. ``paper``) episodes whose
records are identical apart from the seed (and the timings) are one trial — a deterministic agent
on a deterministic scenario repeats one episode, whatever its seed; an agent that samples (e.g.
``gp_smpc``) gives distinct records and distinct trials. On the other families every seed is
its own start, hence its own trial.

* **Outcome rates** ``success`` (overtaken), ``collision``, ``off_road``, ``timeout``:
  ``k / n``; they sum to 1 (or there is no trial). Each comes with a two-sided 95 % interval,
  :func:`rate_ci`: the **Wilson score
  interval** for ``0 < k < n``; for ``k = 0`` the **rule of three**, ``[0, 3/n]`` (the
  one-sided 95 % upper bound for zero events in ``n`` trials: ``(1 - p)^n = 0.05`` gives
  ``p ≈ 3/n``), and mirrored ``[1 - 3/n, 1]`` for ``k = n``. The Markdown report shows the
  collision rate as ``k/n (≤ upper bound)``.
* **Safety from the true states**: besides collisions, ``near_miss`` (true body clearance
  < 0.25 m without a collision) and ``planned_violation`` (a solved QP needed collision-row slack
  > 0.05 m: soft rows must not hide a violation), as shares of the trials with intervals.
* **Time to overtake** [s]: mean and median over the successful episodes.
* **Fallbacks / QP failures**: per step = total count / total steps; per episode = mean count
  per episode; and the share of episodes with at least one (with its interval). Over the trials.
* **Chance-constraint violation**: the rollout counts, per horizon step ``k``, how often the
  true TV position fell inside the predicted ``beta``-ellipse (:mod:`experiments.benchmark.rollout`).
  Pooled over all trials, steps and ``k``: ``coverage = covered / total`` and the empirical
  **violation rate** ``1 - coverage``, to be compared with the nominal ``1 - beta``; per-``k``
  coverage is kept for the plot. Its interval treats the entries as independent, which they
  are not (successive predictions overlap), so it is optimistic: read it as a rough guide.
* **Calibration** (SPEC §8, :mod:`experiments.benchmark.calibration`): per horizon step ``k``
  the records' ``calibration`` tables summed over the trials: ``n`` entries (steps with >= 20 GP
  points; all steps for an agent without a GP), the share outside the ``β``-ellipse for ``β`` in
  0.9 / 0.95 / 0.99 with its interval (:func:`rate_ci`; optimistic, as above), and the RMS of
  ``z = (true - μ) / σ`` per axis (1 when calibrated) — :class:`CalibrationAtK`, never only pooled over ``k``.
* **Collision rows**: ``soft`` / ``hard`` as the records say (``mixed`` if they differ), None
  for agents without them.
* **Input rate**: mean ``|Δa|`` and ``|Δδ|`` per step, pooled over all steps.
* **Controller step time** [ms]: the median of the per-episode medians of ``agent.act`` and
  the median of the per-episode 95th percentiles (the typical tail; per-step times are not
  kept); the GP (``gp_update + sampling``) and QP parts: medians of the per-episode medians.
  Over every episode that did not error (a repeated episode is a new measurement of the time).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Collection, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from experiments.benchmark.calibration import CALIBRATION_BETAS, pool_tables, rms_z
from experiments.benchmark.rollout import EpisodeRecord

Z95 = 1.959963984540054
"""Two-sided 95 % normal quantile."""


@dataclass(frozen=True)
class RateCI:
    """A rate ``k / n`` with its 95 % interval ``[lo, hi]`` and the method that gave it."""

    k: int
    n: int
    rate: float | None
    lo: float | None
    hi: float | None
    method: Literal["wilson", "rule_of_three", "none"]
    """``wilson``, ``rule_of_three`` or ``none`` (``n = 0``)."""

    def fraction(self) -> str:
        return f"{self.k}/{self.n}"

    def with_upper(self, digits: int = 1) -> str:
        """``k/n (≤ hi%)``, e.g. ``0/100 (≤3.0%)``."""
        if self.n == 0 or self.hi is None:
            return "0/0"
        return f"{self.k}/{self.n} (≤{100 * self.hi:.{digits}f}%)"

    def percent(self, digits: int = 1) -> str:
        """``rate% [lo, hi]``."""
        if self.rate is None or self.lo is None or self.hi is None:
            return "–"
        return f"{100 * self.rate:.{digits}f}% [{100 * self.lo:.{digits}f}, {100 * self.hi:.{digits}f}]"


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``."""
    if n <= 0:
        raise ValueError("wilson_interval needs n > 0")
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    center = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
    return max(0.0, center - half), min(1.0, center + half)


def rate_ci(k: int, n: int) -> RateCI:
    """``k / n`` with a 95 % interval: Wilson for ``0 < k < n``, the rule of three at 0 and ``n``."""
    k, n = int(k), int(n)
    if n == 0:
        return RateCI(k, n, None, None, None, "none")
    if k == 0:
        return RateCI(k, n, 0.0, 0.0, min(1.0, 3.0 / n), "rule_of_three")
    if k == n:
        return RateCI(k, n, 1.0, max(0.0, 1.0 - 3.0 / n), 1.0, "rule_of_three")
    lo, hi = wilson_interval(k, n)
    return RateCI(k, n, k / n, lo, hi, "wilson")


def _median(values: Sequence[float]) -> float | None:
    values = sorted(values)
    if not values:
        return None
    mid = len(values) // 2
    return float(values[mid]) if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])


def _mean(values: Sequence[float]) -> float | None:
    return float(sum(values) / len(values)) if values else None


@dataclass
class CalibrationAtK:
    """The calibration of one group at horizon step ``k`` (see the module doc)."""

    k: int
    n: int
    """Counted entries (prediction steps with the truth at ``t + k`` known)."""
    violation: dict[str, RateCI]
    """Per ``β`` (key ``"0.9"``, ``"0.95"``, ``"0.99"``): share of true positions outside the ``β``-ellipse."""
    rms_zx: float | None
    rms_zy: float | None


def calibration_per_k(
    records: Iterable[EpisodeRecord], betas: Sequence[float] = CALIBRATION_BETAS, ahead: bool = False
) -> list[CalibrationAtK]:
    """The records' calibration tables pooled per ``k`` (empty if none has one); ``ahead``: their
    ``calibration_ahead`` (the opponents not yet passed)."""
    table = pool_tables(r.calibration_ahead if ahead else r.calibration for r in records)
    if table is None:
        return []
    rms = rms_z(table)
    out = []
    for k, row in enumerate(table, start=1):
        n = int(row[0])
        violation = {f"{b:g}": rate_ci(int(row[1 + j]), n) for j, b in enumerate(betas)}
        zx, zy = (None if math.isnan(v) else float(v) for v in rms[k - 1])
        out.append(CalibrationAtK(k=k, n=n, violation=violation, rms_zx=zx, rms_zy=zy))
    return out


def _collision_rows(records: Sequence[EpisodeRecord]) -> str | None:
    modes = {r.collision_rows for r in records if r.collision_rows is not None}
    return None if not modes else modes.pop() if len(modes) == 1 else "mixed"


@dataclass
class Summary:
    """The metrics of one (agent, family) group (see the module doc)."""

    agent: str
    family: str
    n: int
    """Distinct trials (see the module doc): the denominator of the rates."""
    success: RateCI
    collision: RateCI
    off_road: RateCI
    near_miss: RateCI
    """Trials with a near miss (true clearance < 0.25 m, no collision)."""
    planned_violation: RateCI
    """Trials in which a solved QP planned through the safety rectangle (slack > 0.05 m)."""
    timeout: RateCI
    errors: int
    """Episodes with outcome ``error``: not trials, counted apart."""
    episodes: int
    """All records of the group (errors and repeated episodes included)."""
    steps: int
    time_to_overtake_mean: float | None
    time_to_overtake_median: float | None
    fallbacks_per_step: float | None
    fallbacks_per_episode: float | None
    fallback_episodes: RateCI
    qp_failures_per_step: float | None
    qp_failures_per_episode: float | None
    qp_failure_episodes: RateCI
    beta: float | None
    """The agents' ``beta`` (None if none reports one or they differ)."""
    nominal_violation: float | None
    """``1 - beta``."""
    coverage: float | None
    violation: RateCI | None
    """Empirical chance-constraint violation: ``(total - covered) / total``, pooled."""
    coverage_per_k: list[list[int]] = field(default_factory=list)
    mean_abs_da: float | None = None
    mean_abs_ddelta: float | None = None
    act_ms_median: float | None = None
    act_ms_p95: float | None = None
    gp_ms_median: float | None = None
    qp_ms_median: float | None = None
    min_clearance: float | None = None
    """Least ``min_clearance`` over the episodes."""
    min_clearance_median: float | None = None
    mean_speed: float | None = None
    error_messages: list[str] = field(default_factory=list)
    """Distinct error texts (first few)."""
    collision_rows: str | None = None
    """``soft`` / ``hard`` collision rows (``mixed``: records differ), None for agents without them."""
    calibration: list[CalibrationAtK] = field(default_factory=list)
    """Per horizon step ``k = 1..N`` (SPEC §8); empty for agents without stochastic predictions."""
    calibration_ahead: list[CalibrationAtK] = field(default_factory=list)
    """``calibration`` over the predictions of opponents not yet passed (the records' ``calibration_ahead``)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def pool_coverage(records: Iterable[EpisodeRecord]) -> list[list[int]]:
    """Per-``k`` ``[covered, total]`` summed over the records (horizons may differ)."""
    pooled: list[list[int]] = []
    for rec in records:
        for k, (covered, total) in enumerate(rec.coverage or []):
            while len(pooled) <= k:
                pooled.append([0, 0])
            pooled[k][0] += int(covered)
            pooled[k][1] += int(total)
    return pooled


def deterministic_families() -> set[str]:
    """The registered families whose episodes all start alike (:data:`~experiments.benchmark.families.FAMILIES`)."""
    from experiments.benchmark.families import FAMILIES

    return {name for name, family in FAMILIES.items() if family.deterministic}


def distinct_trials(records: Iterable[EpisodeRecord], deterministic: Collection[str]) -> list[EpisodeRecord]:
    """The records that are trials: no errors, and on a family in ``deterministic`` one per distinct record (seed and timings aside)."""
    seen: set[str] = set()
    out = []
    for rec in records:
        if rec.outcome == "error":
            continue
        if rec.family in deterministic:
            key = json.dumps({k: v for k, v in rec.comparable().items() if k != "seed"}, default=repr)
            if key in seen:
                continue
            seen.add(key)
        out.append(rec)
    return out


def summarize_group(
    agent: str, family: str, records: Sequence[EpisodeRecord], deterministic: Collection[str] | None = None
) -> Summary:
    """The :class:`Summary` of one group of records (``deterministic``: default the registered deterministic families)."""
    if deterministic is None:
        deterministic = deterministic_families()
    trials = distinct_trials(records, deterministic)
    n = len(trials)
    count: defaultdict[str, int] = defaultdict(int)
    for rec in trials:
        count[rec.outcome] += 1
    errors_n = sum(r.outcome == "error" for r in records)
    measured = [r for r in records if r.outcome != "error"]  # timings: every run is a measurement
    valid = trials
    steps = sum(r.steps for r in valid)
    tto = [r.time_to_overtake for r in valid if r.outcome == "overtaken" and r.time_to_overtake is not None]

    def per_step(name: str) -> float | None:
        return sum(getattr(r, name) for r in valid) / steps if steps else None

    def per_episode(name: str) -> float | None:
        return _mean([getattr(r, name) for r in valid])

    def weighted(name: str) -> float | None:
        pairs = [(getattr(r, name), r.steps) for r in valid if getattr(r, name) is not None and r.steps]
        total = sum(w for _, w in pairs)
        return sum(v * w for v, w in pairs) / total if total else None

    betas = {r.beta for r in records if r.beta is not None}
    beta = betas.pop() if len(betas) == 1 else None
    pooled = pool_coverage(valid)
    covered, total = sum(c for c, _ in pooled), sum(t for _, t in pooled)
    clearances = [r.min_clearance for r in valid if r.min_clearance is not None]
    errors = sorted({r.error for r in records if r.error})

    return Summary(
        agent=agent, family=family, n=n,
        success=rate_ci(count["overtaken"], n), collision=rate_ci(count["collision"], n),
        off_road=rate_ci(count["off_road"], n), timeout=rate_ci(count["timeout"], n),
        near_miss=rate_ci(sum(r.near_miss for r in valid), n),
        planned_violation=rate_ci(sum(r.planned_violation for r in valid), n),
        errors=errors_n, episodes=len(records), steps=steps,
        time_to_overtake_mean=_mean(tto), time_to_overtake_median=_median(tto),
        fallbacks_per_step=per_step("fallbacks"), fallbacks_per_episode=per_episode("fallbacks"),
        fallback_episodes=rate_ci(sum(r.fallbacks > 0 for r in valid), len(valid)),
        qp_failures_per_step=per_step("qp_failures"), qp_failures_per_episode=per_episode("qp_failures"),
        qp_failure_episodes=rate_ci(sum(r.qp_failures > 0 for r in valid), len(valid)),
        beta=beta, nominal_violation=None if beta is None else 1.0 - beta,
        coverage=covered / total if total else None,
        violation=rate_ci(total - covered, total) if total else None, coverage_per_k=pooled,
        mean_abs_da=weighted("mean_abs_da"), mean_abs_ddelta=weighted("mean_abs_ddelta"),
        act_ms_median=_median([r.act_ms_median for r in measured if r.act_ms_median is not None]),
        act_ms_p95=_median([r.act_ms_p95 for r in measured if r.act_ms_p95 is not None]),
        gp_ms_median=_median([r.gp_ms_median for r in measured if r.gp_ms_median is not None]),
        qp_ms_median=_median([r.qp_ms_median for r in measured if r.qp_ms_median is not None]),
        min_clearance=min(clearances) if clearances else None,
        min_clearance_median=_median(clearances), mean_speed=weighted("mean_speed"),
        error_messages=errors[:5], collision_rows=_collision_rows(records),
        calibration=calibration_per_k(valid), calibration_ahead=calibration_per_k(valid, ahead=True),
    )  # fmt: skip


def summarize(
    records: Iterable[EpisodeRecord],
    pool_families: bool = False,
    agents: Sequence[str] | None = None,
    families: Sequence[str] | None = None,
    deterministic: Collection[str] | None = None,
) -> list[Summary]:
    """One :class:`Summary` per (agent, family), grouped by family.

    Order: ``agents`` / ``families`` first (if given), then the others in first-seen order.
    ``pool_families=True`` adds, per agent, a group ``family="all"`` over all its records.
    ``deterministic``: the families whose repeated episodes are one trial (default: the
    registered deterministic ones, :func:`deterministic_families`).
    """
    records = list(records)
    det = deterministic_families() if deterministic is None else set(deterministic)
    groups: dict[tuple[str, str], list[EpisodeRecord]] = {}
    agent_order: list[str] = list(agents or [])
    family_order: list[str] = list(families or [])
    for rec in records:
        groups.setdefault((rec.agent, rec.family), []).append(rec)
        if rec.agent not in agent_order:
            agent_order.append(rec.agent)
        if rec.family not in family_order:
            family_order.append(rec.family)
    out = [
        summarize_group(a, f, groups[(a, f)], det)
        for f in family_order
        for a in agent_order
        if (a, f) in groups
    ]
    if pool_families:
        for a in agent_order:
            mine = [r for r in records if r.agent == a]
            if mine:
                out.append(summarize_group(a, "all", mine, det))
    return out
