"""Test-wide setup: headless rendering, one BLAS/torch thread per worker."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

from agents.threads import reproducible_math  # noqa: E402  (after the thread limits: it imports numpy)

reproducible_math()  # one MKL code path: the pinned episodes end the same on every machine
