"""``scripts/bit_identity.py``: a seeded episode is recorded the same twice; one ulp is a difference."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bit_identity.py"


@pytest.fixture(scope="module")
def bit_identity():
    spec = importlib.util.spec_from_file_location("bit_identity", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_ulp_or_a_missing_step_is_a_difference(bit_identity):
    rng = np.random.default_rng(0)
    reference = {"case/1/actions": rng.normal(size=(30, 2)), "case/1/ev": rng.normal(size=(31, 4))}
    same = {key: value.copy() for key, value in reference.items()}
    assert bit_identity.differences(reference, same) == []
    nudged = {key: value.copy() for key, value in reference.items()}
    nudged["case/1/actions"][17, 1] = np.nextafter(nudged["case/1/actions"][17, 1], np.inf)
    assert bit_identity.differences(reference, nudged) == [
        "case/1/actions: first differs at row 17 (30 rows recorded, 30 now)"
    ]
    signed = {key: value.copy() for key, value in reference.items()}
    reference["case/1/ev"][3, 0], signed["case/1/ev"][3, 0] = 0.0, -0.0  # equal as numbers, not as bits
    assert len(bit_identity.differences(reference, signed)) == 1
    shorter = {"case/1/actions": reference["case/1/actions"][:29], "case/1/ev": reference["case/1/ev"]}
    assert bit_identity.differences(reference, shorter)[0].endswith("(30 rows recorded, 29 now)")
    assert bit_identity.differences(reference, {}) == [
        "case/1/actions: not recorded now",
        "case/1/ev: not recorded now",
    ]


def test_a_recorded_episode_compares_identical_with_itself(bit_identity, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(bit_identity, "CASES", (("paper_mpc", "paper", "mpc", {}, 1),))
    path = tmp_path / "episodes.npz"
    assert bit_identity.main(["record", str(path)]) == 0
    assert bit_identity.main(["compare", str(path)]) == 0
    assert "IDENTICAL" in capsys.readouterr().out
    # The same episode with another option is not the same episode.
    monkeypatch.setattr(bit_identity, "CASES", (("paper_mpc", "paper", "mpc", {"soft_collision": True}, 1),))
    assert bit_identity.main(["compare", str(path)]) == 1
