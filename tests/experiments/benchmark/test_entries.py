"""Agent entries with variants (``gp_smpc:hard``): parsing, errors, labels, and soft vs hard rows in a run."""

from __future__ import annotations

import json

import pytest

import agents
from experiments.benchmark import cli
from experiments.benchmark.entries import AgentEntry, AgentEntryError, parse_entry, resolve_entries
from experiments.benchmark.families import get_family
from experiments.benchmark.metrics import summarize
from experiments.benchmark.report import summary_markdown
from experiments.benchmark.runner import agent_labels, make_tasks, run_benchmark


def test_hard_entry_parses_and_builds_an_agent_with_hard_rows():
    entry = parse_entry("gp_smpc:hard")
    assert (entry.name, entry.variant, entry.label, entry.spec) == (
        "gp_smpc",
        "hard",
        "gp_smpc[hard]",
        "gp_smpc:hard",
    )
    assert dict(entry.options) == {"soft_collision": False}
    env = get_family("paper").make_env()
    hard = agents.make(entry.name, env, **entry.options)
    default = agents.make("gp_smpc", env)
    soft = agents.make("gp_smpc", env, **parse_entry("gp_smpc:soft").options)
    assert hard.options.qp.soft_collision is False and default.options.qp.soft_collision is None
    assert hard.qp.soft_collision is False and default.qp.soft_collision is False  # hard by default
    assert soft.qp.soft_collision is True
    assert dict(parse_entry("mpc:soft", {"beta": 0.9}).options) == {"beta": 0.9, "soft_collision": True}
    plain = parse_entry("rule")
    assert plain == AgentEntry("rule") and plain.label == "rule"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("gp_smpc:nope", "unknown variant 'nope'.*valid variants are: hard"),
        ("rule:hard", "agent 'rule' has no option soft_collision"),
        ("gp_smpc:", "bad agent entry"),
        (":hard", "bad agent entry"),
        ("gp_smpc:hard:soft", "bad agent entry"),
    ],
)
def test_bad_entries_raise_a_clear_error(text, message):
    with pytest.raises(AgentEntryError, match=message):
        parse_entry(text)
    assert issubclass(AgentEntryError, ValueError)


def test_options_per_name_and_per_entry_and_their_conflicts():
    entries = resolve_entries(
        ["gp_smpc", "gp_smpc:hard"], {"gp_smpc": {"beta": 0.99}, "gp_smpc:hard": {"n_samples": 10}}
    )
    assert [dict(e.options) for e in entries] == [
        {"beta": 0.99}, {"beta": 0.99, "n_samples": 10, "soft_collision": False},
    ]  # fmt: skip
    assert entries[1].user_options() == {"beta": 0.99, "n_samples": 10}
    with pytest.raises(
        AgentEntryError, match="sets soft_collision=False, but its options say soft_collision=True"
    ):
        resolve_entries(["gp_smpc:hard"], {"gp_smpc": {"soft_collision": True}})
    with pytest.raises(AgentEntryError, match="more than once: mpc:hard"):
        resolve_entries(["mpc:hard", "mpc:hard"])
    with pytest.raises(AgentEntryError, match="not run: mpc:hard"):
        resolve_entries(["mpc"], {"mpc:hard": {"beta": 0.9}})


def test_labels_and_tasks_of_entries():
    entries = resolve_entries(["mpc", "mpc:hard"])
    assert agent_labels(entries) == ["mpc", "mpc[hard]"]
    assert agent_labels([("mpc", {}), ("mpc", {"beta": 0.9})]) == ["mpc{}", 'mpc{"beta": 0.9}'], "as before"
    tasks = make_tasks(["mpc:hard"], ["paper"], 1, 0)
    assert tasks[0].label == "mpc[hard]" and dict(tasks[0].options) == {"soft_collision": False}


def test_soft_and_hard_rows_side_by_side_in_records_and_report():
    records = run_benchmark(["mpc:soft", "mpc"], ["paper"], episodes=1, workers=0, progress=False)
    by_label = {r.agent: r for r in records}
    assert by_label["mpc[soft]"].collision_rows == "soft" and by_label["mpc"].collision_rows == "hard"
    assert (
        by_label["mpc[soft]"].agent_options == {"soft_collision": True}
        and by_label["mpc"].agent_options == {}
    )
    # Hard rows: a plan has slack only where the QP had no solution and the recovery planned the
    # least violation; that is a counted QP failure and, above 5 cm, a planned violation.
    hard = by_label["mpc"]
    assert hard.max_slack < 1e-9 or hard.qp_failures > 0
    assert hard.planned_violation == (hard.max_slack > 0.05)
    text = summary_markdown(summarize(records))
    row = next(line for line in text.splitlines() if line.startswith("| mpc |"))
    assert "| hard |" in row and "QP fail /step (eps.)" in text
    assert f"({hard.qp_failures > 0:d}/1)" in row.split("| hard |")[1]
    assert "| soft |" in next(line for line in text.splitlines() if line.startswith("| mpc[soft] |"))


def test_the_bench_command_takes_entries(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(
        "experiments.benchmark.sweep.code_fingerprint", lambda: "fixed"
    )  # code edited meanwhile
    out = tmp_path / "run"
    argv = ["--agents", "mpc,mpc:hard", "--families", "paper", "--episodes", "1", "--out", str(out)]
    argv += ["--workers", "0", "--no-progress", "--no-plots"]
    assert cli.main(argv) == 0
    stdout = capsys.readouterr().out
    assert "| mpc[hard] |" in stdout
    run = json.loads((out / "run.json").read_text())
    assert run["agents"][1] == {
        "label": "mpc[hard]",
        "name": "mpc",
        "options": {"soft_collision": False},
        "entry": "mpc:hard",
    }
    assert cli.main(["--out", str(out), "--resume", "--no-progress", "--no-plots", "--workers", "0"]) == 0
    assert "resuming: 2 of 2 episodes done" in capsys.readouterr().out, "the entries come back from run.json"
    with pytest.raises(cli.UsageError, match="unknown variant"):
        cli.select_entries(cli.parse_args(["--agents", "mpc:firm"]))
    with pytest.raises(cli.UsageError, match="no option soft_collision"):
        cli.select_entries(cli.parse_args(["--agents", "idle:hard"]))
    with pytest.raises(cli.UsageError, match="unknown agent 'nope'"):
        cli.select_entries(cli.parse_args(["--agents", "nope:hard"]))
