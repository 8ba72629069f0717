"""``min`` and ``max`` of two floats for the step's hot paths: the builtins' results, faster.

CPython's ``min`` and ``max`` (before 3.13) parse their arguments generically: a call costs some
200 ns, ten comparisons' worth, and the env's step makes dozens. These take the builtins' very
branches, so the result is the same object: ``max(a, b)`` is ``a`` unless ``b > a`` (``min``: unless
``b < a``); a NaN or a signed zero comes out exactly as the builtins let it.
"""

from __future__ import annotations


def larger(a: float, b: float) -> float:
    """``max(a, b)``."""
    return b if b > a else a


def smaller(a: float, b: float) -> float:
    """``min(a, b)``."""
    return b if b < a else a


def clip(value: float, low: float, high: float) -> float:
    """``min(max(value, low), high)``."""
    value = low if low > value else value
    return high if high < value else value
