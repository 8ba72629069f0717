"""Rendering on circuits: the curved scene, its camera, overlays on a curve, video, the overview.

Most tests use a small stand-in circuit (a 120 m radius circle, counter-clockwise, written as a
track CSV) so they stay fast; the real-circuit ones are marked slow only where loading a real
circuit dominates.
"""

from __future__ import annotations

import hashlib
import math
import os

os.environ["SDL_VIDEODRIVER"] = "offscreen"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pygame", reason="the render extra is not installed")
pytest.importorskip("highway_env", reason="the render extra is not installed")

import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from gp_overtake_env import tracks  # noqa: E402
from gp_overtake_env.config import OvertakeConfig  # noqa: E402
from gp_overtake_env.rendering import EV_COLOR, ROAD_COLOR, TV_COLOR, Overlay, Renderer  # noqa: E402

W, H = 720, 360  # the renderer's default circuit frame
RADIUS = 120.0


@pytest.fixture(scope="module")
def circle_csv(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A counter-clockwise circle of radius 120 m (κ = +1/120, turning left), 6 m each side."""
    path = tmp_path_factory.mktemp("tracks") / "circle.csv"
    n = 190
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    rows = [f"{RADIUS * np.cos(p):.4f},{RADIUS * np.sin(p):.4f},6.0,6.0" for p in phi]
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    return str(path)


def _env(track: str, **config: object) -> gym.Env:
    env = gym.make(
        "Overtake-v0", config={"track": track, "track_start": 0.0, **config}, render_mode="rgb_array"
    )
    env.reset(seed=0)
    return env


def _near(frame: np.ndarray, color: tuple[int, ...], tol: int = 12) -> np.ndarray:
    return np.all(np.abs(frame.astype(int) - np.array(color[:3])) <= tol, axis=-1)


def _blueish(px: np.ndarray) -> bool:
    r, g, b = (int(c) for c in px)
    return b > 150 and b > r + 80 and b > g + 60


def _redish(px: np.ndarray) -> bool:
    r, g, b = (int(c) for c in px)
    return r > 150 and r > g + 80 and r > b + 80


def _overlay(ev: np.ndarray, tv: np.ndarray, k: int = 10) -> Overlay:
    """Every overlay field, spread over ~120 m ahead (a third of a turn on the circle)."""
    steps = np.arange(1, k + 1, dtype=float)
    plan = np.column_stack([ev[0] + 12.0 * steps, ev[1] - 0.3 * steps])
    mean = np.column_stack([tv[0] + 10.0 * steps, tv[2] + 0.2 * steps])
    sigma = np.column_stack([0.1 * steps, 0.15 * steps])
    samples = mean + np.random.default_rng(0).normal(0.0, 1.0, (20, k, 2)) * sigma
    cons = np.column_stack([np.ones(k), np.full(k, 0.05), -(tv[2] - 2.0 + 0.05 * mean[:, 0])])
    cons[0] = 0.0
    rects = np.column_stack([mean, np.full(k, 20.0), np.full(k, 3.0)])
    return Overlay(
        ev_plan=plan,
        tv_samples=samples,
        tv_mean=mean,
        tv_sigma=sigma,
        constraints=cons,
        safety_rectangles=rects,
        label="C",
    )


# --- frames ---------------------------------------------------------------------------
def test_circuit_frame_shows_the_curved_road_and_both_cars(circle_csv):
    env = _env(circle_csv)
    frame = env.render()
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0, "frame is blank"
    assert _near(frame, ROAD_COLOR, 3).mean() > 0.05, "road gray missing"
    assert _near(frame, EV_COLOR).sum() > 50, "no blue EV"
    assert _near(frame, TV_COLOR).sum() > 50, "no red TV"
    renderer = env.unwrapped._renderer
    s, d = env.unwrapped._ev[:2]
    col, row = renderer.world_to_pixel(s, d)
    # Heading-up camera: the EV sits at 25 % of the width, half way down.
    assert (col, row) == pytest.approx((0.25 * W, 0.5 * H), abs=1.0)
    assert _blueish(frame[int(row), int(col)])
    # The TV, 80 m ahead on a left-hand circle, is in view and above the EV's row (the road bends up).
    x, _, y, _ = env.unwrapped._tvs[0]
    col, row = renderer.world_to_pixel(x, y)
    assert 0 <= col < W and 0 <= row < H / 2
    assert _redish(frame[int(row), int(col)])
    env.close()


def test_the_road_curves_left_on_screen_and_left_is_up(circle_csv):
    env = _env(circle_csv)
    frame = env.render()
    renderer = env.unwrapped._renderer
    s = env.unwrapped._ev[0]
    # d > 0 (left) is up at the EV; 60 m ahead the centre line has turned ~15 m up the frame.
    (c0, r0), (c1, r1), (c2, r2) = renderer.world_to_pixel([s, s, s + 60.0], [0.0, 3.0, 0.0])
    assert c1 == pytest.approx(c0, abs=1.0) and r1 < r0 - 10
    assert r2 < r0 - 50, "a left-hand circle must bend up the frame"
    assert _near(frame[int(r2) - 2 : int(r2) + 3, int(c2) - 2 : int(c2) + 3], ROAD_COLOR, 3).any()
    # Grass outside the outer (right) edge.
    col, row = renderer.world_to_pixel(s + 30.0, -15.0)
    assert not _near(frame[int(row), int(col)][None, :], ROAD_COLOR, 3).any()
    env.close()


def test_frames_follow_the_ev_around_the_lap(circle_csv):
    env = _env(circle_csv)
    first = env.render()
    for _ in range(3):
        env.step(np.array([0.0, 0.02]))
    second = env.render()
    assert np.mean(np.any(first != second, axis=-1)) > 0.005
    # With its past boxes: bluer-than-road pixels behind the car.
    renderer = env.unwrapped._renderer
    s_old, d_old = env.unwrapped._history[-3][0][:2]
    col, row = renderer.world_to_pixel(s_old, d_old)
    ghost = second[int(row), int(col)].astype(int)
    assert ghost[2] > ROAD_COLOR[2] + 10 and ghost[2] < EV_COLOR[2] - 10
    env.close()


def test_north_up_camera_centres_the_ev(circle_csv):
    cfg = OvertakeConfig(track=circle_csv)
    r = Renderer("rgb_array", north_up=True, show_hud=False)
    ev, tv = (RADIUS * np.pi / 2, 0.0, 0.0, 60.0), (RADIUS * np.pi / 2 + 20.0, 50.0, -2.0, 0.0)
    frame = r.render(config=cfg, ev_state=ev, tv_state=tv)
    assert frame.shape == (H, W, 3)
    col, row = r.world_to_pixel(ev[0], 0.0)
    assert (col, row) == pytest.approx((W / 2, H / 2), abs=1.0)
    assert _blueish(frame[int(row), int(col)])
    # A quarter lap from the start (the top of the circle) the car drives west: the TV is to its left.
    col_tv, row_tv = r.world_to_pixel(tv[0], tv[2])
    assert col_tv < col - 50 and abs(row_tv - row) < 20
    r.close()


def test_track_geometry_matches_the_tracks_to_world(circle_csv):
    from gp_overtake_env.rendering.circuit_scene import FrenetMap

    track = tracks.load(circle_csv)
    fmap = FrenetMap(track)
    s = np.linspace(-50.0, 3.0 * track.length, 997)  # unwrapped s too
    d = np.linspace(-6.0, 6.0, s.size)
    x, y, psi = fmap(s, d)
    xr, yr, psir = track.to_world(s, d)
    assert np.max(np.hypot(x - xr, y - yr)) < 0.01
    assert np.max(np.abs(np.angle(np.exp(1j * (psi - psir))))) < 1e-3


# --- overlays -------------------------------------------------------------------------
def test_overlay_is_drawn_along_the_curve_and_clears(circle_csv):
    env = _env(circle_csv)
    plain = env.render()
    ev, tv = np.array(env.unwrapped._ev), np.array(env.unwrapped._tvs[0])
    ov = _overlay(ev, tv)
    env.unwrapped.set_overlay(ov)
    drawn = env.render()
    assert np.mean(np.any(plain != drawn, axis=-1)) > 0.01
    # The plan 60-84 m on (bent ~30 m up the frame) is drawn where to_world puts it: blue there.
    renderer = env.unwrapped._renderer
    cols_rows = renderer.world_to_pixel(ov.ev_plan[:, 0], ov.ev_plan[:, 1])
    far = cols_rows[4:7]
    assert all(0 <= c < W and 0 <= r < H for c, r in far)
    hits = [
        np.any(
            [_blueish(px) for px in drawn[int(r) - 3 : int(r) + 4, int(c) - 3 : int(c) + 4].reshape(-1, 3)]
        )
        for c, r in far
    ]
    assert all(hits), "plan dots missing where track.to_world puts them"
    for name in ("ev_plan", "tv_samples", "tv_mean", "constraints", "safety_rectangles"):
        env.unwrapped.set_overlay(Overlay(**{name: getattr(ov, name)}))
        assert np.any(env.render() != plain), f"{name} drew nothing on a curve"
    env.unwrapped.set_overlay(None)
    np.testing.assert_array_equal(env.render(), plain)
    env.close()


def test_non_finite_and_extreme_overlays_never_crash_on_a_circuit(circle_csv):
    env = _env(circle_csv)
    nan, inf = np.nan, np.inf
    s = float(env.unwrapped._ev[0])
    ov = Overlay(
        ev_plan=np.array([[s, 0.0], [nan, 1.0], [s + 20.0, inf], [1e12, -1e12], [s + 40.0, 1.0]]),
        tv_samples=np.full((2, 3, 2), nan),
        tv_mean=np.array([[s + 80.0, 0.0], [s + 90.0, nan], [s + 100.0, 1.0], [1e9, 1e9]]),
        tv_sigma=np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1e8], [-1.0, -1.0]]),
        constraints=np.array(
            [[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [nan, 1.0, 0.0], [0.0, 1.0, -s - 50.0], [1.0, 0.0, -2.0]]
        ),
        safety_rectangles=np.array([[nan, 0.0, 5.0, 2.0], [s + 80.0, 0.0, 1e9, -3.0]]),
        label="",
    )
    env.unwrapped.set_overlay(ov)
    for _ in range(2):
        frame = env.render()
        assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
        env.step(np.array([0.0, 0.0]))
    env.unwrapped.set_overlay(Overlay(ev_plan=np.zeros((0, 2)), tv_samples=np.zeros((0, 0, 2))))
    assert env.render().shape == (H, W, 3)
    env.close()


# --- the straight road is untouched ----------------------------------------------------
_STRAIGHT_REFERENCE = "611a217bd22af93c"
"""sha256 prefix of the frame below, rendered BEFORE circuits were added (pygame-ce 2.5.8)."""


def test_straight_road_frames_are_unchanged():
    import pygame

    from gp_overtake_env.rendering.overlay_draw import OverlayPainter
    from gp_overtake_env.rendering.scene import Scene

    cfg = OvertakeConfig()
    ev = np.array([10.0, 0.5, 0.02, 60.0])
    tv = np.array([60.0, 50.0, -2.0, 0.3])
    hist = [
        ((ev[0] - 12 * k, ev[1], ev[2], ev[3]), (tv[0] - 10 * k, tv[1], tv[2], tv[3]))
        for k in range(4, -1, -1)
    ]
    r = Renderer("rgb_array", show_hud=False)
    frame = r.render(config=cfg, ev_state=ev, tv_state=tv, history=hist, overlay=_overlay(ev, tv), step=5)
    assert frame.shape == (160, 1200, 3)
    r.close()
    # The same frame from the straight scene and painter directly, as the renderer drew it before.
    scene = Scene(1200, 160, None, 0.25)
    painter = OverlayPainter(scene)
    scene.configure(cfg)
    scene.follow(float(ev[0]))
    scene.draw_road()
    scene.draw_history(hist, True)
    painter.draw(_overlay(ev, tv))
    scene.draw_cars(ev, tv, True)
    scene.draw_offscreen_marker(float(tv[0]), float(tv[2]))
    np.testing.assert_array_equal(frame, scene.rgb_array())
    if pygame.version.ver != "2.5.8":
        pytest.skip(f"reference hash made with pygame-ce 2.5.8, this is {pygame.version.ver}")
    assert hashlib.sha256(frame.tobytes()).hexdigest()[:16] == _STRAIGHT_REFERENCE


_MONZA_REFERENCE = "0f674f727fd4932e"
"""sha256 prefix of the one-opponent Monza frame below, rendered BEFORE several opponents were
supported (pygame-ce 2.5.8): one opponent must still draw exactly this."""


def test_one_opponent_circuit_frame_is_unchanged():
    import pygame

    cfg = OvertakeConfig(track="Monza", ev_a_lat_max=15)
    ev, tv = (100.0, 0.5, 0.02, 60.0), (120.0, 50.0, -2.0, 0.3)
    hist = [
        ((ev[0] - 12 * k, ev[1], ev[2], ev[3]), (tv[0] - 10 * k, tv[1], tv[2], tv[3]))
        for k in range(4, -1, -1)
    ]
    r = Renderer("rgb_array", show_hud=False)
    frame = r.render(config=cfg, ev_state=ev, tv_state=tv, history=hist, step=7)
    # The env's multi-opponent call with one opponent draws the same frame.
    listed = r.render(config=cfg, ev_state=ev, tv_states=[tv], history=[(e, (t,)) for e, t in hist], step=7)
    r.close()
    np.testing.assert_array_equal(listed, frame)
    if pygame.version.ver != "2.5.8":
        pytest.skip(f"reference hash made with pygame-ce 2.5.8, this is {pygame.version.ver}")
    assert hashlib.sha256(frame.tobytes()).hexdigest()[:16] == _MONZA_REFERENCE


# --- human mode and video ---------------------------------------------------------------
def test_human_window_takes_the_circuit_frame_size(circle_csv):
    import pygame

    r = Renderer("human")
    assert r.render(config=OvertakeConfig(dt=0.02), ev_state=(0, 0, 0, 60), tv_state=(40, 50, 0, 0)) is None
    assert pygame.display.get_surface().get_size() == (1200, 160)
    cfg = OvertakeConfig(dt=0.02, track=circle_csv)
    assert r.render(config=cfg, ev_state=(0, 0, 0, 60), tv_state=(40, 50, 0, 0)) is None
    assert pygame.display.get_surface().get_size() == (W, H)
    r.close()


def _record(track: str, folder: str, steps: int) -> list:
    from gymnasium.wrappers import RecordVideo

    env = gym.make("Overtake-v0", config={"track": track}, render_mode="rgb_array")
    env = RecordVideo(env, folder, episode_trigger=lambda _: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.array([0.0, 0.0]))
    env.close()
    import pathlib

    return list(pathlib.Path(folder).glob("*.mp4"))


def test_record_video_on_a_circuit(circle_csv, tmp_path):
    pytest.importorskip("moviepy")
    videos = _record(circle_csv, str(tmp_path / "videos"), 10)
    assert videos, "no mp4 written"
    assert videos[0].stat().st_size > 1000


@pytest.mark.slow
def test_real_circuit_through_the_env_and_record_video(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make("Overtake-v0", config={"track": "Monza"}, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (H, W, 3) and frame.std() > 5.0
    assert _near(frame, EV_COLOR).sum() > 50
    env.close()
    videos = _record("Monza", str(tmp_path / "videos"), 15)
    assert videos and videos[0].stat().st_size > 1000


# --- the overview -----------------------------------------------------------------------
def test_circuit_overview_writes_a_png(circle_csv, tmp_path):
    from experiments.circuit_overview import circuit_overview, main, trace_xy

    track = tracks.load(circle_csv)
    env = _env(circle_csv)
    ev, tv = [], []
    for _ in range(20):
        env.step(np.array([0.0, math.atan(4.0 / RADIUS)]))
        ev.append(env.unwrapped._ev)
        tv.append(env.unwrapped._tvs[0])
    env.close()
    ev_arr, tv_arr = np.array(ev), np.array(tv)
    out = circuit_overview(
        track, ev_arr, tv_arr, tmp_path / "sub" / "overview.png", title="circle", overtake=ev_arr[-1, :2]
    )
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    # Frenet (s, d) rows convert with track.to_world: on the circle, |XY| = R - d.
    xy = trace_xy(track, ev_arr[:, :2])
    assert np.allclose(np.hypot(xy[:, 0], xy[:, 1]), RADIUS - ev_arr[:, 1], atol=0.5)
    world = circuit_overview(track, xy, None, tmp_path / "world.png", frame="world")
    assert world.exists()
    with pytest.raises(ValueError, match="trace"):
        trace_xy(track, np.zeros((3, 3)))
    assert main(["--track", circle_csv, "--out", str(tmp_path / "bare")]) == 0
    assert list((tmp_path / "bare").glob("circuit_*.png"))


@pytest.mark.parametrize("name", ["BrandsHatch", "procedural:17"])
def test_every_piece_of_the_lap_can_be_drawn(name):
    """Each piece's centre and edges are long enough for highway-env's spline (>= 1 m): the lap's
    last piece used to be the left-over 0.5 m of BrandsHatch and ``procedural:17``, and drawing it
    raised once the camera came there (a flaky ``check_env`` of the circuit preset)."""
    from gp_overtake_env.rendering.circuit_road import PIECE_LENGTH, TrackGeometry

    geometry = TrackGeometry(tracks.load(name))
    for k in range(len(geometry.bounds) - 1):
        piece = geometry.piece(k)
        for line in (geometry.center[piece], geometry.left[piece], geometry.right[piece]):
            assert np.hypot(*np.diff(line, axis=0).T).sum() > 0.4 * PIECE_LENGTH, (name, k)
        geometry.lane(k)  # highway-env's PolyLane builds
