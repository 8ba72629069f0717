"""Report files from hand-made records."""

from __future__ import annotations

import csv
import dataclasses
import json

from experiments.benchmark.metrics import summarize
from experiments.benchmark.report import (
    CSV_COLUMNS,
    PLOTS,
    read_episodes_json,
    summary_markdown,
    write_report,
)
from experiments.benchmark.rollout import EpisodeRecord


def _records():
    out = []
    for i in range(100):
        out.append(
            EpisodeRecord(
                agent="gp_smpc", family="blocking", seed=i, outcome="overtaken" if i % 10 else "timeout",
                steps=40, time_to_overtake=8.0, min_clearance=0.5, act_ms_median=3.0 + i / 100,
                act_ms_p95=6.0, gp_ms_median=1.5, qp_ms_median=0.8, beta=0.95,
                coverage=[[9, 10], [8, 10]], mean_abs_da=0.2, mean_abs_ddelta=0.01,
            )
        )  # fmt: skip
        out.append(
            EpisodeRecord(
                agent="rule", family="blocking", seed=i, outcome="collision" if i < 2 else "overtaken",
                steps=60, time_to_overtake=None if i < 2 else 12.0, min_clearance=0.0 if i < 2 else 1.5,
                act_ms_median=0.03, act_ms_p95=0.05,
            )
        )  # fmt: skip
    return out


def test_summary_markdown_shows_collision_upper_bounds():
    text = summary_markdown(summarize(_records()))
    assert "| gp_smpc | 100 |" in text and "0/100 (≤3.0%)" in text
    assert "2/100 (≤7.0%)" in text, "Wilson upper bound of 2/100"
    assert "15.0% (5.0%)" in text, "violation rate 3/20 vs 1 - beta"


def test_write_report_files(tmp_path):
    records = _records()
    paths = write_report(records, tmp_path, meta={"seed": 0}, agents=["rule", "gp_smpc"])
    for name in ("episodes.csv", "episodes.json", "summary.md", "summary.json", *PLOTS):
        assert paths[name].exists() and paths[name].stat().st_size > 0
    with (tmp_path / "episodes.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == CSV_COLUMNS and len(rows) == 200
    assert rows[0]["coverage"] == "9/10 8/10" and rows[1]["coverage"] == ""
    back = read_episodes_json(tmp_path / "episodes.json")
    assert [r.to_dict() for r in back] == [r.to_dict() for r in records]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["meta"] == {"seed": 0}
    assert [s["agent"] for s in summary["summaries"]] == ["rule", "gp_smpc", "rule", "gp_smpc"]
    md = (tmp_path / "summary.md").read_text()
    assert md.index("| rule |") < md.index("| gp_smpc |"), "agent order as given"


def test_report_without_stochastic_agents_or_timings(tmp_path):
    records = [EpisodeRecord(agent="x", family="paper", seed=0, outcome="error", error="boom")]
    paths = write_report(records, tmp_path)
    assert all(paths[p].exists() for p in PLOTS)
    assert "boom" in (tmp_path / "summary.md").read_text()


def test_csv_columns_are_the_record_fields_in_the_documented_order():
    assert tuple(f.name for f in dataclasses.fields(EpisodeRecord)) == CSV_COLUMNS
    assert CSV_COLUMNS[:10] == (
        "agent", "family", "seed", "outcome", "steps", "time_to_overtake", "min_clearance", "fallbacks",
        "act_ms_median", "act_ms_p95",
    ), "the leading columns the README lists"  # fmt: skip
