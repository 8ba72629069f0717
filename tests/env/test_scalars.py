"""gp_overtake_env.scalars: the builtins' min and max, to the object (NaNs and signed zeros included)."""

import itertools
import math

from gp_overtake_env.scalars import clip, larger, smaller

VALUES = [-math.inf, -2.5, -1, -0.0, 0, 0.0, 1e-300, 3, 3.0, 7.5, math.inf, math.nan]


def test_larger_and_smaller_are_max_and_min_to_the_object():
    for a, b in itertools.product(VALUES, repeat=2):
        assert larger(a, b) is max(a, b), (a, b)
        assert smaller(a, b) is min(a, b), (a, b)


def test_clip_is_min_of_max_to_the_object():
    for value, low, high in itertools.product(VALUES, repeat=3):
        assert clip(value, low, high) is min(max(value, low), high), (value, low, high)
