"""``python -m experiments.track_check``: the table, the figure, and the data README's copy."""

from __future__ import annotations

import pytest

from experiments import track_check
from gp_overtake_env import tracks


def test_table_rows_and_figure(tmp_path):
    rows = track_check.table_rows(["Norisring", "Suzuka"])
    table = track_check.markdown_table(rows)
    lines = table.splitlines()
    assert len(lines) == 4
    assert all(line.count(" | ") == len(track_check.COLUMNS) - 1 for line in lines if "---" not in line)
    assert lines[2].startswith("| Norisring | 460 | 2296 |")
    assert "figure eight" in lines[3]
    track_check.overview_figure(["Norisring"], tmp_path / "t.png")
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_main_writes_only_into_out_and_matches_the_data_readme(tmp_path, capsys):
    out = tmp_path / "out"
    assert track_check.main(["--out", str(out), "--no-plot"]) == 0
    table = capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["out", "tracks.md"]
    assert (out / "tracks.md").read_text(encoding="utf-8") == table
    assert table.count("\n") == 2 + len(tracks.available()) - 1
    readme = (tracks.data_dir() / "README.md").read_text(encoding="utf-8")
    assert table in readme, (
        "regenerate the table in tracks/data/README.md (python -m experiments.track_check)"
    )
