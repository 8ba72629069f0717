"""``gp-overtake bench`` (:mod:`experiments.benchmark.cli`, :mod:`~experiments.benchmark.sweep`).

End to end via the script, the flags and their exit statuses, agent selection, and what a long
sweep needs: records kept as they arrive, interrupt and resume, refusing to overwrite a run,
comparing two runs. The fast tests run in this process (``--workers 0``); those that start
workers or Ray, or signal a subprocess, are ``slow``.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import agents
from experiments.benchmark import cli
from experiments.benchmark.report import PLOTS
from experiments.benchmark.store import RunStore

ROOT = Path(__file__).resolve().parents[3]
SCRIPT = ROOT / "scripts" / "benchmark.py"
REQUIRED_COLUMNS = (
    "agent", "family", "seed", "outcome", "steps", "time_to_overtake", "min_clearance", "fallbacks",
)  # fmt: skip
SMALL = ["--agents", "rule,idle", "--families", "blocking,paper", "--episodes", "2", "--seed", "3"]
FAST = ["--workers", "0", "--no-progress", "--no-plots"]


def _bench(argv, capsys=None):
    """``cli.main(argv)`` -> (exit status, stdout, stderr); argparse's own exits included."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    if capsys is None:
        return code, "", ""
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _lines(path):
    return path.read_text().splitlines()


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
    names = ("episodes.jsonl", "timings.jsonl", "episodes.csv", "timings.csv", "summary.md", "summary.json")
    for name in (*names, "run.json", *PLOTS):
        assert (out / name).stat().st_size > 0, name
    with (out / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert set(REQUIRED_COLUMNS) <= set(rows[0]) and "act_ms_median" not in rows[0]
    assert len(rows) == 2 * 2 * 2
    assert {r["agent"] for r in rows} == {"rule", "idle"}
    assert {r["family"] for r in rows} == {"blocking", "passive"}
    for r in rows:
        assert json.loads(r["agent_options"]) == ({"clearance": 1.2} if r["agent"] == "rule" else {})
    records = [json.loads(line) for line in _lines(out / "episodes.jsonl")]
    assert len(records) == 8 and {"coverage", "error", "qp_failures"} <= set(records[0])
    summary = (out / "summary.md").read_text()
    assert "## blocking" in summary and "## passive" in summary and "## all" in summary
    assert "0/2 (≤100.0%)" in summary, "collision rate with its rule-of-three bound"
    run = json.loads((out / "run.json").read_text())
    assert run["agents"][0] == {"label": "rule", "name": "rule", "options": {"clearance": 1.2}}


def test_cli_parses_the_documented_flags():
    args = cli.parse_args(
        ["--agents", "gp_smpc,mpc", "--families", "blocking,noisy", "--episodes", "5", "--seed", "2",
         "--workers", "3", "--backend", "ray", "--address", "auto", "--out", "x",
         "--agent-options", '{"gp_smpc": {"beta": 0.99}}', "--episode-timeout", "60", "--resume",
         "--retry-errors"]
    )  # fmt: skip
    assert args.agents == ["gp_smpc", "mpc"] and args.families == ["blocking", "noisy"]
    assert (args.episodes, args.seed, args.workers, args.backend, args.address) == (5, 2, 3, "ray", "auto")
    assert args.agent_options == {"gp_smpc": {"beta": 0.99}} and args.out == Path("x")
    assert args.episode_timeout == 60.0 and args.resume and args.retry_errors
    defaults = cli.parse_args([])
    assert defaults.agents is None and defaults.families is None and defaults.episodes is None
    assert defaults.seed is None and defaults.backend == "pool" and defaults.workers is None
    assert defaults.episode_timeout == 300.0 and not defaults.resume and not defaults.overwrite
    with pytest.raises(SystemExit):
        cli.parse_args(["--agent-options", "[1, 2]"])


def test_default_agents_skip_unbuildable_ones_explicit_ones_fail(monkeypatch, capsys):
    monkeypatch.setitem(agents.AGENTS, "unbuildable_test", "experiments.benchmark.testing:UnbuildableAgent")
    names = cli.select_agents(cli.parse_args([]))
    assert "unbuildable_test" not in names and {"rule", "idle", "mpc"} <= set(names)
    assert "skipping agent 'unbuildable_test'" in capsys.readouterr().err
    with pytest.raises(cli.UsageError, match="unbuildable_test.*cannot be built"):
        cli.select_agents(cli.parse_args(["--agents", "rule,unbuildable_test"]))
    with pytest.raises(cli.UsageError, match="unknown agent"):
        cli.select_agents(cli.parse_args(["--agents", "rule,nope"]))
    with pytest.raises(cli.UsageError, match="cannot be built.*valid options"):
        cli.select_agents(cli.parse_args(["--agents", "rule", "--agent-options", '{"rule": {"nope": 1}}']))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--agents", ""], "--agents is empty"),
        (["--agents", ","], "--agents is empty"),
        (["--families", ""], "--families is empty"),
        (["--agents", "rule,idle,rule"], "--agents lists rule more than once"),
        (["--families", "paper,blocking,paper"], "--families lists paper more than once"),
        (["--families", "nope"], "unknown family nope"),
        (["--chunk-size", "0"], "--chunk-size must be >= 1"),
        (["--chunk-size", "-3"], "--chunk-size must be >= 1"),
        (["--episodes", "0"], "--episodes must be >= 1"),
        (["--episode-timeout", "0"], "--episode-timeout must be > 0"),
        (["--address", "auto"], "--address is for --backend ray"),
        (["--resume", "--overwrite"], "exclude each other"),
        (["--agent-options", "{nope"], "not JSON"),
        (["--agents", "nope"], "unknown agent 'nope'"),
        (["--agents", "rule", "--agent-options", '{"rule": {"nope": 1}}'], "cannot be built"),
    ],
)
def test_usage_errors_exit_2_with_one_line_and_run_nothing(argv, message, tmp_path, capsys, monkeypatch):
    import experiments.benchmark.sweep as sweep

    monkeypatch.setattr(sweep, "run_benchmark", lambda *a, **k: pytest.fail("nothing may run"))
    code, _, err = _bench([*argv, "--out", tmp_path / "out", *FAST], capsys)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err


def test_out_is_checked_first_and_fast(tmp_path, capsys, monkeypatch):
    import experiments.benchmark.sweep as sweep

    monkeypatch.setattr(sweep, "select_entries", lambda *a: pytest.fail("checked --out before the agents"))
    afile = tmp_path / "file"
    afile.write_text("x")
    for out, message in ((afile, "is a file, not a directory"), (afile / "sub", "not a writable directory")):
        t0 = time.perf_counter()
        code, _, err = _bench(["--out", out, *FAST], capsys)
        assert time.perf_counter() - t0 < 1.0
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_a_ray_address_that_does_not_answer_fails_in_seconds(tmp_path, capsys):
    with socket.socket() as s:  # a free port on this machine: nobody listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    code, _, err = _bench(
        ["--backend", "ray", "--address", f"127.0.0.1:{port}", "--agents", "rule", "--out", tmp_path / "o"],
        capsys,
    )
    assert code == 2 and "does not answer" in err and len(err.strip().splitlines()) == 1, err
    assert time.perf_counter() - t0 < 5.0
    assert not (tmp_path / "o" / "run.json").exists(), "nothing started"


def test_errored_episodes_exit_1_and_are_counted_apart(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(agents.AGENTS, "crash_test", "experiments.benchmark.testing:CrashAgent")
    out = tmp_path / "out"
    argv = ["--agents", "crash_test,rule", "--families", "paper", "--episodes", "2", "--out", out, *FAST]
    code, stdout, err = _bench(argv, capsys)
    assert code == 1
    assert "error: 2 of 4 episodes errored (2 raised)" in err
    assert "| crash_test | 0 | 2 |" in stdout, "no trial, 2 episodes"
    assert "| rule | 1 | 2 |" in stdout, "paper is deterministic: rule's two episodes are one trial"
    summary = json.loads((out / "summary.json").read_text())["summaries"]
    crash = next(s for s in summary if s["agent"] == "crash_test")
    assert (crash["n"], crash["errors"], crash["success"]["n"]) == (0, 2, 0)


def _interrupt_after(monkeypatch, n):
    """Ctrl-C right after the ``n``-th record is written (in-process runs)."""
    original = RunStore.append
    count = {"n": 0}

    def append(self, record):
        original(self, record)
        count["n"] += 1
        if count["n"] == n:
            raise KeyboardInterrupt

    monkeypatch.setattr(RunStore, "append", append)
    return lambda: monkeypatch.setattr(RunStore, "append", original)


def test_interrupt_keeps_what_finished_and_resume_ends_like_an_uninterrupted_run(
    tmp_path, capsys, monkeypatch
):
    out, ref = tmp_path / "out", tmp_path / "ref"
    undo = _interrupt_after(monkeypatch, 3)
    code, _, err = _bench([*SMALL, "--out", out, *FAST], capsys)
    undo()
    assert code == 130
    assert len(_lines(out / "episodes.jsonl")) == 3, "every finished episode is on disk"
    assert f"resume with: gp-overtake bench --out {out} --resume" in err
    assert (
        "complete: `False`" in (out / "summary.md").read_text() and "3/8" in (out / "summary.md").read_text()
    )
    # The resumed run takes its parameters from run.json and runs only the 5 missing episodes.
    code, stdout, _ = _bench(["--out", out, "--resume", *FAST], capsys)
    assert code == 0 and "resuming: 3 of 8 episodes done, 5 to run" in stdout
    assert _bench([*SMALL, "--out", ref, *FAST])[0] == 0
    for name in ("episodes.jsonl", "episodes.csv"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), (
            f"{name}: same bytes as a run in one go"
        )
    code, stdout, _ = _bench(["--out", out, "--compare", ref], capsys)
    assert code == 0 and "the same results" in stdout and "byte-identical" in stdout
    history = json.loads((out / "run.json").read_text())["history"]
    assert len(history) == 2, "both starts are recorded"


def test_a_run_is_not_overwritten_resumed_with_other_parameters_or_compared_wrongly(tmp_path, capsys):
    out, other = tmp_path / "out", tmp_path / "other"
    assert _bench([*SMALL, "--out", out, *FAST])[0] == 0
    code, _, err = _bench([*SMALL, "--out", out, *FAST], capsys)
    assert code == 2 and "already holds a run" in err and "--resume" in err and "--overwrite" in err
    code, _, err = _bench(["--out", out, "--resume", "--episodes", "3", *FAST], capsys)
    assert code == 2 and "episodes: 2 in run.json, 3 now" in err
    code, _, err = _bench(
        ["--out", out, "--resume", "--agent-options", '{"rule": {"clearance": 1.2}}', *FAST], capsys
    )
    assert code == 2 and 'agents: rule, idle in run.json, rule{"clearance": 1.2}, idle now' in err
    # --overwrite: a new run, with no plot of the old one left behind.
    (out / "rates.png").write_bytes(b"stale")
    assert (
        _bench(
            [
                "--agents",
                "rule",
                "--families",
                "passive",
                "--episodes",
                "1",
                "--out",
                out,
                "--overwrite",
                *FAST,
            ]
        )[0]
        == 0
    )
    assert not (out / "rates.png").exists()
    assert [json.loads(line)["family"] for line in _lines(out / "episodes.jsonl")] == ["passive"]
    # --compare: another run differs.
    assert _bench([*SMALL, "--out", other, *FAST])[0] == 0
    code, stdout, _ = _bench(["--out", out, "--compare", other], capsys)
    assert code == 1 and "DIFFER" in stdout


def test_retry_errors_reruns_only_the_error_episodes(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(agents.AGENTS, "crash_test", "experiments.benchmark.testing:CrashAgent")
    once = tmp_path / "once"
    options = json.dumps({"crash_test": {"crash_step": 2, "once_file": str(once)}})
    out = tmp_path / "out"
    argv = ["--agents", "crash_test", "--families", "paper", "--episodes", "2", "--agent-options", options]
    assert _bench([*argv, "--out", out, *FAST])[0] == 1, "the first episode raised"
    code, stdout, _ = _bench(["--out", out, "--resume", *FAST], capsys)
    assert code == 1 and "2 of 2 episodes done" in stdout, "plain --resume keeps the error"
    code, stdout, _ = _bench(["--out", out, "--resume", "--retry-errors", *FAST], capsys)
    assert code == 0 and "1 of 2 episodes done, 1 to run" in stdout
    assert [json.loads(line)["outcome"] for line in _lines(out / "episodes.jsonl")].count("error") == 0


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _sigint_run(tmp_path, backend):
    """Start a 2-worker sweep in a subprocess, Ctrl-C it (its process group) after 3 episodes."""
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "out"
    cmd = [
        sys.executable, str(SCRIPT), "--agents", "mpc", "--families", "blocking", "--episodes", "16",
        "--workers", "2", "--backend", backend, "--out", str(out), "--no-progress", "--no-plots",
    ]  # fmt: skip
    env = {**os.environ, "SDL_VIDEODRIVER": "offscreen", "MPLBACKEND": "Agg"}
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # As in a terminal: Ctrl-C's SIGINT at its default. A test run started in the background of
        # a non-interactive shell (`make test &`) has SIGINT ignored, and a child inherits that.
        preexec_fn=_default_sigint,
    )
    journal = out / "episodes.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (journal.exists() and len(_lines(journal)) >= 3):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    children = psutil.Process(proc.pid).children(recursive=True)
    t0 = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
    _, err = proc.communicate(timeout=60)
    stop_s = time.perf_counter() - t0
    print(f"{backend}: Ctrl-C to exit in {stop_s:.2f} s")
    time.sleep(0.5)
    alive = [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    return out, proc.returncode, err, stop_s, alive


@pytest.mark.slow  # a subprocess with a spawn pool
def test_ctrl_c_stops_a_pool_run_within_seconds_and_it_resumes(tmp_path, capsys):
    out, code, err, stop_s, alive = _sigint_run(tmp_path, "pool")
    assert code == 130 and "resume with:" in err and "--resume" in err, err
    assert stop_s < 10 and not alive, (stop_s, alive)
    done = len(_lines(out / "episodes.jsonl"))
    assert 3 <= done < 16
    assert (out / "summary.md").exists()
    code, stdout, _ = _bench(
        ["--out", out, "--resume", "--workers", "2", "--no-progress", "--no-plots"], capsys
    )
    assert code == 0 and f"resuming: {done} of 16 episodes done" in stdout
    ref = tmp_path / "ref"
    argv = ["--agents", "mpc", "--families", "blocking", "--episodes", "16", "--out", ref, *FAST]
    assert _bench(argv)[0] == 0
    assert (out / "episodes.jsonl").read_bytes() == (ref / "episodes.jsonl").read_bytes()


@pytest.mark.slow  # a subprocess with a local Ray
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray not installed")
def test_ctrl_c_stops_a_ray_run_within_seconds(tmp_path):
    out, code, err, stop_s, alive = _sigint_run(tmp_path, "ray")
    assert code == 130 and "resume with:" in err, err
    assert stop_s < 15 and not alive, (stop_s, alive)
    assert len(_lines(out / "episodes.jsonl")) >= 3
