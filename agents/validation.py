"""Checks for agent options: type, finiteness, sign and range, each naming the option.

Every options dataclass calls these in ``__post_init__``, so a bad value fails at
``agents.make`` with a ``ValueError`` that names it (wrapped in :class:`agents.AgentOptionError`),
not deep in numpy or the solver at the first step.
"""

from __future__ import annotations

import math
from typing import Any


def check_real(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """A finite real number (not a bool) within ``[low, high]`` (open ends where asked)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {value!r}")
    if high is not None and (value >= high if high_open else value > high):
        raise ValueError(f"{name} must be {'<' if high_open else '<='} {high}, got {value!r}")


def check_int(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> None:
    """An integer (not a bool, not a float) within ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be <= {high}, got {value!r}")


def check_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {value!r}")


def check_pair(name: str, value: Any, *, low: float = 0.0, low_open: bool = False) -> None:
    """Two finite numbers, each ``>= low`` (``> low`` with ``low_open``)."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{name} must be a pair of numbers, got {value!r}")
    for i, v in enumerate(value):
        check_real(f"{name}[{i}]", v, low=low, low_open=low_open)
