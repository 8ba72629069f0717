"""The ``gp-overtake`` dispatcher, the thin scripts, and no process state changed at import."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import cli

ROOT = Path(__file__).resolve().parents[2]
WRAPPERS = {
    "benchmark.py": "experiments.benchmark.cli",
    "reproduce_paper.py": "experiments.paper",
    "train_rl.py": "experiments.train_cli",
    "render_frame.py": "experiments.render",
    "calibration_study.py": "experiments.calibration",
    "difficulty_sweep.py": "experiments.difficulty",
}


@pytest.mark.parametrize("command", list(cli.COMMANDS))
def test_every_command_has_its_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([command, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: gp-overtake {command}"), out[:80]
    assert "--out" in out


def test_bench_help_lists_the_benchmark_flags(capsys):
    with pytest.raises(SystemExit):
        cli.main(["bench", "--help"])
    out = capsys.readouterr().out
    for flag in ("--agents", "--families", "--episodes", "--backend", "--address", "--agent-options"):
        assert flag in out


@pytest.mark.parametrize("argv", [["nope"], [], ["--frobnicate"]])
def test_unknown_or_missing_command_exits_non_zero(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code not in (0, None)
    assert "usage: gp-overtake" in capsys.readouterr().err


def test_top_level_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in cli.COMMANDS)


def test_dispatcher_forwards_the_arguments(monkeypatch):
    import experiments.render

    seen = {}
    monkeypatch.setattr(experiments.render, "main", lambda argv, prog: seen.update(argv=argv, prog=prog) or 7)
    assert cli.main(["render", "--steps", "3"]) == 7
    assert seen == {"argv": ["--steps", "3"], "prog": "gp-overtake render"}


def test_render_command_writes_a_png(tmp_path, capsys):
    out = tmp_path / "frame.png"
    assert cli.main(["render", "--out", str(out), "--steps", "3"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "at step 3" in capsys.readouterr().out


@pytest.mark.parametrize("script", list(WRAPPERS))
def test_scripts_are_thin_wrappers(script):
    text = (ROOT / "scripts" / script).read_text()
    assert f"from {WRAPPERS[script]} import main" in text
    assert len(text.splitlines()) <= 12


@pytest.mark.slow
def test_python_dash_m_experiments_runs_the_dispatcher():
    env = {**os.environ, "SDL_VIDEODRIVER": "offscreen"}
    proc = subprocess.run(
        [sys.executable, "-m", "experiments", "paper", "--help"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "usage: gp-overtake paper" in proc.stdout


@pytest.mark.slow
def test_importing_experiments_changes_no_process_state():
    code = (
        "import os, sys\n"
        "import agents, agents.episode, gp_overtake_env  # the layers below: not tested here\n"
        "before = dict(os.environ)\n"
        "import experiments.cli, experiments.paper, experiments.figures, experiments.render\n"
        "import experiments.benchmark.cli, experiments.train_cli, experiments.rl_training\n"
        "assert dict(os.environ) == before, set(os.environ.items()) ^ set(before.items())\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER", "MPLBACKEND")}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["paper", "--options", '{"nonsense": 1}'], "nonsense"),
        (["paper", "--options", '{"beta": 2}'], "beta"),
        (["paper", "--shots", "1,abc"], "comma-separated step numbers"),
        (["train", "--algo", "ppo", "--hyperparams", '{"ppo": {"nonsense": 1}}'], "unknown hyperparameter"),
        (["train", "--algo", "ppo", "--env-config", '{"foo": 1}'], "foo"),
    ],
)
def test_a_bad_value_is_a_usage_error_not_a_traceback(argv, message, tmp_path, capsys):
    # 0.12.6: each of these ended in a Python traceback (exit 1)
    argv = [*argv, "--out", str(tmp_path)]
    try:
        status = cli.main(argv)
    except SystemExit as exc:  # argparse's own type errors
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("where", "steps", "message"),
    [
        ("frame.png", "-1", "--steps must be >= 0"),
        ("", "1", "--out must be an image file"),
        ("frame.txt", "1", "--out must be an image file"),
        ("a_file/frame.png", "1", "is a file, not a directory"),
    ],
)
def test_render_refuses_a_bad_out_or_steps_with_a_usage_error(where, steps, message, tmp_path, capsys):
    # 0.12.6: PIL's "unknown file extension" or FileExistsError tracebacks, and -1 steps accepted
    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["render", "--out", str(tmp_path / where), "--steps", steps])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


BENCH_ONE_K = ["bench_opponents.py", "--agents", "mpc", "--opponents", "1", "--env-steps", "5"]
"""A quick ``bench_opponents.py`` run (one K, five env steps) that the option cases complete."""


@pytest.mark.slow
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bench_gp.py", "--quick", "--modes", "nope"], "choose from shared, per-output"),
        (["bench_env.py", "--steps", "-5"], "--steps: must be >= 1"),
        (
            ["bench_env.py", "--scenario", "nope", "--steps", "5", "--highway-steps", "5"],
            "unknown scenario 'nope'",
        ),
        (["bench_agent.py", "--episodes", "0"], "--episodes: must be >= 1"),
        (
            ["bench_opponents.py", "--agents", "nope", "--max-opponents", "1", "--env-steps", "5"],
            "unknown agent 'nope'",
        ),
        (["bench_opponents.py", "--max-opponents", "9"], "at most 4 opponents"),
        (["bench_opponents.py", "--prefill", "0"], "--prefill: must be >= 1"),
        (["bench_opponents.py", "--opponents", "2,5"], "--opponents: a race has at most 4 opponents"),
        ([*BENCH_ONE_K, "--agent-options", "[1]"], "--agent-options must be a JSON object"),
        ([*BENCH_ONE_K, "--agent-options", '{"nope": 1}'], "unknown option(s) ['nope']"),
        (["unseen_opponents.py", "--option", "horizon=abc"], "the value is not JSON"),
        (["unseen_opponents.py", "--agents", "rule", "--episodes", "-1"], "--episodes: must be >= 1"),
    ],
)
def test_the_benchmark_scripts_report_bad_arguments_as_usage_errors(argv, message):
    # 0.12.6: numpy IndexErrors, raw UnknownScenarioError / ConfigError tracebacks, a made-up
    # --modes benchmarked as another, -1 episodes run to an empty table
    env = {**os.environ, "SDL_VIDEODRIVER": "offscreen", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / argv[0]), *argv[1:]],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-500:]
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_the_study_modules_report_bad_arguments_as_usage_errors(tmp_path, capsys):
    # 0.12.6: `experiments.defender --timesteps -5` saved an untrained model before crashing,
    # `safety_table /nonexistent` printed an empty table with exit 0, unknown names were tracebacks
    from experiments import defender, gp_ablation, lap_time, safety_table
    from experiments.usage import as_usage_error

    for main, argv, message in (
        (defender.main, ["--timesteps", "-5", "--out", str(tmp_path)], "--timesteps: must be >= 1"),
        (safety_table.main, [str(tmp_path / "nowhere")], "is no benchmark run with episodes"),
        (
            gp_ablation.main,
            ["--corpus", str(tmp_path / "c.npz"), "--variants", "nosuch"],
            "--variants: unknown nosuch",
        ),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not list(tmp_path.iterdir()), "nothing written before the usage error"
    assert as_usage_error(lambda: lap_time.main(["--tracks", "nosuch"]), "lap_time") == 2
    assert "lap_time: error: unknown track 'nosuch'" in capsys.readouterr().err
