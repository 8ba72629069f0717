"""The difficulty sweep: cells set Δv and |u_y|max in the env, the sweep runs end to end, and resumes."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.episode import run_episode
from experiments import difficulty
from experiments.benchmark.families import episode_seeds, get_family
from experiments.difficulty_report import METRICS
from gp_overtake_env.errors import UnknownScenarioError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("opponent", ["blocking", "multi_blocker"])
def test_a_cell_sets_the_speed_advantage_and_the_lateral_limit_and_keeps_the_other_draws(opponent):
    cell = difficulty.Cell(opponent, 4.0, 0.8)
    family = cell.family()
    assert family.name == f"{opponent}_dv4_uy0.8"
    seeds = episode_seeds(0, family, 3)
    assert seeds == episode_seeds(0, opponent, 3), "the cells of an opponent share its seeds"
    env, base = family.make_env(), get_family(opponent).make_env()
    assert env.spec.max_episode_steps == difficulty.step_limit(4.0) == 244
    for seed in seeds:
        _, info = env.reset(seed=seed)
        _, ref = base.reset(seed=seed)
        cfg = env.unwrapped.config
        assert cfg.tv_u_max == (10.0, 0.8) and cfg.tv_u_min == (-15.0, -0.8)
        assert info["tv_state"][1] == cfg.ev_v_ref - 4.0 != ref["tv_state"][1]
        assert cfg.tv_reference_speed == cfg.ev_v_ref - 4.0
        np.testing.assert_array_equal(info["ev_state"], ref["ev_state"])
        np.testing.assert_array_equal(info["tv_state"][[0, 2, 3]], ref["tv_state"][[0, 2, 3]])
        assert cfg.tv_behavior == base.unwrapped.config.tv_behavior
        assert cfg.tv_max_switches == base.unwrapped.config.tv_max_switches
    env.close()
    base.close()


def test_the_tv_uses_the_lateral_authority_it_is_given():
    seed = episode_seeds(0, "blocking", 1)[0]
    peaks = {}
    for uy in (0.4, 1.6):
        env = difficulty.Cell("blocking", 4.0, uy).family().make_env()
        actions: list = []
        run_episode(
            env,
            agents.make("rule", env),
            seed,
            callback=lambda s, acts=actions: acts.append(s.next_info["tv_action"]),
        )
        peaks[uy] = float(np.max(np.abs(np.array(actions)[:, 1])))
        env.close()
    assert peaks[0.4] == pytest.approx(0.4) and 0.4 < peaks[1.6] <= 1.6


def test_step_limits_and_bad_values():
    assert difficulty.step_limit(2.0) == 388 and difficulty.step_limit(10.0) == 158
    assert difficulty.step_limit(30.0) == 150, "never below the registered limit"
    cells = difficulty.make_cells(["blocking"], [2, 4], [0.4, 0.8, 1.2])
    assert len(cells) == 6 and cells[0].name == "blocking_dv2_uy0.4"
    for args, message in [
        ((["paper"], [2], [0.4]), "deterministic"),
        ((["blocking"], [0], [0.4]), "must be > 0"),
        ((["blocking"], [60], [0.4]), "leaves the TV no speed"),
        ((["blocking"], [2], [0.0]), "must be > 0"),
        ((["nope"], [2], [0.4]), "unknown family"),
    ]:
        with pytest.raises(ValueError, match=message):
            difficulty.make_cells(*args)
    with pytest.raises(UnknownScenarioError, match="unknown parameter 'speed=3'"):
        gym.make("Overtake-v0", scenario="blocking[speed=3]")


def _readme(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(
        "intro\n\n<!-- BEGIN generated:difficulty -->\nold\n<!-- END generated:difficulty -->\nend\n"
    )
    return readme


def test_a_tiny_sweep_runs_end_to_end_writes_its_outputs_and_resumes(tmp_path, capsys, monkeypatch):
    # Others edit the agents while this runs: a changed fingerprint would (rightly) refuse the resume.
    monkeypatch.setattr("experiments.benchmark.study.code_fingerprint", lambda: "fixed")
    out, readme = tmp_path / "sweep", _readme(tmp_path)
    argv = ["--dv", "4", "--uy", "0.8", "--episodes", "2", "--agents", "rule,idle", "--workers", "0",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert difficulty.main([*argv, "--readme", str(readme)]) == 0
    table = capsys.readouterr().out
    assert "| blocking | 4 | 0.8 | 2 | 100 | 0 | 2/0/0 (0.5) |" in table, "rule always passes, idle never"
    for name in ("difficulty.md", "difficulty.csv", "paired.csv", "summary.md", "episodes.jsonl"):
        assert (out / name).stat().st_size > 0, name
    for metric in METRICS:
        assert (out / f"difficulty_{metric}.png").stat().st_size > 0
    with (out / "paired.csv").open(newline="") as fh:
        (row,) = list(csv.DictReader(fh))
    assert (row["a"], row["b"], row["wins"], row["losses"], row["ties"]) == ("rule", "idle", "2", "0", "0")
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert {r["family"] for r in records} == {"blocking_dv4_uy0.8"} and len(records) == 4
    text = readme.read_text()
    assert (
        "old" not in text
        and "| blocking | 4 | 0.8 | 2 | 100 | 0 | 2/0/0 (0.5) |" in text
        and text.endswith("end\n")
    )
    run = json.loads((out / "run.json").read_text())
    assert run["families"][0]["scenario"] == "blocking[speed_advantage=4]"
    assert difficulty.main([*argv, "--resume", "--no-plots"]) == 0
    assert "resuming: 4 of 4 done" in capsys.readouterr().out
    (out / "difficulty.md").unlink()
    assert difficulty.main([*argv, "--report-only", "--no-plots"]) == 0, "rewrites the outputs, runs nothing"
    assert "report only: 4 of 4" in capsys.readouterr().out and (out / "difficulty.md").is_file()
    assert difficulty.main([*argv[:-3], "--out", str(tmp_path / "empty"), "--report-only"]) == 2
    journal = (out / "episodes.jsonl").read_bytes()
    assert difficulty.main([*argv[2:], "--report-only", "--no-plots"]) == 2, "the run's --dv left out"
    assert "was made with other parameters: families" in capsys.readouterr().err
    assert (out / "episodes.jsonl").read_bytes() == journal, "a report of another plan rewrote the journal"
    other = ["--uy" if a == "--uy" else a for a in argv]
    other[other.index("--uy") + 1] = "1.2"
    assert difficulty.main([*other, "--resume", "--no-plots"]) == 2
    assert "parameters differ" in capsys.readouterr().err


def test_bad_flags_exit_2(tmp_path, capsys):
    for argv in (
        ["--dv", "0"],
        ["--uy", "x"],
        ["--opponents", "paper"],
        ["--agents", "rule:hard", "--out", str(tmp_path / "o")],
        [
            "--agents",
            "mpc",
            "--agent-options",
            '{"mpc": {"tolerated_slak": 0.1}}',
            "--out",
            str(tmp_path / "p"),
        ],
        ["--agents", "mpc", "--agent-options", "[1]", "--out", str(tmp_path / "q")],
    ):
        try:
            code = difficulty.main([*argv, "--episodes", "1", "--workers", "0", "--no-progress"])
        except SystemExit as exc:
            code = exc.code
        assert code == 2, argv
    err = capsys.readouterr().err
    assert "no option soft_collision" in err and "unknown option(s) ['tolerated_slak']" in err
    assert "--agent-options must be a JSON object of objects" in err
    assert not (tmp_path / "p" / "episodes.jsonl").exists(), "refused before any episode ran"


def test_agent_options_reach_the_agents_and_the_run_record(tmp_path):
    """``--agent-options`` as for ``gp-overtake bench``: per agent (or entry), recorded in run.json."""
    import json

    out = tmp_path / "run"
    argv = ["--dv", "10", "--uy", "1.6", "--opponents", "multi_blocker", "--agents", "mpc,mpc:soft"]
    options = '{"mpc": {"tolerated_slack": 0.1}, "mpc:soft": {"beta": 0.9}}'
    code = difficulty.main(
        [
            *argv,
            "--agent-options",
            options,
            "--episodes",
            "1",
            "--workers",
            "0",
            "--out",
            str(out),
            "--no-plots",
        ]
    )
    assert code == 0
    recorded = {a["label"]: a["options"] for a in json.loads((out / "run.json").read_text())["agents"]}
    assert recorded == {
        "mpc": {"tolerated_slack": 0.1},
        "mpc[soft]": {"tolerated_slack": 0.1, "beta": 0.9, "soft_collision": True},
    }


@pytest.mark.slow
def test_the_cells_reach_spawned_workers(tmp_path):
    """The cells are not registered families: they travel with the tasks to the pool's workers."""
    out = tmp_path / "pool"
    argv = ["--dv", "6", "--uy", "1.2", "--episodes", "2", "--agents", "rule", "--workers", "1", "--out", str(out),
            "--no-progress", "--no-plots"]  # fmt: skip
    assert difficulty.main(argv) == 0
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["outcome"] for r in records] == ["overtaken", "overtaken"] and not any(
        r["error"] for r in records
    )
    shutil.rmtree(out)
