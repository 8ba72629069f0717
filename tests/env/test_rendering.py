"""Rendering of Overtake-v0: frames, coordinates, overlays, lifecycle, memory, video."""

from __future__ import annotations

import copy
import gc
import os
import time

os.environ["SDL_VIDEODRIVER"] = "offscreen"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pygame", reason="the render extra is not installed")
pytest.importorskip("highway_env", reason="the render extra is not installed")

import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from gp_overtake_env.config import OvertakeConfig  # noqa: E402
from gp_overtake_env.rendering import (  # noqa: E402
    EV_COLOR,
    ROAD_COLOR,
    TV_COLOR,
    Overlay,
    Renderer,
    live_renderer_count,
)

W, H = 1200, 160  # the renderer's default frame size


def _make(**kwargs):
    env = gym.make("Overtake-v0", render_mode="rgb_array", **kwargs)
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


def _assert_valid_frame(frame: np.ndarray) -> None:
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8
    assert frame.shape == (H, W, 3)
    assert frame.std() > 5.0, "frame is blank"
    assert _near(frame, ROAD_COLOR, 3).mean() > 0.3, "road gray missing"
    assert _near(frame, EV_COLOR).sum() > 100, "no blue EV"
    assert _near(frame, TV_COLOR).sum() > 100, "no red TV"


def _demo_overlay(ev: np.ndarray, tv: np.ndarray, k: int = 10) -> Overlay:
    steps = np.arange(1, k + 1, dtype=float)
    plan = np.column_stack([ev[0] + 12.0 * steps, ev[1] - 0.3 * steps])
    mean = np.column_stack([tv[0] + 10.0 * steps, tv[2] + 0.2 * steps])
    sigma = np.column_stack([0.1 * steps, 0.15 * steps])
    rng = np.random.default_rng(0)
    samples = mean + rng.normal(0.0, 1.0, (20, k, 2)) * sigma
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


# --- frames and coordinates ---------------------------------------------------------
def test_rgb_array_frame_shows_road_and_both_cars():
    env = _make()
    frame = env.render()
    _assert_valid_frame(frame)
    renderer = env.unwrapped._renderer
    # Paper start: EV at (0, 0) sits at 25 % of the width on the road's centre line.
    col, row = renderer.world_to_pixel(0.0, 0.0)
    assert (col, row) == pytest.approx((0.25 * W, H / 2))
    assert _blueish(frame[int(row), int(col)])
    # The TV (x=80, y=-2.5: right of the centre line) is ahead, in view and BELOW the centre.
    col, row = renderer.world_to_pixel(80.0, -2.5)
    assert col < W and row > H / 2
    assert _redish(frame[int(row), int(col)])
    env.close()


def test_left_is_up_on_screen():
    """d > 0 is left of the driver; driving goes left to right, so left is up."""
    env = _make(config={"ev_init": [0.0, 3.0, 0.0, 60.0]})
    frame = env.render()
    scale = env.unwrapped._renderer.scaling
    col, row = 0.25 * W, H / 2 - 3.0 * scale
    assert _blueish(frame[int(row), int(col)])
    assert not _blueish(frame[int(H / 2), int(col)])
    env.close()


def test_frame_changes_when_cars_move():
    env = _make()
    first = env.render()
    for _ in range(3):
        env.step(np.array([0.0, 0.002]))
    second = env.render()
    _assert_valid_frame(second)
    assert np.mean(np.any(first != second, axis=-1)) > 0.005
    env.close()


def test_history_ghosts_are_drawn_transparent():
    env = _make()
    for _ in range(3):
        env.step(np.array([0.0, 0.0]))
    frame = env.render()
    renderer = env.unwrapped._renderer
    s_old = env.unwrapped._history[-2][0][0]
    col, row = renderer.world_to_pixel(s_old, 0.0)
    ghost = frame[int(row), int(col)].astype(int)
    # Blended blue over road gray: bluer than the road, paler than the car.
    assert ghost[2] > ROAD_COLOR[2] + 10 and ghost[2] < EV_COLOR[2] - 10
    env.close()


def test_hud_does_not_crash_and_text_is_drawn():
    env = _make()
    frame = env.render()
    hud = frame[2:20, 2:300]
    assert np.any(np.all(hud > 240, axis=-1)), "white HUD text expected in the top-left corner"
    env.close()


# --- overlays -------------------------------------------------------------------------
def test_overlay_changes_frame_and_clearing_restores_it():
    env = _make()
    plain = env.render()
    ev, tv = env.unwrapped._ev, env.unwrapped._tvs[0]
    env.unwrapped.set_overlay(_demo_overlay(np.array(ev), np.array(tv)))
    with_overlay = env.render()
    _assert_valid_frame(with_overlay)
    assert np.mean(np.any(plain != with_overlay, axis=-1)) > 0.01
    env.unwrapped.set_overlay(None)
    np.testing.assert_array_equal(env.render(), plain)
    env.close()


def test_each_overlay_field_draws_something():
    env = _make()
    plain = env.render()
    full = _demo_overlay(np.array(env.unwrapped._ev), np.array(env.unwrapped._tvs[0]))
    for name in ("ev_plan", "tv_samples", "tv_mean", "constraints", "safety_rectangles", "label"):
        kwargs = {name: getattr(full, name)}
        env.unwrapped.set_overlay(Overlay(**kwargs))
        assert np.any(env.render() != plain), f"{name} drew nothing"
    env.unwrapped.set_overlay(Overlay(tv_mean=full.tv_mean, tv_sigma=full.tv_sigma))
    band = env.render()
    env.unwrapped.set_overlay(Overlay(tv_mean=full.tv_mean))
    assert np.any(band != env.render()), "tv_sigma band drew nothing"
    env.close()


def test_overlay_accepts_a_mapping():
    env = _make()
    env.unwrapped.set_overlay({"ev_plan": [[10.0, 0.0], [30.0, -1.0], [50.0, -2.0]], "label": "B"})
    _assert_valid_frame(env.render())
    env.close()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("ev_plan", np.zeros((5, 3))),
        ("ev_plan", np.zeros(5)),
        ("tv_samples", np.zeros((5, 2))),
        ("tv_samples", np.zeros((3, 5, 4))),
        ("tv_mean", np.zeros((5, 2, 1))),
        ("constraints", np.zeros((5, 2))),
        ("safety_rectangles", np.zeros((5, 3))),
        ("ev_plan", "not numbers"),
    ],
)
def test_overlay_bad_shape_raises_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        Overlay(**{field: value})


def test_overlay_sigma_needs_matching_mean_and_label_must_be_text():
    with pytest.raises(ValueError, match="tv_sigma"):
        Overlay(tv_sigma=np.ones((4, 2)))
    with pytest.raises(ValueError, match="tv_sigma"):
        Overlay(tv_mean=np.ones((4, 2)), tv_sigma=np.ones((5, 2)))
    with pytest.raises(ValueError, match="label"):
        Overlay(label=3)
    with pytest.raises(ValueError, match="unknown"):
        Overlay.coerce({"ev_path": np.zeros((3, 2))})


def test_overlay_is_frozen_and_copies_its_inputs():
    plan = np.zeros((3, 2))
    ov = Overlay(ev_plan=plan)
    plan[0, 0] = 99.0
    assert ov.ev_plan[0, 0] == 0.0
    assert not ov.ev_plan.flags.writeable
    with pytest.raises(AttributeError):
        ov.label = "x"


def test_non_finite_and_extreme_overlays_never_crash():
    env = _make()
    nan, inf = np.nan, np.inf
    ov = Overlay(
        ev_plan=np.array([[0.0, 0.0], [nan, 1.0], [20.0, inf], [1e12, -1e12], [40.0, 1.0]]),
        tv_samples=np.full((2, 3, 2), nan),
        tv_mean=np.array([[80.0, 0.0], [90.0, nan], [100.0, 1.0], [1e9, 1e9]]),
        tv_sigma=np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1e8], [-1.0, -1.0]]),
        constraints=np.array(
            [[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [nan, 1.0, 0.0], [0.0, 1.0, -50.0], [1.0, 0.0, -2.0]]
        ),
        safety_rectangles=np.array([[nan, 0.0, 5.0, 2.0], [80.0, 0.0, 1e9, -3.0]]),
        label="",
    )
    env.unwrapped.set_overlay(ov)
    for _ in range(2):
        frame = env.render()
        assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
        env.step(np.array([0.0, 0.0]))
    empty = Overlay(ev_plan=np.zeros((0, 2)), tv_samples=np.zeros((0, 0, 2)), constraints=np.zeros((0, 3)))
    env.unwrapped.set_overlay(empty)
    assert env.render().shape == (H, W, 3)
    env.close()


# --- lifecycle ------------------------------------------------------------------------
def test_closing_one_env_does_not_break_another():
    env_a, env_b = _make(), _make()
    env_a.render()
    env_b.render()
    env_a.close()
    env_a.close()  # idempotent
    env_b.step(np.array([0.0, 0.0]))
    _assert_valid_frame(env_b.render())
    # And a closed env renders again on demand (a fresh renderer).
    _assert_valid_frame(env_a.render())
    env_a.close()
    env_b.close()


def test_human_mode_returns_none_and_closing_it_keeps_rgb_working():
    rgb = _make()
    human = gym.make("Overtake-v0", render_mode="human")
    human.reset(seed=0)  # renders a first frame itself
    assert human.render() is None
    human.close()
    _assert_valid_frame(rgb.render())
    rgb.close()


def test_two_human_windows_close_the_display_only_with_the_last():
    import pygame

    cfg = OvertakeConfig(dt=0.02)  # the human clock ticks at 1/dt: keep the test fast
    args = {"config": cfg, "ev_state": (0, 0, 0, 60), "tv_state": (40, 50, 0, 0), "history": []}
    before = live_renderer_count()
    one, two = Renderer("human"), Renderer("human")
    assert one.render(**args) is None
    # An rgb_array renderer made while a window is open keeps working after the windows close.
    rgb = Renderer("rgb_array")
    assert live_renderer_count() == (before[0] + 3, before[1] + 2)
    one.close()
    assert pygame.display.get_init(), "closing one window must not close the other's display"
    assert two.render(**args) is None
    two.close()
    two.close()
    assert live_renderer_count() == (before[0] + 1, before[1])
    assert not pygame.display.get_init()
    frame = rgb.render(**args)
    assert frame.shape == (H, W, 3) and frame.std() > 5.0
    rgb.close()
    assert live_renderer_count() == before


def test_renderer_direct_use_sizes_and_validation():
    cfg = OvertakeConfig()
    r = Renderer("rgb_array", width=600, height=150, scaling=10.0)
    frame = r.render(config=cfg, ev_state=(0, 0, 0, 60), tv_state=(30, 50, -2.5, 0), history=[], step=3)
    assert frame.shape == (150, 600, 3) and frame.dtype == np.uint8
    assert r.scaling == 10.0
    r.close()
    r.close()
    assert r.closed
    assert r.render(config=cfg, ev_state=(0, 0, 0, 60), tv_state=(30, 50, -2.5, 0)).shape == (150, 600, 3)
    r.close()
    with pytest.raises(ValueError, match="render_mode"):
        Renderer("ansi")
    with pytest.raises(ValueError, match="width"):
        Renderer("rgb_array", width=0)
    with pytest.raises(ValueError, match="scaling"):
        Renderer("rgb_array", scaling=-1.0)


def test_env_with_renderer_deepcopies_and_the_copy_renders():
    env = _make()
    env.render()
    clone = copy.deepcopy(env.unwrapped)
    assert clone._renderer is None
    _assert_valid_frame(clone.render())
    clone.close()
    env.close()


def test_make_render_close_cycles_do_not_grow_memory():
    psutil = pytest.importorskip("psutil")
    proc = psutil.Process()

    def cycle() -> None:
        env = _make()
        env.step(np.array([0.0, 0.0]))
        env.render()
        env.close()

    for _ in range(10):  # warm-up: imports, font cache, allocator pools
        cycle()
    gc.collect()
    rss0 = proc.memory_info().rss
    for _ in range(200):
        cycle()
    gc.collect()
    growth_mb = (proc.memory_info().rss - rss0) / 2**20
    print(f"RSS growth over 200 make/render/close cycles: {growth_mb:.2f} MB")
    assert growth_mb < 20.0


def test_rgb_frame_is_fast():
    env = _make()
    env.unwrapped.set_overlay(_demo_overlay(np.array(env.unwrapped._ev), np.array(env.unwrapped._tvs[0])))
    env.render()
    times = []
    for _ in range(30):
        t0 = time.perf_counter()
        env.render()
        times.append(time.perf_counter() - t0)
    env.close()
    median_ms = 1e3 * float(np.median(times))
    print(f"median rgb_array frame: {median_ms:.2f} ms")
    assert median_ms < 50.0  # generous for loaded CI machines; a few ms locally


# --- video ----------------------------------------------------------------------------
def test_record_video_writes_an_mp4(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gym.make("Overtake-v0", render_mode="rgb_array")
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda _: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([0.0, 0.0]))
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos, "no mp4 written"
    assert videos[0].stat().st_size > 1000
