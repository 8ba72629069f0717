"""Errors of the benchmark that are expected, not bugs: the command line prints their one-line message."""

from __future__ import annotations

from gp_overtake_env.errors import OvertakeError


class SetupError(OvertakeError, RuntimeError):
    """The sweep cannot start: a bad ``--out``, a run that must not be resumed, a cluster that
    does not answer. Raised before the first episode; the message is one line."""


class WorkerStartError(OvertakeError, RuntimeError):
    """Benchmark workers keep dying before they can run anything (a broken environment, not an
    agent); what finished before is kept."""
