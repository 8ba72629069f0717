"""The project's own exceptions: every "bad name or value" error is also a ``ValueError``.

    OvertakeError                      base of all of them
    ├── ConfigError(ValueError)        an invalid or unknown env config key or value
    │   └── UnknownScenarioError       ``scenario=`` names no preset
    └── (agents.errors, experiments.benchmark.families build on it: unknown agent, agent
        option, benchmark family)

Catch ``ValueError`` to handle any of them alongside Python's own, or ``OvertakeError`` for
just the project's.
"""

from __future__ import annotations


class OvertakeError(Exception):
    """Base class of the project's own errors."""


class ConfigError(OvertakeError, ValueError):
    """An invalid or unknown configuration key or value; the message names it."""


class UnknownScenarioError(ConfigError):
    """``scenario=`` names no preset; the message lists the valid ones."""
