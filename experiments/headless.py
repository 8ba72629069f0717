"""Headless defaults for the command line: render off-screen unless the caller chose otherwise.

Called by the commands' ``main`` at run time (never at import): ``SDL_VIDEODRIVER=offscreen``
and ``PYGAME_HIDE_SUPPORT_PROMPT=1`` when they are unset, and MKL pinned to one code path
(:func:`agents.threads.reproducible_math`: the same episodes on every machine).
"""

from __future__ import annotations

import os

from agents.threads import reproducible_math

HEADLESS_ENV = {"SDL_VIDEODRIVER": "offscreen", "PYGAME_HIDE_SUPPORT_PROMPT": "1"}


def headless_defaults() -> None:
    """Set the variables of :data:`HEADLESS_ENV` that are not set yet."""
    for key, value in HEADLESS_ENV.items():
        os.environ.setdefault(key, value)
    reproducible_math()
