"""Thread limits for BLAS/OpenMP and torch, always scoped or explicit.

At the controller's problem sizes (matrices of a few hundred rows) extra threads only cost, and
in a pool of benchmark workers they compete with the other workers. Building an agent changes
no process-wide setting. The MPC agents limit the threads *during each control step* only
(option ``threads``, a :class:`ThreadScope`), and restore them before returning. A caller that
wants a limit for longer asks for it::

    with agents.limit_threads(1):
        run_episode(env, agent, seed=0)

or calls ``limit_threads(1)`` without ``with`` in a worker process that should stay pinned (the
benchmark's workers do).
"""

from __future__ import annotations

import os
import sys
from types import TracebackType
from typing import Any

MKL_CODE_PATH = "AVX2"
"""MKL's code path for :func:`reproducible_math` (``MKL_CBWR``): one every x86 machine here has."""


def reproducible_math() -> None:
    """Pin MKL (torch's BLAS and LAPACK: the GP sampler's kernel matmul and triangular solve) to
    one code path, ``MKL_CBWR=AVX2``, unless the caller set ``MKL_CBWR``; effective when set
    before MKL's first call. By default MKL picks its kernels per CPU and data alignment, and an
    episode is chaotic: a 1e-16 difference in a sample grows into another outcome (measured: two
    of the suite's pinned traffic and circuit episodes ended differently on two VMs of the same
    kind, 2026-12-24). The tests and the command line call it; the library itself sets nothing
    process-wide.
    """
    os.environ.setdefault("MKL_CBWR", MKL_CODE_PATH)


class ThreadScope:
    """A reusable, cheap scope: ``with scope:`` limits the threads to ``n`` and restores them after.

    threadpoolctl's library scan (the costly part) happens once, at the first use, when the agent
    has loaded what it needs; each later entry only sets and restores the limits. ``n=None``
    makes it a no-op.
    """

    def __init__(self, n: int | None) -> None:
        if n is not None and n < 1:
            raise ValueError(f"thread limit must be >= 1 or None, got {n}")
        self.n = n
        self._controller: Any = None
        self._active: Any = None
        self._torch_before: int | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {"n": self.n, "_controller": None, "_active": None, "_torch_before": None}

    def apply(self) -> None:
        """Set the limits (what entering the scope does)."""
        if self.n is None:
            return
        if self._controller is None:
            import threadpoolctl

            self._controller = threadpoolctl.ThreadpoolController()
        torch = sys.modules.get("torch")  # only touch torch if something already imported it
        # Read torch's count first: limiting its OpenMP runtime below can change what it reports.
        self._torch_before = None if torch is None else torch.get_num_threads()
        self._active = self._controller.limit(limits=self.n)
        if torch is not None and self._torch_before != self.n:
            torch.set_num_threads(self.n)

    def restore(self) -> None:
        """Put the previous limits back (what leaving the scope does)."""
        if self._active is not None:
            self._active.restore_original_limits()
            self._active = None
        torch = sys.modules.get("torch")
        if torch is not None and self._torch_before is not None:
            torch.set_num_threads(self._torch_before)
            self._torch_before = None

    def __enter__(self) -> ThreadScope:
        self.apply()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.restore()


class limit_threads(ThreadScope):  # noqa: N801 - used like a function, as threadpoolctl.threadpool_limits
    """Limit BLAS/OpenMP (via threadpoolctl) and torch, if it is loaded, to ``n`` threads.

    Takes effect at construction; as a context manager it restores the previous limits on exit.
    """

    def __init__(self, n: int = 1) -> None:
        super().__init__(n)
        self.apply()

    def __enter__(self) -> limit_threads:
        return self  # already applied
