"""Report files from hand-made records."""

from __future__ import annotations

import csv
import dataclasses
import json

from experiments.benchmark.metrics import summarize
from experiments.benchmark.report import (
    CSV_COLUMNS,
    PLOTS,
    TIMING_COLUMNS,
    read_records,
    summary_markdown,
    write_report,
)
from experiments.benchmark.rollout import TIMING_FIELDS, EpisodeRecord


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
    names = ("episodes.jsonl", "timings.jsonl", "episodes.csv", "timings.csv", "summary.md", "summary.json")
    for name in (*names, *PLOTS):
        assert paths[name].exists() and paths[name].stat().st_size > 0
    with (tmp_path / "episodes.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == CSV_COLUMNS and len(rows) == 200
    by_agent = {(r["agent"], r["seed"]): r for r in rows}
    assert by_agent[("gp_smpc", "0")]["coverage"] == "9/10 8/10" and by_agent[("rule", "0")]["coverage"] == ""
    back = read_records(tmp_path)
    key = lambda r: (r.agent, r.family, r.seed)  # noqa: E731
    assert [r.to_dict() for r in back] == [r.to_dict() for r in sorted(records, key=key)], "timings rejoined"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["meta"] == {"seed": 0}
    assert [s["agent"] for s in summary["summaries"]] == ["rule", "gp_smpc", "rule", "gp_smpc"]
    assert {(s["n"], s["episodes"], s["errors"]) for s in summary["summaries"]} == {(100, 100, 0)}
    md = (tmp_path / "summary.md").read_text()
    assert md.index("| rule |") < md.index("| gp_smpc |"), "agent order as given"


def test_report_without_stochastic_agents_or_timings(tmp_path):
    records = [EpisodeRecord(agent="x", family="paper", seed=0, outcome="error", error="boom")]
    paths = write_report(records, tmp_path)
    assert all(paths[p].exists() for p in PLOTS)
    assert "boom" in (tmp_path / "summary.md").read_text()


def test_csv_columns_are_the_record_fields_in_order_with_the_timings_apart():
    fields = tuple(f.name for f in dataclasses.fields(EpisodeRecord))
    assert tuple(f for f in fields if f not in TIMING_FIELDS) == CSV_COLUMNS
    assert CSV_COLUMNS[:8] == (
        "agent", "family", "seed", "outcome", "steps", "time_to_overtake", "min_clearance", "fallbacks",
    ), "the leading columns the README lists"  # fmt: skip
    assert ("agent", "family", "seed", *TIMING_FIELDS) == TIMING_COLUMNS
    assert not set(TIMING_FIELDS) & set(CSV_COLUMNS)


def test_result_files_do_not_change_with_the_timings_or_the_arrival_order(tmp_path):
    records = _records()
    write_report(records, tmp_path / "a", plots=False)
    again = [dataclasses.replace(r, act_ms_median=99.0, wall_s=1.0) for r in reversed(records)]
    write_report(again, tmp_path / "b", plots=False)
    for name in ("episodes.jsonl", "episodes.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "timings.csv").read_bytes() != (tmp_path / "b" / "timings.csv").read_bytes()
    line = json.loads((tmp_path / "a" / "episodes.jsonl").read_text().splitlines()[0])
    assert not set(TIMING_FIELDS) & set(line)
    timing = json.loads((tmp_path / "a" / "timings.jsonl").read_text().splitlines()[0])
    assert set(timing) == set(TIMING_COLUMNS)


def test_without_plots_no_stale_plot_survives(tmp_path):
    write_report(_records(), tmp_path)
    assert all((tmp_path / p).exists() for p in PLOTS)
    (tmp_path / "episodes.json").write_text("[]")  # the former full-record file
    write_report(_records()[:10], tmp_path, plots=False)
    assert not any((tmp_path / p).exists() for p in PLOTS)
    assert not (tmp_path / "episodes.json").exists()
