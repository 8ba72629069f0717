"""Headless defaults for the command line: render off-screen unless the caller chose otherwise.

Called by the commands' ``main`` at run time (never at import): ``SDL_VIDEODRIVER=offscreen``
and ``PYGAME_HIDE_SUPPORT_PROMPT=1`` when they are unset.
"""

from __future__ import annotations

import os

HEADLESS_ENV = {"SDL_VIDEODRIVER": "offscreen", "PYGAME_HIDE_SUPPORT_PROMPT": "1"}


def headless_defaults() -> None:
    """Set the variables of :data:`HEADLESS_ENV` that are not set yet."""
    for key, value in HEADLESS_ENV.items():
        os.environ.setdefault(key, value)
