"""What the command-line tools share for bad input: argparse types for counts, and a bad name or
value raised deep inside (an agent option, a config key, a scenario, a missing model) reported as a
usage error — its message and exit status 2, as argparse does — instead of a traceback."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from gp_overtake_env.errors import OvertakeError


def _count(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number >= {least} is needed, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be >= {least}, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse ``type=``: a whole number >= 1 (steps, episodes, opponents)."""
    return _count(text, 1)


def non_negative_int(text: str) -> int:
    """argparse ``type=``: a whole number >= 0."""
    return _count(text, 0)


def as_usage_error(run: Callable[[], int], prog: str) -> int:
    """``run()``'s exit status; a project ``ValueError`` (bad name or value) or a missing file is printed
    as ``prog: error: message`` with status 2. Anything else keeps its traceback."""
    try:
        return int(run())
    except (OvertakeError, FileNotFoundError) as exc:
        if isinstance(exc, OvertakeError) and not isinstance(exc, ValueError):
            raise
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
