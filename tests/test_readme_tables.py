"""README.md's tables of scenarios, reward terms, config keys and opponents are generated from the code."""

from __future__ import annotations

from pathlib import Path

import pytest

from gp_overtake_env import docs

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize("name", list(docs.TABLES))
def test_readme_table_is_generated_and_current(name):
    text = README.read_text(encoding="utf-8")
    begin, end = docs.markers(name)
    found = docs.find_region(text, name)
    assert found is not None, (
        f"README.md has no generated {name!r} table: add the lines\n{begin}\n{end}\n"
        f"where it belongs and run `{docs.REGEN_COMMAND}`"
    )
    assert text.count(begin) == 1 and text.count(end) == 1, (
        f"README.md marks the {name!r} table more than once"
    )
    assert found == docs.region(name), (
        f"README.md's {name!r} table is out of date with the code; run `{docs.REGEN_COMMAND}`"
    )


@pytest.mark.parametrize("name", ["families", pytest.param("paper-ablations", marks=pytest.mark.slow)])
def test_readme_experiment_table_is_current(name):
    """The family table and the ablation table (twelve deterministic paper episodes, no timings)."""
    from experiments.readme import REGEN_COMMAND, REGIONS, replace_region

    text = README.read_text(encoding="utf-8")
    assert replace_region(text, name, REGIONS[name]()) == text, (
        f"README's {name!r} table is stale: run {REGEN_COMMAND}"
    )


@pytest.mark.parametrize(
    "name",
    [
        "calibration", "difficulty", "safety-rows", "gp-ablation", "circuit-bench", "lap-times",
        "traffic-bench", "traffic-heldout",
    ],
)  # fmt: skip
def test_readme_marks_each_study_region_once(name):
    """The study tables come from runs too long for a test: only their place is checked (and who writes it)."""
    from experiments.readme import RESULT_REGIONS

    text = README.read_text(encoding="utf-8")
    begin, end = docs.markers(name)
    assert text.count(begin) == 1 and text.count(end) == 1, f"README.md must mark the {name!r} region once"
    assert name in RESULT_REGIONS and "--readme README.md" in RESULT_REGIONS[name]
