"""``gp-overtake bench`` (:mod:`experiments.benchmark.cli`): end to end via the script, flags, agent selection."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import agents
from experiments.benchmark import cli
from experiments.benchmark.report import PLOTS

ROOT = Path(__file__).resolve().parents[3]
SCRIPT = ROOT / "scripts" / "benchmark.py"
REQUIRED_COLUMNS = (
    "agent", "family", "seed", "outcome", "steps", "time_to_overtake", "min_clearance", "fallbacks",
    "act_ms_median", "act_ms_p95",
)  # fmt: skip


@pytest.mark.slow
def test_cli_end_to_end(tmp_path):
    out = tmp_path / "bench"
    env = {**os.environ, "SDL_VIDEODRIVER": "offscreen", "MPLBACKEND": "Agg"}
    cmd = [
        sys.executable, str(SCRIPT), "--agents", "rule,idle", "--families", "blocking,passive",
        "--episodes", "2", "--seed", "3", "--workers", "1", "--out", str(out), "--no-progress",
        "--agent-options", json.dumps({"rule": {"clearance": 1.2}}),
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "| rule |" in proc.stdout and "| idle |" in proc.stdout, "prints the summary table"
    for name in ("episodes.csv", "episodes.json", "summary.md", "summary.json", *PLOTS):
        assert (out / name).stat().st_size > 0, name
    with (out / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert set(REQUIRED_COLUMNS) <= set(rows[0])
    assert len(rows) == 2 * 2 * 2
    assert {r["agent"] for r in rows} == {"rule", "idle"}
    assert {r["family"] for r in rows} == {"blocking", "passive"}
    for r in rows:
        assert json.loads(r["agent_options"]) == ({"clearance": 1.2} if r["agent"] == "rule" else {})
    records = json.loads((out / "episodes.json").read_text())
    assert len(records) == 8 and {"coverage", "error", "qp_failures"} <= set(records[0])
    summary = (out / "summary.md").read_text()
    assert "## blocking" in summary and "## passive" in summary and "## all" in summary
    assert "0/2 (≤100.0%)" in summary, "collision rate with its rule-of-three bound"


def test_cli_parses_the_documented_flags():
    args = cli.parse_args(
        ["--agents", "gp_smpc,mpc", "--families", "blocking,noisy", "--episodes", "5", "--seed", "2",
         "--workers", "3", "--backend", "ray", "--address", "auto", "--out", "x",
         "--agent-options", '{"gp_smpc": {"beta": 0.99}}']
    )  # fmt: skip
    assert args.agents == ["gp_smpc", "mpc"] and args.families == ["blocking", "noisy"]
    assert (args.episodes, args.seed, args.workers, args.backend, args.address) == (5, 2, 3, "ray", "auto")
    assert args.agent_options == {"gp_smpc": {"beta": 0.99}} and args.out == Path("x")
    defaults = cli.parse_args([])
    assert defaults.agents is None and defaults.families is None and defaults.episodes == 100
    assert defaults.seed == 0 and defaults.backend == "pool" and defaults.workers is None
    with pytest.raises(SystemExit):
        cli.parse_args(["--agent-options", "[1, 2]"])


def test_default_agents_skip_unbuildable_ones_explicit_ones_fail(monkeypatch, capsys):
    monkeypatch.setitem(agents.AGENTS, "unbuildable_test", "experiments.benchmark.testing:UnbuildableAgent")
    names = cli.select_agents(cli.parse_args([]))
    assert "unbuildable_test" not in names and {"rule", "idle", "mpc"} <= set(names)
    assert "skipping agent 'unbuildable_test'" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="unbuildable_test.*cannot be built"):
        cli.select_agents(cli.parse_args(["--agents", "rule,unbuildable_test"]))
    with pytest.raises(SystemExit, match="unknown agent"):
        cli.select_agents(cli.parse_args(["--agents", "rule,nope"]))
    with pytest.raises(SystemExit, match="cannot be built.*valid options"):
        cli.select_agents(cli.parse_args(["--agents", "rule", "--agent-options", '{"rule": {"nope": 1}}']))
