"""``--readme``: a file that cannot take the study's region is a usage error before anything runs
(exit 2 naming the missing markers), not a traceback after minutes of episodes."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments import calibration, difficulty, gp_ablation, lap_time, safety_table
from experiments.readme import region_problem

STUDIES = {  # region: (the study's module, its main's other arguments, what would do its work)
    "calibration": (calibration, [], "run_study"),
    "difficulty": (difficulty, [], "run_study"),
    "lap-times": (lap_time, ["--agents", "rule", "--tracks", "Monza"], "lap_table"),
    "gp-ablation": (gp_ablation, ["--corpus", "{tmp}/never_recorded.npz"], "record_corpus"),
    "safety-rows": (safety_table, ["{tmp}/no_run"], "read_records"),
}


@pytest.mark.parametrize("region", list(STUDIES))
def test_a_readme_without_the_region_is_refused_before_the_study_runs(region, tmp_path, capsys, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text("# A README without generated regions\n", encoding="utf-8")
    module, extra, work = STUDIES[region]

    def ran(*args, **kwargs):
        raise AssertionError(f"{module.__name__}.{work} ran before --readme was checked")

    monkeypatch.setattr(module, work, ran)
    argv = [a.format(tmp=tmp_path) for a in extra] + ["--readme", str(readme)]
    with pytest.raises(SystemExit) as exit_info:
        module.main(argv)
    assert exit_info.value.code == 2
    assert f"<!-- BEGIN generated:{region} -->" in capsys.readouterr().err
    assert readme.read_text(encoding="utf-8") == "# A README without generated regions\n"


def test_region_problem_names_what_is_wrong(tmp_path):
    marked = tmp_path / "marked.md"
    marked.write_text("<!-- BEGIN generated:calibration -->\nold\n<!-- END generated:calibration -->\n")
    assert region_problem(marked, "calibration") is None
    assert "no marked region" in str(region_problem(marked, "difficulty"))
    assert "cannot be read" in str(region_problem(tmp_path / "missing.md", "calibration"))
    assert "cannot be read" in str(region_problem(tmp_path, "calibration"))  # a directory


def test_the_shipped_readme_has_every_result_region():
    from experiments.readme import RESULT_REGIONS

    readme = Path(__file__).resolve().parents[2] / "README.md"
    assert {name: region_problem(readme, name) for name in RESULT_REGIONS} == dict.fromkeys(RESULT_REGIONS)
