"""The paper reproduction (``experiments.paper``): its summary of an episode and the command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments import paper
from gp_overtake_env.geometry import ev_pose, rectangle_clearance, tv_pose


@pytest.fixture(scope="module")
def mpc_run():
    return paper.run_paper_episode("mpc", {}, seed=0, render=False)


def test_summary_of_an_mpc_episode(mpc_run):
    episode, config = mpc_run
    summary = paper.summarize(episode, config)
    assert summary["outcome"] == episode.outcome == "overtaken"
    assert summary["steps"] == episode.steps == summary["overtaken_step"]
    assert summary["cases"] == "".join(d.case for d in episode.diagnostics)
    assert len(summary["cases"]) == episode.steps
    # The pass: the first state where the EV's centre is level with the TV's, on the side of d - y.
    k = summary["pass_step"]
    ev, tv = episode.ev_states, episode.tv_states
    assert ev[k, 0] >= tv[k, 0] and (k == 0 or ev[k - 1, 0] < tv[k - 1, 0])
    assert summary["pass_side"] == ("left" if ev[k, 1] > tv[k, 2] else "right")
    clearances = [
        rectangle_clearance(ev_pose(e), tv_pose(t), config.veh_length, config.veh_width)
        for e, t in zip(ev, tv, strict=True)
    ]
    assert summary["min_clearance_m"] == pytest.approx(min(clearances)) and summary["min_clearance_m"] > 0
    assert summary["speed_min"] == pytest.approx(ev[:, 3].min())
    total = summary["timing_ms"]["total"]
    assert 0 < total["median"] <= total["p95"] <= total["p99"] <= total["max"]
    markdown = paper.summary_markdown(summary)
    assert f"| overtake complete (s - x >= l_veh) at step | {episode.steps} |" in markdown


def test_no_frames_without_render(mpc_run):
    episode, _ = mpc_run
    assert episode.frames == [] and len(episode.diagnostics) == episode.steps


@pytest.mark.slow
def test_paper_command_end_to_end(tmp_path, capsys):
    out = tmp_path / "paper"
    assert paper.main(["--agent", "mpc", "--out", str(out), "--no-video", "--shots", "5,20"]) == 0
    for name in ("shots.png", "states.png", "summary.md", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "overtaken" and summary["figures"]["video"] is None
    assert "mpc on the paper scenario" in capsys.readouterr().out


@pytest.mark.slow
def test_paper_video_frames_come_from_the_episode(tmp_path):
    episode, config = paper.run_paper_episode("mpc", {}, seed=0, render=True)
    assert len(episode.frames) == episode.steps + 1
    assert np.asarray(episode.frames[0]).ndim == 3


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv",
    [["--agent", "rule", "--family", "noisy", "--seed", "3"], ["--agent", "idle", "--scenario", "weaver"]],
)
def test_paper_command_films_any_agent_on_any_family_or_scenario(argv, tmp_path, capsys):
    out = tmp_path / "film"
    code = paper.main([*argv, "--out", str(out), "--no-video", "--shots", "2,10"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == (0 if summary["outcome"] == "overtaken" else 1)
    for name in ("shots.png", "states.png", "summary.md"):
        assert (out / name).stat().st_size > 0, name
    assert summary["cases"] is None and summary["qp_failures"] is None, "what the agent does not report"
    assert summary["timing_ms"]["total"]["median"] > 0, "the act time stands in for the total"
    where = "the noisy family" if "--family" in argv else "the weaver scenario"
    assert summary["where"] == where and f"{argv[1]} on {where}" in capsys.readouterr().out


def test_paper_command_rejects_unknown_names_in_one_line(tmp_path, capsys):
    for argv in (["--agent", "nope"], ["--family", "nope"], ["--scenario", "nope"]):
        with pytest.raises(SystemExit) as exit_info:
            paper.main([*argv, "--out", str(tmp_path)])
        assert exit_info.value.code == 2 and "unknown" in capsys.readouterr().err
