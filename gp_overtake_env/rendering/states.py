"""The opponents' states as the renderer takes them: one target vehicle (TV) or up to four.

A TV state is ``(x, vx, y, vy)``. :meth:`Renderer.render
<gp_overtake_env.rendering.renderer.Renderer.render>` takes either ``tv_state`` (one opponent)
or ``tv_states`` (1 to :data:`MAX_OPPONENTS`); each history entry is ``(ev_state, tv)`` where
``tv`` is one TV state or a sequence of them. These helpers turn all of that into plain lists
of float tuples (and per-opponent arrays for the traces), with ``ValueError`` naming what is
wrong. Plain numpy: no pygame needed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gp_overtake_env.rendering.style import MAX_OPPONENTS

__all__ = ["History", "TVState", "entry_opponents", "hud_text", "opponent_states", "opponent_traces"]

TVState = tuple[float, float, float, float]
"""``(x, vx, y, vy)`` as floats."""
History = Sequence[tuple[Sequence[float], Sequence[float] | Sequence[Sequence[float]]]]
"""``(ev_state, tv)`` per step, oldest first (``tv``: one TV state or a sequence of them); the
last entry is the current state."""


def _as_array(value: object, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numbers (x, vx, y, vy) per opponent, got {value!r}") from exc


def _rows(arr: np.ndarray) -> list[TVState]:
    return [(float(a), float(b), float(c), float(d)) for a, b, c, d in arr.tolist()]


def entry_opponents(tv: object, name: str = "tv") -> list[TVState]:
    """One TV state ``(x, vx, y, vy)`` or a sequence of 1 to :data:`MAX_OPPONENTS` of them, as a list."""
    arr = _as_array(tv, name)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(
            f"{name} must be one TV state (x, vx, y, vy) or a sequence of them, got shape {arr.shape}"
        )
    if not 1 <= len(arr) <= MAX_OPPONENTS:
        raise ValueError(f"{name} holds {len(arr)} opponents; the renderer draws 1 to {MAX_OPPONENTS}")
    return _rows(arr)


def opponent_states(
    tv_state: Sequence[float] | None, tv_states: Sequence[Sequence[float]] | None
) -> list[TVState]:
    """The frame's opponents from ``render``'s ``tv_state`` (one) or ``tv_states`` (1 to 4); exactly one is given."""
    if tv_state is not None and tv_states is not None:
        raise ValueError("pass tv_state (one opponent) or tv_states (several), not both")
    if tv_state is None and tv_states is None:
        raise ValueError(f"render() needs tv_state (one opponent) or tv_states (1 to {MAX_OPPONENTS})")
    if tv_state is not None:
        arr = _as_array(tv_state, "tv_state")
        if arr.shape != (4,):
            raise ValueError(
                f"tv_state must be one TV state (x, vx, y, vy), got shape {arr.shape}; "
                "pass several opponents as tv_states"
            )
        return _rows(arr[None, :])
    arr = _as_array(tv_states, "tv_states")
    if arr.size == 0:
        arr = arr.reshape(0, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"tv_states must be a sequence of TV states (x, vx, y, vy), got shape {arr.shape}")
    if not 1 <= len(arr) <= MAX_OPPONENTS:
        raise ValueError(f"tv_states holds {len(arr)} opponents; the renderer draws 1 to {MAX_OPPONENTS}")
    return _rows(arr)


def opponent_traces(history: Sequence[tuple[object, object]]) -> list[np.ndarray]:
    """Per opponent, its ``(len(history), 4)`` states over the history; NaN rows where an entry lacks it."""
    per_entry = [entry_opponents(tv, f"history[{i}] TV state") for i, (_, tv) in enumerate(history)]
    count = max((len(tvs) for tvs in per_entry), default=0)
    traces = np.full((count, len(per_entry), 4), np.nan)
    for i, tvs in enumerate(per_entry):
        traces[: len(tvs), i] = tvs
    return list(traces)


def hud_text(step: int, v_ev: float, s_ev: float, tvs: Sequence[TVState], label: str | None) -> str:
    """The HUD line: step, speeds and the gap ``x - s`` (with several opponents, to the nearest ahead).

    One opponent: ``step k   EV v m/s   TV v m/s   gap x-s g m``. Several: the EV's speed, how
    many TVs, then the nearest one ahead of the EV (``x - s >= 0``) by index, or ``all passed``.
    The overlay's label, if any, comes last.
    """
    if len(tvs) == 1:
        x, vx = tvs[0][0], tvs[0][1]
        text = f"step {step}   EV {v_ev:5.1f} m/s   TV {vx:5.1f} m/s   gap x-s {x - s_ev:6.1f} m"
    else:
        ahead = [(x - s_ev, j, vx) for j, (x, vx, _, _) in enumerate(tvs) if math.isfinite(x) and x >= s_ev]
        text = f"step {step}   EV {v_ev:5.1f} m/s   {len(tvs)} TVs"
        if ahead:
            gap, j, vx = min(ahead)
            text += f"   nearest ahead TV {j} {vx:5.1f} m/s   gap x-s {gap:6.1f} m"
        else:
            text += "   all passed"
    return f"{text}   {label}" if label else text
