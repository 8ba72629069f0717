"""The overlay contract: agent predictions for the renderer to draw (numpy only).

An agent hands the env its drawings with ``env.unwrapped.set_overlay(Overlay(...))``: the
predicted EV path, TV sample trajectories, their mean and 2-sigma band, the active safety
constraint and safety rectangles. This module imports neither pygame nor highway-env, so
agents can build overlays without the ``render`` extra installed; the drawing itself is
:mod:`gp_overtake_env.rendering`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["Overlay"]

_SHAPES: dict[str, tuple[int | None, ...]] = {
    "ev_plan": (None, 2),
    "tv_samples": (None, None, 2),
    "tv_mean": (None, 2),
    "tv_sigma": (None, 2),
    "constraints": (None, 3),
    "safety_rectangles": (None, 4),
}
"""Required shape of each array field; ``None`` is any length."""


def _shape_text(shape: tuple[int | None, ...]) -> str:
    """``(K, 2)``-style text of a required shape (``M`` for the sample axis of 3-d fields)."""
    dims = [
        "M" if len(shape) == 3 and i == 0 else ("K" if n is None else str(n)) for i, n in enumerate(shape)
    ]
    return "(" + ", ".join(dims) + ")"


def _checked_array(name: str, value: object) -> np.ndarray:
    """A read-only float64 copy of ``value`` with the shape of field ``name``, or ``ValueError``."""
    shape = _SHAPES[name]
    try:
        arr = np.array(value, dtype=np.float64)  # a copy: the agent may reuse its buffers
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Overlay.{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.ndim != len(shape) or any(n is not None and a != n for a, n in zip(arr.shape, shape, strict=True)):
        raise ValueError(f"Overlay.{name} must have shape {_shape_text(shape)}, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Overlay:
    """Agent predictions drawn on top of the road, all in world coordinates and all optional.

    Positions are ``(s, d)`` for the EV and ``(x, y)`` for the TV (lateral positive to the left).

    * ``ev_plan`` ``(K, 2)``: predicted EV path — dashed blue line with dots.
    * ``tv_samples`` ``(M, K, 2)``: sampled TV trajectories — thin faint red lines.
    * ``tv_mean`` ``(K, 2)``: predicted TV mean — dashed red line.
    * ``tv_sigma`` ``(K, 2)``: std of ``(x, y)`` per step (needs ``tv_mean`` of the same ``K``) —
      gray band ``y_mean ± 2 sigma_y`` along ``x_mean``.
    * ``constraints`` ``(K, 3)``: rows ``(q_y, q_x, q_t)`` of ``0 >= q_y*d + q_x*s + q_t``. The
      first row that is not all zero is drawn across the view as an orange line with ticks on
      its forbidden side (where ``q_y*d + q_x*s + q_t > 0``). The other rows are drawn faint:
      if ``ev_plan`` has the same ``K``, as short pieces at the plan's point ``k`` (the point
      that row binds), otherwise as full lines (repeats skipped).
    * ``safety_rectangles`` ``(K, 4)``: rows ``(center_x, center_y, length, width)`` —
      dashed red outlines, the first one strong, the others faint.
    * ``label``: extra HUD text (e.g. the constraint case letter).

    Arrays are copied and made read-only. Wrong shapes raise ``ValueError`` naming the field;
    rows with non-finite values are skipped when drawing.
    """

    ev_plan: np.ndarray | None = None
    tv_samples: np.ndarray | None = None
    tv_mean: np.ndarray | None = None
    tv_sigma: np.ndarray | None = None
    constraints: np.ndarray | None = None
    safety_rectangles: np.ndarray | None = None
    label: str | None = None

    def __post_init__(self) -> None:
        for name in _SHAPES:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _checked_array(name, value))
        if self.tv_sigma is not None:
            if self.tv_mean is None:
                raise ValueError("Overlay.tv_sigma needs tv_mean (the band is drawn around the mean)")
            if self.tv_sigma.shape != self.tv_mean.shape:
                raise ValueError(
                    f"Overlay.tv_sigma must have the shape of tv_mean {self.tv_mean.shape}, "
                    f"got shape {self.tv_sigma.shape}"
                )
        if self.label is not None and not isinstance(self.label, str):
            raise ValueError(f"Overlay.label must be a str or None, got {type(self.label).__name__}")

    @classmethod
    def coerce(cls, overlay: Overlay | Mapping[str, object] | None) -> Overlay | None:
        """An ``Overlay`` from an ``Overlay``, a mapping of its fields, or ``None``."""
        if overlay is None or isinstance(overlay, Overlay):
            return overlay
        if isinstance(overlay, Mapping):
            valid = {f.name for f in fields(cls)}
            unknown = sorted(set(overlay) - valid)
            if unknown:
                raise ValueError(f"unknown Overlay field(s) {unknown}; valid: {sorted(valid)}")
            return cls(**overlay)  # type: ignore[arg-type]  # values are checked in __post_init__
        raise TypeError(f"overlay must be an Overlay, a mapping or None, got {type(overlay).__name__}")
