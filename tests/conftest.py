"""Test-wide setup: headless rendering, one BLAS/torch thread per worker."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
# One set of math kernels on every x86 machine with AVX2, AVX-512 ones included, set before numpy
# and torch load (the suite pins chaotic episodes: a rounding difference changes their outcome):
# OpenBLAS' and numpy's own SIMD loops, torch's ATen kernels; MKL below (agents.threads).
KERNELS = {
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "avx2",
}
for _key, _value in KERNELS.items():
    os.environ.setdefault(_key, _value)

from agents.threads import reproducible_math  # noqa: E402  (after the thread limits: it imports numpy)

reproducible_math()  # one MKL code path: the pinned episodes end the same on every machine
