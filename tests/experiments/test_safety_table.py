"""The soft-vs-hard safety table counts what the records say, per family and entry."""

from __future__ import annotations

from experiments.benchmark.rollout import EpisodeRecord
from experiments.safety_table import safety_table


def test_counts_per_family_and_entry():
    records = [
        EpisodeRecord(
            agent="gp_smpc", family="blocking", seed=1, outcome="overtaken", planned_violation=True
        ),
        EpisodeRecord(agent="gp_smpc", family="blocking", seed=2, outcome="collision"),
        EpisodeRecord(agent="gp_smpc[hard]", family="blocking", seed=1, outcome="overtaken", qp_failures=3),
        EpisodeRecord(agent="gp_smpc[hard]", family="blocking", seed=2, outcome="off_road", near_miss=True),
        EpisodeRecord(agent="gp_smpc[hard]", family="blocking", seed=3, outcome="error"),
    ]
    table = safety_table(records)
    row = next(line for line in table.splitlines() if line.startswith("| blocking"))
    soft, hard = (cell.strip() for cell in row.split("|")[2:4])
    assert soft == "1 / 1 / 0 / 1 / 0 / 0 (n 2)"
    assert hard == "1 / 0 / 1 / 0 / 1 / 1 (n 2)"  # the error episode is no trial
    assert "`gp_smpc[hard]`" in table.splitlines()[0]
