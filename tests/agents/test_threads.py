"""The process-wide math settings the tests and the command line ask for."""

from __future__ import annotations

import os

import pytest

from agents.threads import MKL_CODE_PATH, reproducible_math
from experiments.headless import headless_defaults


def test_mkl_is_pinned_to_one_code_path_unless_the_caller_chose(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("MKL_CBWR", raising=False)
    reproducible_math()
    assert os.environ["MKL_CBWR"] == MKL_CODE_PATH == "AVX2"
    monkeypatch.setenv("MKL_CBWR", "COMPATIBLE")
    reproducible_math()
    headless_defaults()
    assert os.environ["MKL_CBWR"] == "COMPATIBLE"


def test_the_command_line_defaults_pin_it(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("MKL_CBWR", raising=False)
    headless_defaults()
    assert os.environ["MKL_CBWR"] == "AVX2"


def test_the_suite_runs_on_one_set_of_kernels():
    import threadpoolctl

    assert os.environ["MKL_CBWR"] == "AVX2"
    openblas = [i for i in threadpoolctl.threadpool_info() if i["internal_api"] == "openblas"]
    assert all(i["architecture"] == "Haswell" for i in openblas)
    torch = pytest.importorskip("torch")
    assert torch.backends.cpu.get_cpu_capability() in ("AVX2", "DEFAULT")
