"""User CSVs: the format (right width first), the checks and their messages, the straight road."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gp_overtake_env import tracks
from gp_overtake_env.errors import ConfigError

HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def _circle_csv(path: Path, radius: float = 100.0, clockwise: bool = False, n: int = 126) -> Path:
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    if clockwise:
        t = -t
    rows = [f"{radius * math.cos(a):.6f},{radius * math.sin(a):.6f},5.0,4.0" for a in t]
    path.write_text(HEADER + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_csv_gives_constant_curvature_and_right_width_first(tmp_path, clockwise):
    track = tracks.load(_circle_csv(tmp_path / "ring.csv", clockwise=clockwise))
    assert track.name == "ring" and track.closed
    assert track.length == pytest.approx(2 * math.pi * 100.0, rel=1e-3)
    k = track.curvature(track.s_grid)
    assert k == pytest.approx(np.full_like(k, -0.01 if clockwise else 0.01), abs=2e-4)
    wl, wr = track.width_left(track.s_grid), track.width_right(track.s_grid)
    assert wr == pytest.approx(5.0, abs=0.1)
    assert wl == pytest.approx(4.0, abs=0.1)
    assert wl + wr == pytest.approx(9.0, abs=1e-3)  # the edges stay where the data put them
    # the left edge is inside the anticlockwise ring
    x, y, _ = track.to_world(10.0, track.width_left(10.0))
    assert math.hypot(x, y) == pytest.approx(96.0 if not clockwise else 104.0, abs=0.01)


def test_user_csv_accepts_a_closing_repeat_and_str_paths(tmp_path):
    path = _circle_csv(tmp_path / "ring.csv")
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines, lines[1]]) + "\n")
    track = tracks.load(str(path))
    assert track.length == pytest.approx(2 * math.pi * 100.0, rel=1e-3)
    assert tracks.load(str(path)) is not track  # user files are not cached


def test_options_change_the_grid(tmp_path):
    path = _circle_csv(tmp_path / "ring.csv")
    fine = tracks.load(path, ds=0.25)
    assert fine.ds == pytest.approx(0.25, rel=0.01)
    assert tracks.load("Norisring", ds=1.0).ds == pytest.approx(1.0, rel=0.01)
    with pytest.raises(ConfigError, match="ds"):
        tracks.load(path, ds=-1.0)
    with pytest.raises(ConfigError, match="smoothing"):
        tracks.load(path, smoothing=float("nan"))


def _edit(path: Path, line: int, text: str | None) -> Path:
    lines = path.read_text().splitlines()
    if text is None:
        del lines[line]
    else:
        lines[line] = text
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        ((5, "1.0,nan,5.0,4.0"), r"line 6: non-finite"),
        ((5, "1.0,2.0,-5.0,4.0"), r"line 6: widths must be > 0"),
        ((5, "1.0,2.0,5.0,0.0"), r"line 6: widths must be > 0"),
        ((5, "1.0,2.0,5.0"), r"line 6: expected 4 columns .*got 3"),
        ((5, "1.0,2.0,5.0,4.0,3.0"), r"line 6: expected 4 columns .*got 5"),
        ((5, "1.0,abc,5.0,4.0"), r"line 6: not a number"),
        ((5, "105.9,21.4,5.0,4.0"), r"implausible curvature"),
    ],
)
def test_bad_csv_raises_config_error_naming_file_and_reason(tmp_path, edit, reason):
    path = _edit(_circle_csv(tmp_path / "bad.csv"), *edit)
    with pytest.raises(ConfigError, match=reason) as info:
        tracks.load(path)
    assert "bad" in str(info.value)


def test_too_few_points_and_duplicates(tmp_path):
    with pytest.raises(ConfigError, match=r"too few points \(10 < 20\)"):
        tracks.load(_circle_csv(tmp_path / "few.csv", n=10))
    path = _circle_csv(tmp_path / "dup.csv")
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines[:4], lines[3], *lines[4:]]) + "\n")
    with pytest.raises(ConfigError, match="coincide"):
        tracks.load(path)
    (tmp_path / "empty.csv").write_text(HEADER)
    with pytest.raises(ConfigError, match="too few points"):
        tracks.load(tmp_path / "empty.csv")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        tracks.load(tmp_path / "nope.csv")
    with pytest.raises(ConfigError, match="does not exist"):
        tracks.load("nope.csv")


def test_straight_track_is_exact():
    road = tracks.straight()
    assert tracks.load("straight").length == road.length == 1e4
    assert tracks.load("Straight").closed is False
    assert road.ds == 0.5 and road.max_curvature == 0.0 and road.min_width == 12.0
    rng = np.random.default_rng(0)
    s, d, phi = rng.uniform(-50, 2e4, 100), rng.uniform(-6, 6, 100), rng.uniform(-1, 1, 100)
    X, Y, psi = road.to_world(s, d, phi)
    assert np.array_equal(X, s) and np.array_equal(Y, d) and np.array_equal(psi, phi)
    assert road.to_world(12.345, -1.5, 0.25) == (12.345, -1.5, 0.25)
    assert road.to_frenet(12.345, -1.5) == (12.345, -1.5)
    s2, d2 = road.to_frenet(X, Y)
    assert np.array_equal(s2, s) and np.array_equal(d2, d)
    assert np.array_equal(road.position(s), np.column_stack([s, np.zeros_like(s)]))
    assert road.wrap(2.5e4) == 2.5e4
    assert road.kappa_at(7.0) == 0.0 and road.widths_at(7.0) == (6.0, 6.0)
    assert np.all(road.curvature(s) == 0.0) and road.heading(3.0) == 0.0
    assert np.all(road.width_left(s) == 6.0) and np.all(road.width_right(s) == 6.0)
    assert np.array_equal(road.curvature_preview(0.0, 5, 1.0), np.zeros(5))
    v = road.grip_speed_limit(5.0, 30.0)
    assert v.shape == road.s_grid.shape and np.all(v == 30.0)
    narrow = tracks.straight(width_left=3.0, width_right=4.0)
    assert narrow.widths_at(0.0) == (3.0, 4.0) and narrow.min_width == 7.0
    with pytest.raises(ConfigError):
        tracks.straight(width_left=0.0)


def test_straight_matches_the_env_road():
    from gp_overtake_env.config import OvertakeConfig

    cfg = OvertakeConfig()
    assert tracks.straight().min_width == cfg.road_width
    assert tracks.straight().widths_at(0.0) == (cfg.road_width / 2, cfg.road_width / 2)


def test_an_open_line_a_directory_and_a_non_path_are_refused_clearly(tmp_path):
    # 0.12.6: a half circle loaded as a lap with a 200 m chord added silently; a directory "did not
    # exist"; a number raised Python's own TypeError
    t = np.linspace(0.0, math.pi, 100)
    rows = [f"{100 * math.cos(a):.6f},{100 * math.sin(a):.6f},5.0,4.0" for a in t]
    (tmp_path / "half.csv").write_text(HEADER + "\n".join(rows) + "\n")
    with pytest.raises(
        ConfigError, match="'half': not a closed lap — its last point is 200 m from its first"
    ):
        tracks.load(tmp_path / "half.csv")
    with pytest.raises(ConfigError, match="is not a file"):
        tracks.load(tmp_path)
    for bad in (5, None):
        with pytest.raises(ConfigError, match="a track is a name or a CSV path"):
            tracks.load(bad)  # type: ignore[arg-type]
    assert tracks.load("Suzuka").total_turn == pytest.approx(0.0, abs=0.1)  # a figure-eight is a lap
