"""Rendering several opponents (1 to 4 TVs): colours, positions, traces, markers, HUD, bad arguments.

Straight road and circuits (a small stand-in circle, fast, and Monza once). Frames come from
:class:`Renderer` directly, as ``env.render()`` makes them with ``tv_states=[...]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

from collections.abc import Iterator, Sequence  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pygame", reason="the render extra is not installed")
pytest.importorskip("highway_env", reason="the render extra is not installed")

from gp_overtake_env.config import OvertakeConfig  # noqa: E402
from gp_overtake_env.rendering import (  # noqa: E402
    EV_COLOR,
    MAX_OPPONENTS,
    OPPONENT_COLORS,
    ROAD_COLOR,
    TV_COLOR,
    Renderer,
)
from gp_overtake_env.rendering.states import hud_text  # noqa: E402
from gp_overtake_env.rendering.style import GRASS_COLOR  # noqa: E402

RADIUS = 120.0
EV = (10.0, 0.0, 0.0, 60.0)
# Three opponents on the straight road, each in a lane centre (lanes are 4 m, centres at d = 4, 0, -4).
TVS = [(40.0, 50.0, -4.0, 0.0), (65.0, 50.0, 4.0, 0.0), (90.0, 50.0, 0.0, 0.0)]

State = Sequence[float]


@pytest.fixture(scope="module")
def circle_csv(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A counter-clockwise circle of radius 120 m, 6 m each side (as in test_circuit_rendering)."""
    path = tmp_path_factory.mktemp("tracks") / "circle.csv"
    phi = np.linspace(0.0, 2.0 * np.pi, 190, endpoint=False)
    rows = [f"{RADIUS * np.cos(p):.4f},{RADIUS * np.sin(p):.4f},6.0,6.0" for p in phi]
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    return str(path)


@pytest.fixture
def renderer() -> Iterator[Renderer]:
    r = Renderer("rgb_array", show_hud=False)
    yield r
    r.close()


def _near(frame: np.ndarray, color: Sequence[int], tol: int = 12) -> np.ndarray:
    return np.all(np.abs(frame.astype(int) - np.array(color[:3])) <= tol, axis=-1)


def _share_at(frame: np.ndarray, col: float, row: float, color: Sequence[int], half: int = 3) -> float:
    """Share of the ``(2 half + 1)²`` pixels around ``(col, row)`` that have ``color``.

    A car's body is about 10 px wide on a circuit (4.8 px/m) and highway-env's sprite sits up to
    3 px off its pose's pixel, so a car "is there" when well over a third of the 7x7 box is its colour.
    """
    c, r = round(float(col)), round(float(row))
    patch = frame[max(r - half, 0) : r + half + 1, max(c - half, 0) : c + half + 1]
    return float(_near(patch, color).mean()) if patch.size else 0.0


def _tint(frame: np.ndarray, col: float, row: float, color: Sequence[int]) -> tuple[float, float]:
    """How far the pixel at ``(col, row)`` is from the road grey towards ``color`` (0: road, 1: the colour),
    and how far it is off that line (a residual in RGB units)."""
    px = frame[round(float(row)), round(float(col))].astype(float)
    road = np.array(ROAD_COLOR[:3], dtype=float)
    tint = np.array(color[:3], dtype=float) - road
    share = float(np.dot(px - road, tint) / np.dot(tint, tint))
    return share, float(np.linalg.norm(px - road - share * tint))


def _history(ev: State, tvs: Sequence[State], steps: int = 4) -> list:
    """``steps`` past entries and the current one: the EV 12 m per step behind, each TV 10 m."""
    return [
        ((ev[0] - 12.0 * k, ev[1], ev[2], ev[3]), tuple((t[0] - 10.0 * k, t[1], t[2], t[3]) for t in tvs))
        for k in range(steps, -1, -1)
    ]


def _assert_each_opponent_at_its_pixels(r: Renderer, frame: np.ndarray, tvs: Sequence[State]) -> None:
    h, w, _ = frame.shape
    for k, tv in enumerate(tvs):
        col, row = r.world_to_pixel(tv[0], tv[2])
        assert 0 <= col < w and 0 <= row < h, f"opponent {k} should be in view"
        assert _share_at(frame, col, row, OPPONENT_COLORS[k]) > 0.4, (
            f"opponent {k}'s colour missing at its car"
        )
        for j, other in enumerate(OPPONENT_COLORS):
            if j != k:
                assert _share_at(frame, col, row, other) == 0.0, (
                    f"opponent {j}'s colour at opponent {k}'s car"
                )


# --- the palette ----------------------------------------------------------------------
def test_palette_keeps_the_tv_colour_and_is_distinct():
    assert OPPONENT_COLORS[0] == TV_COLOR
    assert len(OPPONENT_COLORS) == MAX_OPPONENTS == 4
    palette = [np.array(c[:3], dtype=float) for c in OPPONENT_COLORS]
    for k, color in enumerate(palette):
        for name, other in (("EV", EV_COLOR), ("road", ROAD_COLOR), ("grass", GRASS_COLOR)):
            assert np.linalg.norm(color - np.array(other[:3])) > 100, f"opponent {k} too close to the {name}"
        for j in range(k):
            assert np.linalg.norm(color - palette[j]) > 100, f"opponents {j} and {k} look alike"


# --- straight road ---------------------------------------------------------------------
def test_straight_each_opponent_in_its_colour_at_its_position(renderer):
    frame = renderer.render(config=OvertakeConfig(), ev_state=EV, tv_states=TVS)
    _assert_each_opponent_at_its_pixels(renderer, frame, TVS)
    col, row = renderer.world_to_pixel(EV[0], EV[1])
    assert _share_at(frame, col, row, EV_COLOR) > 0.4
    # Four opponents: the fourth in its own colour too.
    four = [*TVS, (115.0, 50.0, 4.0, 0.0)]
    frame = renderer.render(config=OvertakeConfig(), ev_state=EV, tv_states=four)
    _assert_each_opponent_at_its_pixels(renderer, frame, four)


def test_straight_a_moved_opponent_moves_its_pixels(renderer):
    cfg = OvertakeConfig()
    before = renderer.render(config=cfg, ev_state=EV, tv_states=TVS)
    moved = [TVS[0], (TVS[1][0] + 25.0, *TVS[1][1:]), TVS[2]]
    after = renderer.render(config=cfg, ev_state=EV, tv_states=moved)
    old = renderer.world_to_pixel(TVS[1][0], TVS[1][2])
    new = renderer.world_to_pixel(moved[1][0], moved[1][2])
    assert _share_at(before, *old, OPPONENT_COLORS[1]) > 0.4
    assert _share_at(after, *old, OPPONENT_COLORS[1]) == 0.0
    assert _share_at(after, *new, OPPONENT_COLORS[1]) > 0.4
    for k in (0, 2):  # the others did not move
        np.testing.assert_array_equal(_near(before, OPPONENT_COLORS[k]), _near(after, OPPONENT_COLORS[k]))


def test_straight_each_opponent_leaves_its_own_trace(renderer):
    frame = renderer.render(config=OvertakeConfig(), ev_state=EV, tv_states=TVS, history=_history(EV, TVS))
    alpha = int(25 + 75 * 3 / 4) / 255  # the box two steps back, of four past entries
    for k, tv in enumerate(TVS):
        share, residual = _tint(frame, *renderer.world_to_pixel(tv[0] - 20.0, tv[2]), OPPONENT_COLORS[k])
        assert share == pytest.approx(alpha, abs=0.08), f"opponent {k}'s past box is missing"
        assert residual < 12.0, f"opponent {k}'s past box is not in its colour"


def test_straight_offscreen_markers_in_each_colour(renderer):
    tvs = [TVS[0], (EV[0] + 500.0, 50.0, 4.0, 0.0), (EV[0] - 300.0, 50.0, -4.0, 0.0)]
    frame = renderer.render(config=OvertakeConfig(), ev_state=EV, tv_states=tvs)
    _, w, _ = frame.shape
    row_ahead = int(renderer.world_to_pixel(tvs[1][0], tvs[1][2])[1])
    row_behind = int(renderer.world_to_pixel(tvs[2][0], tvs[2][2])[1])
    assert _near(frame[row_ahead - 2 : row_ahead + 3, w - 12 : w], OPPONENT_COLORS[1]).sum() >= 5
    assert _near(frame[row_behind - 2 : row_behind + 3, 0:12], OPPONENT_COLORS[2]).sum() >= 5
    assert not _near(frame[:, w - 12 :], OPPONENT_COLORS[2]).any()
    assert not _near(frame[:, :12], OPPONENT_COLORS[1]).any()


def test_one_opponent_either_way_gives_the_same_frame():
    """``tv_states=[tv]`` with ``(ev, (tv,))`` history entries draws exactly the ``tv_state`` frame."""
    cfg, tv = OvertakeConfig(), TVS[0]
    r = Renderer("rgb_array")  # with the HUD: its one-opponent text is unchanged too
    single = r.render(config=cfg, ev_state=EV, tv_state=tv, history=_history(EV, [tv]), step=4)
    old_history = [(ev, tvs[0]) for ev, tvs in _history(EV, [tv])]
    legacy = r.render(config=cfg, ev_state=EV, tv_state=tv, history=old_history, step=4)
    listed = r.render(config=cfg, ev_state=EV, tv_states=[tv], history=_history(EV, [tv]), step=4)
    as_array = r.render(config=cfg, ev_state=EV, tv_states=np.array([tv]), history=old_history, step=4)
    r.close()
    for frame in (legacy, listed, as_array):
        np.testing.assert_array_equal(frame, single)


# --- circuits ---------------------------------------------------------------------------
def _circle_opponents(s: float) -> list[tuple[float, float, float, float]]:
    return [(s + 20.0, 50.0, -2.5, 0.0), (s + 45.0, 50.0, 2.5, 0.0), (s + 70.0, 50.0, 0.0, 0.0)]


def test_circuit_each_opponent_in_its_colour_at_its_position(circle_csv, renderer):
    cfg = OvertakeConfig(track=circle_csv)
    ev = (100.0, 0.0, 0.0, 60.0)
    tvs = _circle_opponents(ev[0])
    frame = renderer.render(config=cfg, ev_state=ev, tv_states=tvs, history=_history(ev, tvs))
    _assert_each_opponent_at_its_pixels(renderer, frame, tvs)
    # A moved opponent moves its pixels; the others stay.
    moved = [tvs[0], tvs[1], (tvs[2][0] - 15.0, *tvs[2][1:])]
    after = renderer.render(config=cfg, ev_state=ev, tv_states=moved, history=_history(ev, moved))
    old = renderer.world_to_pixel(tvs[2][0], tvs[2][2])
    new = renderer.world_to_pixel(moved[2][0], moved[2][2])
    assert _share_at(after, *old, OPPONENT_COLORS[2]) == 0.0
    assert _share_at(after, *new, OPPONENT_COLORS[2]) > 0.4
    _assert_each_opponent_at_its_pixels(renderer, after, moved)


def test_circuit_traces_and_offscreen_markers(circle_csv, renderer):
    cfg = OvertakeConfig(track=circle_csv)
    ev = (100.0, 0.0, 0.0, 60.0)
    tvs = _circle_opponents(ev[0])
    frame = renderer.render(config=cfg, ev_state=ev, tv_states=tvs, history=_history(ev, tvs))
    for k, tv in enumerate(tvs):  # the box two steps back is tinted with the opponent's colour
        share, residual = _tint(frame, *renderer.world_to_pixel(tv[0] - 20.0, tv[2]), OPPONENT_COLORS[k])
        assert share > 0.2 and residual < 12.0, f"opponent {k}'s past box is missing or not in its colour"
    # Opponent 1 across the circle (out of view): its marker at the frame's edge, in its colour.
    far = [tvs[0], (ev[0] + np.pi * RADIUS, 50.0, 0.0, 0.0), tvs[2]]
    frame = renderer.render(config=cfg, ev_state=ev, tv_states=far)
    h, w, _ = frame.shape
    border = np.ones((h, w), dtype=bool)
    border[20:-20, 20:-20] = False
    assert (_near(frame, OPPONENT_COLORS[1]) & border).sum() >= 10
    assert not (_near(frame, OPPONENT_COLORS[1]) & ~border).any()


def test_monza_three_opponents_and_one_opponent_unchanged():
    cfg = OvertakeConfig(track="Monza", ev_a_lat_max=15)
    ev = (300.0, 0.5, 0.0, 60.0)
    tvs = [(330.0, 50.0, -2.5, 0.0), (355.0, 50.0, 2.5, 0.0), (380.0, 50.0, 0.0, 0.0)]
    r = Renderer("rgb_array", show_hud=False)
    frame = r.render(config=cfg, ev_state=ev, tv_states=tvs, history=_history(ev, tvs))
    _assert_each_opponent_at_its_pixels(r, frame, tvs)
    single = r.render(config=cfg, ev_state=ev, tv_state=tvs[0], history=_history(ev, tvs[:1]))
    legacy = r.render(
        config=cfg, ev_state=ev, tv_state=tvs[0], history=[(e, t[0]) for e, t in _history(ev, tvs[:1])]
    )
    np.testing.assert_array_equal(single, legacy)
    assert _share_at(single, *r.world_to_pixel(tvs[1][0], tvs[1][2]), OPPONENT_COLORS[1]) == 0.0
    r.close()


# --- HUD ----------------------------------------------------------------------------------
def test_hud_text_one_opponent_is_todays_line():
    text = hud_text(7, 61.23, 100.0, [(145.5, 49.87, -2.0, 0.0)], "C")
    assert text == "step 7   EV  61.2 m/s   TV  49.9 m/s   gap x-s   45.5 m   C"
    assert hud_text(0, 60.0, 10.0, [(90.0, 50.0, 0.0, 0.0)], None).endswith("gap x-s   80.0 m")


def test_hud_text_several_opponents_names_the_nearest_ahead():
    tvs = [(150.0, 50.0, 0.0, 0.0), (90.0, 55.0, 0.0, 0.0), (120.0, 45.0, 0.0, 0.0)]
    text = hud_text(3, 60.0, 100.0, tvs, "B")
    assert "3 TVs" in text and "nearest ahead TV 2  45.0 m/s" in text and "gap x-s   20.0 m" in text
    assert text.endswith("   B")
    assert hud_text(3, 60.0, 200.0, tvs, None).endswith("3 TVs   all passed")


def test_hud_is_drawn_with_several_opponents():
    r = Renderer("rgb_array")
    frame = r.render(config=OvertakeConfig(), ev_state=EV, tv_states=TVS, step=2)
    r.close()
    assert np.any(np.all(frame[2:20, 2:300] > 240, axis=-1)), "white HUD text expected"


# --- bad arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize("circuit", [False, True])
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"tv_state": TVS[0], "tv_states": TVS}, "not both"),
        ({}, "needs tv_state .* or tv_states"),
        ({"tv_states": [*TVS, *TVS[:2]]}, "5 opponents"),
        ({"tv_states": []}, "0 opponents"),
        ({"tv_states": TVS[0]}, "tv_states must be a sequence of TV states"),
        ({"tv_states": [TVS[0], (1.0, 2.0)]}, "tv_states"),
        ({"tv_states": [("a", "b", "c", "d")]}, "tv_states"),
        ({"tv_state": (1.0, 2.0, 3.0)}, "tv_state must be one TV state"),
        ({"tv_state": TVS}, "pass several opponents as tv_states"),
        ({"tv_states": TVS, "history": [(EV, TVS), (EV, [*TVS, *TVS])]}, r"history\[1\] .*6 opponents"),
        ({"tv_state": TVS[0], "history": [(EV, (1.0, 2.0))]}, r"history\[0\]"),
    ],
)
def test_bad_opponent_arguments_raise_naming_the_problem(renderer, circle_csv, circuit, kwargs, match):
    cfg = OvertakeConfig(track=circle_csv) if circuit else OvertakeConfig()
    with pytest.raises(ValueError, match=match):
        renderer.render(config=cfg, ev_state=EV, **kwargs)
