"""Every benchmark record carries its calibration table; the metrics and the report aggregate it per k."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import agents
from agents.episode import run_episode
from experiments.benchmark.calibration import MIN_GP_POINTS
from experiments.benchmark.calibration_report import calibration_markdown, overview_rows, verdicts
from experiments.benchmark.families import get_family
from experiments.benchmark.metrics import summarize
from experiments.benchmark.report import PLOTS, write_report
from experiments.benchmark.rollout import EpisodeRecord, record_episode


def test_a_record_without_a_gp_counts_every_step():
    rec = record_episode("smpc_fixed", {}, "blocking", 4)
    assert rec.calibration is not None and len(rec.calibration) == 10
    data = json.loads(json.dumps(rec.to_dict()))
    assert EpisodeRecord.from_dict(data).calibration == rec.calibration
    for (covered, total), row in zip(rec.coverage, rec.calibration, strict=True):
        n, out90, out95, out99, zx2, zy2 = row
        assert all(isinstance(v, int) for v in row[:4]) and all(isinstance(v, float) for v in row[4:])
        assert n == total, "no GP: the same entries as the coverage at the agent's own beta"
        assert out95 == total - covered, "smpc_fixed's beta is 0.95"
        assert out99 <= out95 <= out90 <= n and zx2 >= 0 and zy2 >= 0
    assert rec.calibration[0][0] == rec.steps


def test_a_gp_record_counts_only_steps_with_20_gp_points():
    family = get_family("paper")
    env = family.make_env()
    episode = run_episode(env, agents.make("gp_smpc", env), 0, keep_diagnostics=True)
    env.close()
    sizes = np.array([d.gp_size for d in episode.diagnostics])
    assert sizes.max() >= MIN_GP_POINTS > sizes.min(), "the episode must cross the threshold to test it"
    rec = record_episode("gp_smpc", {}, "paper", 0)
    assert rec.steps == episode.steps
    counted = np.flatnonzero(sizes >= MIN_GP_POINTS)
    expected = [int(np.sum(counted + k <= rec.steps)) for k in range(1, 11)]
    assert [row[0] for row in rec.calibration] == expected
    assert rec.calibration[0][0] < rec.coverage[0][1], "fewer entries than the unfiltered coverage"


def test_a_deterministic_prediction_has_no_table():
    assert record_episode("mpc", {}, "paper", 0).calibration is None
    assert record_episode("rule", {}, "paper", 0).calibration is None


def _records():
    out = []
    for i in range(20):
        # 100 entries per k: 10 outside at 0.9, 5 at 0.95, 1 at 0.99; z^2 sums of 100 (RMS 1) and 400 (RMS 2).
        table = [[100, 10, 5, 1, 100.0, 400.0] for _ in range(3)]
        table[2] = [100, 30, 20, 10, 100.0, 400.0]  # overconfident at k = 3
        out.append(
            EpisodeRecord(agent="gp_smpc", family="blocking", seed=i, outcome="overtaken", steps=50,
                          beta=0.95, coverage=[[95, 100]] * 3, calibration=table, collision_rows="soft")
        )  # fmt: skip
        out.append(EpisodeRecord(agent="rule", family="blocking", seed=i, outcome="overtaken", steps=50))
    return out


def test_summaries_pool_the_tables_per_k_with_intervals():
    (gp, rule) = summarize(_records())
    assert rule.calibration == [] and gp.collision_rows == "soft" and rule.collision_rows is None
    assert [c.k for c in gp.calibration] == [1, 2, 3] and gp.calibration[0].n == 2000
    first = gp.calibration[0]
    assert first.violation["0.95"].k == 100 and first.violation["0.95"].rate == pytest.approx(0.05)
    assert first.violation["0.9"].lo < 0.1 < first.violation["0.9"].hi
    assert first.rms_zx == pytest.approx(1.0) and first.rms_zy == pytest.approx(2.0)
    assert gp.calibration[2].violation["0.99"].rate == pytest.approx(0.1)
    assert [v.text() for v in verdicts(gp)] == ["fail (above at k=3)"] * 3


def test_report_writes_the_calibration_table_csv_and_figures(tmp_path):
    records = _records()
    paths = write_report(records, tmp_path, agents=["gp_smpc", "rule"])
    for name in ("calibration.csv", *PLOTS):
        assert paths[name].stat().st_size > 0, name
    with (tmp_path / "calibration.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 and {r["agent"] for r in rows} == {"gp_smpc"}, "per k; rule has no table"
    assert float(rows[2]["share_0.95"]) == pytest.approx(0.2) and rows[0]["n"] == "2000"
    summary = (tmp_path / "summary.md").read_text()
    assert "Calibration of the TV prediction" in summary and "| gp_smpc | 3 | 2000 | 30.0 [" in summary
    assert "β = 0.95: fail (above at k=3)" in summary
    text = calibration_markdown(summarize(records))
    assert text.count("| gp_smpc |") == 3
    assert overview_rows(summarize(records))[0][3] == "5 5 20"
    write_report(records, tmp_path, plots=False)
    assert not (tmp_path / "calibration.png").exists() and (tmp_path / "calibration.csv").exists()


def test_the_opponents_not_yet_passed_have_their_own_table():
    # One opponent: the episode ends when it is passed, so every prediction is of one still ahead.
    one = record_episode("smpc_fixed", {}, "blocking", 4)
    assert one.calibration_ahead == one.calibration
    # A train of three: the passed ones are still predicted, and are left out of calibration_ahead.
    family = get_family("train")
    env = family.make_env()
    episode = run_episode(env, agents.make("smpc_fixed", env), 7, keep_diagnostics=True)
    env.close()
    rec = record_episode("smpc_fixed", {}, "train", 7)
    assert rec.outcome == episode.outcome == "overtaken"
    s, x = episode.ev_states[:-1, 0], episode.opponent_states[:-1, :, 0]
    rough = np.array([d.opponent_rough for d in episode.diagnostics])
    ahead = (s[:, None] - x < 5.0) & ~rough  # veh_length 5 m; rough stand-ins are never counted
    counted = ~rough
    for k in (1, 5):
        in_episode = np.arange(episode.steps) + k <= episode.steps
        assert rec.calibration[k - 1][0] == int((counted & in_episode[:, None]).sum())
        assert rec.calibration_ahead[k - 1][0] == int((ahead & in_episode[:, None]).sum())
    assert rec.calibration_ahead[0][0] < rec.calibration[0][0], "passed opponents were predicted"
    (summary,) = summarize([rec])
    assert [c.n for c in summary.calibration_ahead] == [row[0] for row in rec.calibration_ahead]
