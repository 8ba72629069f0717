"""What ``Overtake-v0``'s ``reset`` and ``step`` take and give, apart from the physics: the EV
action's check, the drawn start's check, the collision test of one EV-TV pair, and the ``info`` dict."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gp_overtake_env.circuit import CircuitRoad, bodies_collide
from gp_overtake_env.config import ConfigError, OvertakeConfig
from gp_overtake_env.geometry import rectangles_overlap, swept_rectangles_overlap, tv_pose

State = tuple[float, float, float, float]


_FLOAT64 = np.dtype(np.float64)


def validate_action(action: object) -> np.ndarray:
    """The EV action as a fresh float64 ``[a, delta]``; ``ValueError`` if non-numeric, misshaped or non-finite."""
    return checked_action(action)[0]


def checked_action(action: object) -> tuple[np.ndarray, float, float]:
    """:func:`validate_action`'s array and its two entries as Python floats ``(arr, a, delta)``."""
    if type(action) is np.ndarray and action.dtype is _FLOAT64:
        arr = action.copy()  # the common case: what np.array(action, dtype=np.float64) gives, faster
    else:
        if isinstance(action, np.ndarray) and action.dtype.kind == "c":  # numpy would drop the imaginary part
            raise ValueError(f"action must be real [a, delta], got complex {action!r}")
        try:
            arr = np.array(action, dtype=np.float64)  # a copy: info["action_raw"] is ours
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be numeric [a, delta], got {action!r}") from exc
    if arr.shape != (2,):
        raise ValueError(f"action must have shape (2,) = [a, delta], got shape {arr.shape}")
    a, delta = arr.tolist()
    if not (math.isfinite(a) and math.isfinite(delta)):
        raise ValueError(f"action must be finite, got {arr.tolist()}")
    return arr, a, delta


def check_drawn_start(
    cfg: OvertakeConfig, road: CircuitRoad | None, scenario: str, user_keys: frozenset[str]
) -> None:
    """:meth:`OvertakeConfig.check_start` of an episode's start (on a circuit with its widths, bodies
    and curvature); the error names the preset and what may have caused it."""
    try:
        if road is None:
            cfg.check_start()
        else:  # on a circuit: the local widths, and the bodies where they really are
            length, width = cfg.veh_length, cfg.veh_width
            cfg.check_start(
                road.ev_limits, lambda ev, tv: road.bodies_overlap(ev, tv, length, width), road.kappa
            )
    except ConfigError as exc:
        cause = "a bug in the preset's randomiser"
        if user_keys:
            cause = f"it clashes with the config's {', '.join(sorted(user_keys))}, or {cause}"
        raise ConfigError(f"scenario {scenario!r} drew a {exc} ({cause})") from None


def ev_hits_tv(
    cfg: OvertakeConfig,
    road: CircuitRoad | None,
    ev_before: State,
    ev: State,
    ev_pose: tuple[float, float, float],
    tv_before: State,
    tv: State,
) -> bool:
    """Do the EV and one TV collide in a step: the bodies overlap at its end, or the EV drove
    through the TV within it (possible once the relative motion per step exceeds the cars'
    combined extent, e.g. 2 * veh_length = 10 m, a closing speed of 50 m/s, in line).

    ``ev_pose`` is the EV's ``(s, d, phi)`` with ``phi`` as integrated (unwrapped).
    """
    if road is not None:
        return bodies_collide(road, ev_before, ev, tv_before, tv, cfg.veh_length, cfg.veh_width)
    tv_now = tv_pose(tv)
    return rectangles_overlap(ev_pose, tv_now, cfg.veh_length, cfg.veh_width) or (
        swept_rectangles_overlap(
            ev_before[:3], ev_pose, tv_pose(tv_before), tv_now, cfg.veh_length, cfg.veh_width
        )
    )


def step_info(
    ev: State,
    tvs: tuple[State, ...],
    collided_with: tuple[int, ...],
    passed: list[bool],
    off_road: bool,
    rewards: dict[str, float],
    action_raw: np.ndarray,
    applied: tuple[float, float],
    tv_actions: list[tuple[float, float]],
    step: int,
    lap_time: float | None,
) -> dict[str, Any]:
    """The ``info`` dict of ``reset`` and ``step`` (the env docstring's Info section)."""
    overtaken_count = sum(passed)
    info = {
        "ev_state": np.array(ev),
        "tv_state": np.array(tvs[0]),
        "tv_states": np.array(tvs),
        "collision": bool(collided_with),
        "collided_with": collided_with,
        "off_road": off_road,
        "overtaken": overtaken_count == len(tvs),
        "overtaken_count": overtaken_count,
        "passed": tuple(passed),
        "rewards": rewards,
        "action_raw": action_raw,
        "action_applied": np.array(applied),
        "tv_action": np.array(tv_actions[0]),
        "tv_actions": np.array(tv_actions),
        "step": step,
    }
    if lap_time is not None:  # on a circuit, from the step the first lap completes
        info["lap_time"] = lap_time
    return info
