"""The calibration study: held-out seed, the benchmark's records, its table, verdicts and README region."""

from __future__ import annotations

import json

from experiments import calibration
from experiments.benchmark.families import episode_seeds


def test_a_tiny_study_runs_end_to_end_on_the_held_out_seed(tmp_path, capsys):
    out, readme = tmp_path / "calib", tmp_path / "README.md"
    readme.write_text("a\n<!-- BEGIN generated:calibration -->\n<!-- END generated:calibration -->\nb\n")
    argv = ["--families", "passive", "--agents", "smpc_fixed", "--episodes", "1", "--workers", "0", "--out", str(out),
            "--no-progress", "--no-plots", "--readme", str(readme)]  # fmt: skip
    assert calibration.main(argv) == 0
    stdout = capsys.readouterr().out
    assert "passive / smpc_fixed: β = 0.9:" in stdout
    run = json.loads((out / "run.json").read_text())
    assert run["seed"] == calibration.HELD_OUT_SEED == 2026
    (record,) = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert record["seed"] == episode_seeds(2026, "passive", 1)[0] not in episode_seeds(0, "passive", 100)
    assert len(record["calibration"]) == 10
    text = (out / "calibration.md").read_text()
    assert "| passive | smpc_fixed |" in text and "### passive" in text and "| smpc_fixed | 10 |" in text
    region = readme.read_text()
    assert "held-out seed 2026" in region and "| passive | smpc_fixed |" in region and region.endswith("b\n")
    assert (out / "calibration.csv").is_file() and not (out / "calibration.png").exists()


def test_defaults_and_bad_flags(capsys):
    args = calibration.parse_args([])
    assert args.agents == ["gp_smpc", "smpc_fixed"] and args.seed == 2026
    assert args.families == [
        "blocking",
        "multi_blocker",
        "late_blocker",
        "weaver",
        "noisy",
        "passive",
        "paper",
    ]
    for argv in (["--families", "nope"], ["--episodes", "0"], ["--readme", "/no/such/file"]):
        try:
            calibration.parse_args(argv)
        except SystemExit as exc:
            assert exc.code == 2
        else:
            raise AssertionError(argv)
    assert "unknown family nope" in capsys.readouterr().err
    assert calibration.main(["--agents", "gp_smpc:firm", "--episodes", "1", "--workers", "0"]) == 2
    assert "unknown variant 'firm'" in capsys.readouterr().err
