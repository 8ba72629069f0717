"""The Markdown tables of gp_overtake_env.docs: complete, and the README regions they update."""

from __future__ import annotations

import dataclasses

import pytest

from gp_overtake_env import docs
from gp_overtake_env.config import OvertakeConfig, RewardWeights
from gp_overtake_env.env import REWARD_TERMS
from gp_overtake_env.opponents import BEHAVIORS
from gp_overtake_env.scenarios import SCENARIOS


def _rows(table: str) -> list[str]:
    return table.splitlines()[2:]


def test_every_source_entry_has_one_row():
    assert len(_rows(docs.config_table())) == len(dataclasses.fields(OvertakeConfig))
    assert len(_rows(docs.reward_table())) == len(REWARD_TERMS) == len(dataclasses.fields(RewardWeights))
    assert len(_rows(docs.behavior_table())) == len(BEHAVIORS)
    # ``blocking`` is another name of ``random``: one row for both.
    assert len(_rows(docs.scenario_table())) == len({id(s) for s in SCENARIOS.values()})
    assert "| `random` (= `blocking`) |" in docs.scenario_table()
    for name in (*REWARD_TERMS, *BEHAVIORS):
        assert f"| `{name}` |" in docs.reward_table() + docs.behavior_table()


def test_table_cells_are_markdown():
    for make_table in docs.TABLES.values():
        table = make_table()
        header = table.splitlines()[0]
        for row in _rows(table):
            assert "``" not in row and ":data:" not in row and ":class:" not in row, row
            assert row.replace("\\|", "").count("|") == header.count("|"), f"unescaped pipe in {row!r}"


def test_reward_table_shows_the_default_weights():
    rows = {row.split("|")[1].strip(): row for row in _rows(docs.reward_table())}
    assert rows["`speed`"].endswith("| 1 |") and rows["`overtake`"].endswith("| 100 |")
    assert "Δ(s − x)" in rows["`progress`"]


def test_a_field_without_a_docstring_is_an_error():
    @dataclasses.dataclass
    class Undocumented:
        documented: int = 1
        """Has one."""
        bare: int = 2

    with pytest.raises(ValueError, match="bare"):
        docs.field_docs(Undocumented)


def test_update_regions_rewrites_only_the_marked_text():
    begin, end = docs.markers("reward")
    text = f"intro\n{begin}\nold table\n{end}\noutro\n"
    new = docs.update_regions(text, ["reward"])
    assert new == f"intro\n{docs.region('reward')}\noutro\n"
    assert docs.update_regions(new, ["reward"]) == new  # idempotent
    with pytest.raises(ValueError, match="config"):
        docs.update_regions(text, ["config"])


def test_cli_check_and_write(tmp_path, capsys):
    begin, end = docs.markers("behaviors")
    path = tmp_path / "README.md"
    path.write_text(f"# x\n{begin}\nstale\n{end}\n", encoding="utf-8")
    assert docs.main(["behaviors", "--check", str(path)]) == 1
    assert docs.main(["behaviors", "--write", str(path)]) == 0
    assert docs.main(["behaviors", "--check", str(path)]) == 0
    assert docs.region("behaviors") in path.read_text(encoding="utf-8")
    assert docs.main(["--check", str(path)]) == 2  # the other regions are missing
    capsys.readouterr()
    assert docs.main(["scenarios"]) == 0
    assert capsys.readouterr().out.strip() == docs.scenario_table()
