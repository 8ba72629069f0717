"""The draws of the traffic presets (``train``, ``mixed_traffic``, ``circuit_train``): a train of
opponents ahead of the EV, spaced so that order keeping (:mod:`gp_overtake_env.traffic`) holds
from the start."""

from __future__ import annotations

from typing import Any

import numpy as np

from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.traffic import SPACING_MARGIN, spacing_margin

_MAX_SHIFT = 500
"""[m] The most a car of a train is moved on to keep the spacing (1 m at a time)."""
TRAIN_BEHAVIORS = ("paper_blocker", "multi_blocker", "late_blocker", "weaver", "passive")
"""What the ``mixed_traffic`` presets draw each opponent's behaviour from."""


def opponent_train(
    rng: np.random.Generator,
    config: OvertakeConfig,
    first: dict[str, Any],
    count: int,
    mixed: bool,
    road: Any = None,
) -> list[dict[str, Any]]:
    """``count`` opponents ahead of the EV: ``first`` (its start and blocker draws), then each next one
    ``U(20, 35)`` m further on (more where :func:`_keep_spacing` needs it), ``y ~ U(-lim, lim)`` with ``lim`` the
    first's lateral range, each a blocker with its own switches and delay (``mixed``: a behaviour of
    :data:`TRAIN_BEHAVIORS`, a weaver with its weave)."""
    x, vx, _, _ = first["init"]
    lim = min(4.0, config.d_max)  # the first TV's range (random_start's); circuits clip below
    start = 0.0 if road is None else float(config.track_start or 0.0)
    speed = vx if road is None else first["vx_ref"]  # on a circuit capped where it ends up, below
    entries = [first]
    for _ in range(count - 1):
        x += float(rng.uniform(20.0, 35.0))
        y = float(rng.uniform(-lim, lim))
        entries.append({"init": (x, speed, y, 0.0), **blocker_draws(rng, config, mixed)})
    if road is not None:
        for entry in entries:
            entry["vx_ref"] = first["vx_ref"]
            _clip_to_road(entry, road, start, config)
    _keep_spacing(entries, road, start, config)
    return entries


def _clip_to_road(entry: dict[str, Any], road: Any, start: float, config: OvertakeConfig) -> None:
    """A circuit's entry: ``y`` within its lateral limit, the speed within the grip profile where it is."""
    lo, hi = road.ev_limits(start + entry["init"][0])
    half = max(min(-lo, hi) - config.tv_road_margin, 0.0)
    px, pv, py, pvy = entry["init"]
    speed = min(pv, entry.get("vx_ref", pv), road.tv_speed(start + px))
    entry["init"] = (px, speed, min(max(py, -half), half), pvy)


def _keep_spacing(entries: list[dict[str, Any]], road: Any, start: float, config: OvertakeConfig) -> None:
    """Move each car (and those ahead of it) on by 1 m until the one behind keeps the spacing that
    order keeping needs with the states as drawn (the lateral offsets and, on a circuit, the speed
    where it ends up): what :meth:`OvertakeConfig.check_start` checks."""
    kappa = None if road is None else road.kappa
    brake, gap_min = -config.tv_u_min[0], config.veh_length + SPACING_MARGIN
    for i in range(1, len(entries)):
        for _ in range(_MAX_SHIFT):
            back, front = entries[i - 1]["init"], entries[i]["init"]
            back_abs, front_abs = (start + back[0], *back[1:]), (start + front[0], *front[1:])
            if spacing_margin(back_abs, front_abs, brake, brake, gap_min, kappa) >= 0.0:
                break
            for entry in entries[i:]:
                px, pv, py, pvy = entry["init"]
                entry["init"] = (px + 1.0, pv, py, pvy)
                if road is not None:
                    _clip_to_road(entry, road, start, config)


def blocker_draws(rng: np.random.Generator, config: OvertakeConfig, mixed: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"max_switches": int(rng.integers(1, 4)), "reaction_delay": int(rng.integers(1, 6))}
    if mixed:
        out["behavior"] = TRAIN_BEHAVIORS[int(rng.integers(len(TRAIN_BEHAVIORS)))]
        if out["behavior"] == "weaver":
            from gp_overtake_env.scenarios import weave_draw  # scenarios imports this module

            amplitude, period, phase = weave_draw(rng, config.tv_u_max[1])
            out.update(weave_amplitude=amplitude, weave_period=period, weave_phase=phase)
        elif out["behavior"] == "late_blocker":
            out["block_gap"] = float(rng.uniform(10.0, 30.0))
    return out
