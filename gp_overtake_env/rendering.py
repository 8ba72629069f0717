"""Drawing of ``Overtake-v0`` with highway-env's road and vehicle graphics, plus agent overlays.

The env builds one :class:`Renderer` lazily on the first ``render()`` call::

    renderer = Renderer("rgb_array")            # or "human" (a pygame window)
    frame = renderer.render(config=cfg, ev_state=(s, d, phi, v), tv_state=(x, vx, y, vy),
                            history=[(ev_state, tv_state), ...], overlay=None, step=0)
    renderer.close()

Only highway-env's *drawing* classes are used (``WorldSurface``, ``LaneGraphics`` on a
``Road`` of three ``StraightLane``\\ s, ``VehicleGraphics`` on lightweight ``Vehicle``
proxies). Its ``AbstractEnv``/``EnvViewer`` are slow and give black frames under
``SDL_VIDEODRIVER=dummy``; ``rgb_array`` here never opens a window and works under
``SDL_VIDEODRIVER=offscreen``.

Coordinates: our lateral ``d`` is positive to the LEFT, 0 on the centre line; pygame's y
axis points down. A world point ``(s, d)`` is drawn at highway-env position
``(s, road_width / 2 - d)`` with heading ``-phi``, so with driving going left to right the
driver's left is up on the screen. The camera follows the EV's ``s``.

Agents hand drawings to the env with ``env.unwrapped.set_overlay(Overlay(...))``: the predicted
EV path, TV sample trajectories, their mean and 2-sigma band, the active safety constraint
and safety rectangles (the paper's Fig. "shots").
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402
from highway_env.road.graphics import LaneGraphics, WorldSurface  # noqa: E402
from highway_env.road.lane import LineType, StraightLane  # noqa: E402
from highway_env.road.road import Road, RoadNetwork  # noqa: E402
from highway_env.vehicle.graphics import VehicleGraphics  # noqa: E402
from highway_env.vehicle.kinematics import Vehicle  # noqa: E402

__all__ = ["Overlay", "Renderer", "EV_COLOR", "TV_COLOR", "live_renderer_count"]

Color = tuple[int, ...]

EV_COLOR: Color = (30, 90, 230)
"""The ego vehicle is blue, as in the paper."""
TV_COLOR: Color = (225, 45, 45)
"""The target vehicle is red, as in the paper."""
ROAD_COLOR: Color = WorldSurface.GREY
GRASS_COLOR: Color = (86, 150, 70)
PLAN_COLOR: Color = (20, 50, 190)
TV_MEAN_COLOR: Color = (190, 0, 0)
TV_SAMPLE_COLOR: Color = (255, 70, 70, 70)
BAND_COLOR: Color = (235, 235, 235, 120)
CONSTRAINT_COLOR: Color = (255, 150, 0)
RECT_COLOR: Color = (210, 0, 0)
HUD_TEXT_COLOR: Color = (255, 255, 255)
HUD_BG_COLOR: Color = (0, 0, 0, 140)

_RENDER_MODES = ("rgb_array", "human")
_ROAD_FRACTION = 0.6  # default scaling: the road fills 60 % of the height, verges the rest
_LANE_START = -1.0e5  # lanes must cover every s an episode reaches (stripes are clipped to the lane)
_LANE_LENGTH = 1.0e7

# pygame has one display and one font module per process, but many renderers may live at once
# (vector envs, two envs side by side): count them so that closing one never breaks another.
_LIVE_RENDERERS = 0
_LIVE_WINDOWS = 0
_FONTS: dict[int, Any] = {}  # size -> pygame Font; cached because creating one per frame leaks time


# --- overlay --------------------------------------------------------------------------
_OVERLAY_SHAPES: dict[str, tuple[int | None, ...]] = {
    "ev_plan": (None, 2),
    "tv_samples": (None, None, 2),
    "tv_mean": (None, 2),
    "tv_sigma": (None, 2),
    "constraints": (None, 3),
    "safety_rectangles": (None, 4),
}


def _shape_text(shape: tuple[int | None, ...]) -> str:
    dims = [
        "M" if len(shape) == 3 and i == 0 else ("K" if n is None else str(n)) for i, n in enumerate(shape)
    ]
    return "(" + ", ".join(dims) + ")"


@dataclass(frozen=True)
class Overlay:
    """Agent predictions drawn on top of the road, all in world coordinates and all optional.

    Positions are ``(s, d)`` for the EV and ``(x, y)`` for the TV (lateral positive to the left).

    * ``ev_plan`` ``(K, 2)``: predicted EV path — dashed blue line with dots.
    * ``tv_samples`` ``(M, K, 2)``: sampled TV trajectories — thin faint red lines.
    * ``tv_mean`` ``(K, 2)``: predicted TV mean — dashed red line.
    * ``tv_sigma`` ``(K, 2)``: std of ``(x, y)`` per step (needs ``tv_mean`` of the same ``K``) —
      gray band ``y_mean ± 2 sigma_y`` along ``x_mean``.
    * ``constraints`` ``(K, 3)``: rows ``(q_y, q_x, q_t)`` of ``0 >= q_y*d + q_x*s + q_t``. The
      first row that is not all zero is drawn across the view as an orange line with ticks on
      its forbidden side (where ``q_y*d + q_x*s + q_t > 0``). The other rows are drawn faint:
      if ``ev_plan`` has the same ``K``, as short pieces at the plan's point ``k`` (the point
      that row binds), otherwise as full lines (repeats skipped).
    * ``safety_rectangles`` ``(K, 4)``: rows ``(center_x, center_y, length, width)`` —
      dashed red outlines, the first one strong, the others faint.
    * ``label``: extra HUD text (e.g. the constraint case letter).

    Arrays are copied and made read-only. Wrong shapes raise ``ValueError`` naming the field;
    rows with non-finite values are skipped when drawing.
    """

    ev_plan: np.ndarray | None = None
    tv_samples: np.ndarray | None = None
    tv_mean: np.ndarray | None = None
    tv_sigma: np.ndarray | None = None
    constraints: np.ndarray | None = None
    safety_rectangles: np.ndarray | None = None
    label: str | None = None

    def __post_init__(self) -> None:
        for name, shape in _OVERLAY_SHAPES.items():
            value = getattr(self, name)
            if value is None:
                continue
            try:
                arr = np.array(value, dtype=np.float64)  # a copy: the agent may reuse its buffers
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"Overlay.{name} must be a numeric array, got {type(value).__name__}"
                ) from exc
            if arr.ndim != len(shape) or any(
                n is not None and a != n for a, n in zip(arr.shape, shape, strict=True)
            ):
                raise ValueError(
                    f"Overlay.{name} must have shape {_shape_text(shape)}, got shape {arr.shape}"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.tv_sigma is not None:
            if self.tv_mean is None:
                raise ValueError("Overlay.tv_sigma needs tv_mean (the band is drawn around the mean)")
            if self.tv_sigma.shape != self.tv_mean.shape:
                raise ValueError(
                    f"Overlay.tv_sigma must have the shape of tv_mean {self.tv_mean.shape}, "
                    f"got shape {self.tv_sigma.shape}"
                )
        if self.label is not None and not isinstance(self.label, str):
            raise ValueError(f"Overlay.label must be a str or None, got {type(self.label).__name__}")

    @classmethod
    def coerce(cls, overlay: Overlay | Mapping[str, Any] | None) -> Overlay | None:
        """An ``Overlay`` from an ``Overlay``, a mapping of its fields, or ``None``."""
        if overlay is None or isinstance(overlay, Overlay):
            return overlay
        if isinstance(overlay, Mapping):
            valid = {f.name for f in fields(cls)}
            unknown = sorted(set(overlay) - valid)
            if unknown:
                raise ValueError(f"unknown Overlay field(s) {unknown}; valid: {sorted(valid)}")
            return cls(**overlay)
        raise TypeError(f"overlay must be an Overlay, a mapping or None, got {type(overlay).__name__}")


# --- helpers --------------------------------------------------------------------------
class _GhostGraphics(VehicleGraphics):
    """``VehicleGraphics`` whose outline and tyres fade with the body (``BLACK`` set per draw)."""

    BLACK: Color = (60, 60, 60, 255)


class _GhostVehicle(Vehicle):
    """Proxy for past boxes. Being a subclass, VehicleGraphics skips its tyres: cheaper and calmer."""


def _font(size: int) -> Any:
    """A cached pygame font, or ``None`` when pygame has no font support."""
    try:
        if not pygame.font.get_init():
            pygame.font.init()
            _FONTS.clear()  # fonts made before a font.quit() are dead
        font = _FONTS.get(size)
        if font is None:
            font = _FONTS[size] = pygame.font.Font(None, size)
        return font
    except (pygame.error, NotImplementedError, ImportError, AttributeError, OSError):
        return None


_tobytes = getattr(pygame.image, "tobytes", None) or pygame.image.tostring  # pygame < 2.1.3


def live_renderer_count() -> tuple[int, int]:
    """``(open renderers, open human windows)`` in this process (for tests and debugging)."""
    return _LIVE_RENDERERS, _LIVE_WINDOWS


def _clip_params(
    x0: float, y0: float, dx: float, dy: float, lo: tuple[float, float], hi: tuple[float, float]
) -> tuple[float, float] | None:
    """Liang-Barsky: the parameter range ``[t0, t1]`` of ``(x0, y0) + t (dx, dy)``, t in [0, 1], inside a box."""
    t0, t1 = 0.0, 1.0
    for p, d, low, high in ((x0, dx, lo[0], hi[0]), (y0, dy, lo[1], hi[1])):
        if d == 0.0:
            if p < low or p > high:
                return None
            continue
        ta, tb = (low - p) / d, (high - p) / d
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return None
    return t0, t1


def _finite_rows(arr: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(arr.reshape(arr.shape[0], -1)), axis=1)


# --- renderer -------------------------------------------------------------------------
class Renderer:
    """Draws one env's frames (``rgb_array``: offscreen, returns ``(H, W, 3)`` uint8; ``human``: a window).

    ``width``/``height`` are the frame size in pixels; ``scaling`` is pixels per metre
    (default: the road fills 60 % of the height, the rest is verge); ``ev_fraction`` is where
    the EV sits across the width (the camera follows it, the TV ahead stays in view).
    The default 1200x160 px at 8 px/m shows 150 m of road: the paper's 80 m start gap and
    most of a 2 s prediction horizon at 60 m/s fit in one frame.
    """

    def __init__(
        self,
        render_mode: str = "rgb_array",
        width: int = 1200,
        height: int = 160,
        scaling: float | None = None,
        ev_fraction: float = 0.25,
        show_hud: bool = True,
    ) -> None:
        if render_mode not in _RENDER_MODES:
            raise ValueError(f"render_mode must be one of {_RENDER_MODES}, got {render_mode!r}")
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 16:
                raise ValueError(f"{name} must be an integer >= 16 pixels, got {value!r}")
        if scaling is not None and not (math.isfinite(scaling) and scaling > 0):
            raise ValueError(f"scaling must be a positive number of pixels per metre, got {scaling!r}")
        if not 0.0 <= ev_fraction <= 1.0:
            raise ValueError(f"ev_fraction must be in [0, 1], got {ev_fraction!r}")
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.user_scaling = None if scaling is None else float(scaling)
        self.ev_fraction = float(ev_fraction)
        self.show_hud = show_hud
        self._open = False
        self._window: Any = None
        self._clock: Any = None
        self._surface: WorldSurface | None = None
        self._layer: pygame.Surface | None = None
        self._road: Road | None = None
        self._road_key: tuple[float, int] | None = None
        self._half_width = 6.0
        self._ev_proxy: Vehicle | None = None
        self._tv_proxy: Vehicle | None = None
        self._ghost_proxy: Vehicle | None = None
        self._open_resources()

    # --- lifecycle ----------------------------------------------------------------------
    def _open_resources(self) -> None:
        global _LIVE_RENDERERS, _LIVE_WINDOWS
        if self.render_mode == "human":
            pygame.display.init()
            self._window = pygame.display.set_mode((self.width, self.height))
            pygame.display.set_caption("Overtake-v0")
            self._clock = pygame.time.Clock()
            _LIVE_WINDOWS += 1
        # The world surface is a plain offscreen Surface in both modes; "human" blits it to the window.
        size = (self.width, self.height)
        self._surface = WorldSurface(size, 0, pygame.Surface(size))
        self._surface.centering_position = [self.ev_fraction, 0.5]  # own list: the class default is shared
        self._layer = pygame.Surface(size, pygame.SRCALPHA)
        self._layer.fill((0, 0, 0, 0))
        self._open = True
        _LIVE_RENDERERS += 1

    def close(self) -> None:
        """Release this renderer's surfaces (and the window if it was the last one). Idempotent."""
        global _LIVE_RENDERERS, _LIVE_WINDOWS
        if not self._open:
            return
        self._open = False
        _LIVE_RENDERERS = max(_LIVE_RENDERERS - 1, 0)
        self._surface = self._layer = None
        if self.render_mode == "human":
            self._window = self._clock = None
            _LIVE_WINDOWS = max(_LIVE_WINDOWS - 1, 0)
            # Only the last window closes the display: other human renderers still draw to it.
            if _LIVE_WINDOWS == 0 and pygame.display.get_init():
                pygame.display.quit()
        # pygame.quit() is never called: it would kill the fonts and surfaces of renderers that
        # are still alive; rgb_array needs no display, so there is nothing else to release.

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: pygame may already be gone
            self.close()

    @property
    def closed(self) -> bool:
        return not self._open

    # --- geometry -----------------------------------------------------------------------
    @property
    def scaling(self) -> float:
        """Pixels per metre of the last frame."""
        return self._surface.scaling if self._surface is not None else float("nan")

    def world_to_pixel(self, s: Any, d: Any) -> np.ndarray:
        """Pixel coordinates ``(col, row)`` of world points ``(s, d)`` in the last frame (float)."""
        surf = self._surface
        if surf is None:
            raise RuntimeError("renderer is closed")
        s, d = np.asarray(s, dtype=np.float64), np.asarray(d, dtype=np.float64)
        col = (s - surf.origin[0]) * surf.scaling
        row = (self._half_width - d - surf.origin[1]) * surf.scaling
        return np.stack([col, row], axis=-1)

    def _ensure_scene(self, config: Any) -> None:
        road_width, lanes = float(config.road_width), int(config.lane_count)
        if self._road_key != (road_width, lanes):
            self._road = self._build_road(road_width, lanes)
            self._road_key = (road_width, lanes)
            self._half_width = road_width / 2.0
            self._ev_proxy = self._make_proxy(EV_COLOR)
            self._tv_proxy = self._make_proxy(TV_COLOR)
            self._ghost_proxy = self._make_proxy(EV_COLOR, _GhostVehicle)
        surf = self._surface
        surf.scaling = self.user_scaling or _ROAD_FRACTION * self.height / road_width
        for proxy in (self._ev_proxy, self._tv_proxy, self._ghost_proxy):
            proxy.LENGTH, proxy.WIDTH = float(config.veh_length), float(config.veh_width)

    @staticmethod
    def _build_road(road_width: float, lanes: int) -> Road:
        """A straight road of ``lanes`` equal lanes, highway-env frame (y down, 0 at the left edge)."""
        net = RoadNetwork()
        lane_w = road_width / lanes
        for i in range(lanes):
            left = LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED
            right = LineType.CONTINUOUS_LINE if i == lanes - 1 else LineType.NONE
            y = (i + 0.5) * lane_w
            lane = StraightLane(
                [_LANE_START, y], [_LANE_START + _LANE_LENGTH, y], width=lane_w, line_types=(left, right)
            )
            net.add_lane("a", "b", lane)
        return Road(network=net, record_history=False)

    def _make_proxy(self, color: Color, cls: type[Vehicle] = Vehicle) -> Vehicle:
        # A Vehicle only as a container for VehicleGraphics; its dynamics are never stepped.
        proxy = cls(self._road, [0.0, self._half_width], 0.0, 0.0)
        proxy.color = color
        return proxy

    def _place(self, proxy: Vehicle, s: float, d: float, heading_left: float) -> None:
        proxy.position = np.array([s, self._half_width - d])
        proxy.heading = -heading_left

    # --- drawing ------------------------------------------------------------------------
    def render(
        self,
        *,
        config: Any,
        ev_state: Sequence[float],
        tv_state: Sequence[float],
        history: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
        overlay: Overlay | Mapping[str, Any] | None = None,
        step: int = 0,
    ) -> np.ndarray | None:
        """Draw one frame; ``rgb_array`` returns it as ``(H, W, 3)`` uint8, ``human`` shows it and returns None."""
        if not self._open:
            self._open_resources()  # rendering after close() reopens, like a fresh renderer
        overlay = Overlay.coerce(overlay)
        self._ensure_scene(config)
        surf = self._surface
        offscreen = self.render_mode != "human"  # convert_alpha needs a display mode

        s, d, phi, v = (float(z) for z in ev_state)
        x, vx, y, vy = (float(z) for z in tv_state)
        tv_heading = math.atan2(vy, vx) if abs(vx) > 1e-3 else 0.0  # as the env's collision test
        surf.move_display_window_to(np.array([s, self._half_width]))

        self._draw_road(surf)
        self._draw_history(surf, history, offscreen)
        if overlay is not None:
            self._draw_overlay(surf, overlay)
        self._place(self._tv_proxy, x, y, tv_heading)
        self._place(self._ev_proxy, s, d, phi)
        VehicleGraphics.display(self._tv_proxy, surf, offscreen=offscreen)
        VehicleGraphics.display(self._ev_proxy, surf, offscreen=offscreen)
        self._draw_offscreen_marker(surf, x, y)
        if self.show_hud:
            label = overlay.label if overlay is not None else None
            self._draw_hud(surf, step, v, vx, x - s, label)

        if self.render_mode == "human":
            pygame.event.pump()  # keeps the window responsive; the env owns the control flow
            self._window.blit(surf, (0, 0))
            pygame.display.flip()
            self._clock.tick(max(1, round(1.0 / float(config.dt))))
            return None
        buf = _tobytes(surf, "RGB")
        return np.frombuffer(buf, dtype=np.uint8).reshape(self.height, self.width, 3).copy()

    def _draw_road(self, surf: WorldSurface) -> None:
        """Verges, the road surface, then highway-env's lane markings over the visible stretch only."""
        surf.fill(GRASS_COLOR)
        top = surf.pos2pix(surf.origin[0], 0.0)[1]
        bottom = surf.pos2pix(surf.origin[0], 2.0 * self._half_width)[1]
        surf.fill(ROAD_COLOR, pygame.Rect(0, top, self.width, bottom - top))
        # LaneGraphics.display would place ~2x more stripes than visible (it sizes them for any
        # rotation); calling its line painters on the visible window halves the road's cost.
        spacing = LaneGraphics.STRIPE_SPACING
        view = self.width / surf.scaling
        for lane in self._road.network.graph["a"]["b"]:
            s_origin, _ = lane.local_coordinates(surf.origin)
            s0 = (math.floor(s_origin / spacing) - 1) * spacing
            count = int(math.ceil(view / spacing)) + 3
            for side in range(2):
                kind = lane.line_types[side]
                if kind == LineType.STRIPED:
                    LaneGraphics.striped_line(lane, surf, count, s0, side)
                elif kind == LineType.CONTINUOUS:
                    LaneGraphics.continuous_curve(lane, surf, count, s0, side)
                elif kind == LineType.CONTINUOUS_LINE:
                    LaneGraphics.continuous_line(lane, surf, count, s0, side)

    def _draw_history(self, surf: WorldSurface, history: Sequence[Any], offscreen: bool) -> None:
        """Past boxes of both cars, older ones fainter; the last entry is the current state and skipped."""
        history = list(history)
        past = history[:-1]
        n = len(past)
        if n == 0:
            return
        ghost = self._ghost_proxy
        min_gap = 0.5 * ghost.LENGTH  # a slow car's ghosts would pile up into a solid box
        for which, color in ((1, TV_COLOR), (0, EV_COLOR)):
            now = history[-1][which]
            last_drawn = (float(now[0]), float(now[1] if which == 0 else now[2]))
            for age_rank in range(n):  # newest first, so spacing is measured from the current car
                idx = n - 1 - age_rank
                state = past[idx][which]
                if which == 0:
                    ps, pd, heading = float(state[0]), float(state[1]), float(state[2])
                else:
                    ps, pd = float(state[0]), float(state[2])
                    heading = math.atan2(state[3], state[1]) if abs(state[1]) > 1e-3 else 0.0
                if not (math.isfinite(ps) and math.isfinite(pd) and math.isfinite(heading)):
                    continue
                if math.hypot(ps - last_drawn[0], pd - last_drawn[1]) < min_gap:
                    continue
                last_drawn = (ps, pd)
                alpha = int(25 + 75 * (idx + 1) / n)
                ghost.color = (*color[:3], alpha)
                _GhostGraphics.BLACK = (60, 60, 60, alpha)
                self._place(ghost, ps, pd, heading)
                _GhostGraphics.display(ghost, surf, offscreen=offscreen)

    def _to_px(self, surf: WorldSurface, pts: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` (longitudinal, lateral-left) -> float pixels ``(..., 2)``."""
        out = np.empty_like(pts, dtype=np.float64)
        out[..., 0] = (pts[..., 0] - surf.origin[0]) * surf.scaling
        out[..., 1] = (self._half_width - pts[..., 1] - surf.origin[1]) * surf.scaling
        return out

    def _draw_overlay(self, surf: WorldSurface, ov: Overlay) -> None:
        w, h = self.width, self.height
        lo, hi = (-20.0, -20.0), (w + 20.0, h + 20.0)
        layer = self._layer  # kept fully transparent between frames; only the dirty box is blitted
        dirty: list[pygame.Rect | None] = []

        # Translucent layer: 2-sigma band, faint samples, rectangles and secondary constraints.
        rows = self._constraint_rows(ov.constraints)
        if len(rows) > 1:
            plan = ov.ev_plan
            local = plan is not None and len(plan) == len(ov.constraints)
            seen = [rows[0][1]]
            for k, row in rows[1:]:
                if local:
                    # Row k binds the plan's point k: a short piece there says more than a full line.
                    seg = self._local_boundary(surf, row, plan, k)
                else:
                    if any(np.allclose(row, r) for r in seen):
                        continue
                    seen.append(row)
                    seg = self._halfplane_boundary(surf, row)
                if seg is not None:
                    dirty.append(
                        pygame.draw.line(layer, (*CONSTRAINT_COLOR, 140), seg[0], seg[1], 2 if local else 1)
                    )
        if ov.tv_mean is not None and ov.tv_sigma is not None:
            ok = _finite_rows(ov.tv_mean) & _finite_rows(ov.tv_sigma)
            mean, sig = ov.tv_mean[ok], np.abs(ov.tv_sigma[ok])
            if len(mean) >= 2:
                upper = np.column_stack([mean[:, 0], mean[:, 1] + 2.0 * sig[:, 1]])
                lower = np.column_stack([mean[:, 0], mean[:, 1] - 2.0 * sig[:, 1]])
                poly_px = self._to_px(surf, np.vstack([upper, lower[::-1]]))
                # Huge sigmas would give coordinates pygame cannot take; the band then fills the view anyway.
                np.clip(poly_px, -10.0 * (w + h), 10.0 * (w + h), out=poly_px)
                dirty.append(pygame.draw.polygon(layer, BAND_COLOR, poly_px.tolist()))
        if ov.tv_samples is not None:
            for traj in ov.tv_samples:
                dirty.append(self._polyline(layer, self._to_px(surf, traj), TV_SAMPLE_COLOR, 1, lo, hi))
        if ov.safety_rectangles is not None and len(ov.safety_rectangles) > 1:
            for rect in ov.safety_rectangles[1:]:
                dirty.append(self._draw_rect(surf, layer, rect, (*RECT_COLOR, 55), 1, lo, hi))
        boxes = [r for r in dirty if r is not None and r.width > 0 and r.height > 0]
        if boxes:
            # Per-pixel-alpha blits are the costly part of a frame: blit and clear only what was drawn.
            box = boxes[0].unionall(boxes[1:]).clip(layer.get_rect())
            surf.blit(layer, box.topleft, area=box)
            layer.fill((0, 0, 0, 0), box)

        # Strong marks, drawn straight onto the frame.
        if ov.safety_rectangles is not None and len(ov.safety_rectangles) > 0:
            self._draw_rect(surf, surf, ov.safety_rectangles[0], RECT_COLOR, 2, lo, hi)
        if rows:
            seg = self._halfplane_boundary(surf, rows[0][1])
            if seg is not None:
                pygame.draw.line(surf, CONSTRAINT_COLOR, seg[0], seg[1], 2)
                self._hatch(surf, rows[0][1], seg)
        if ov.tv_mean is not None:
            self._polyline(surf, self._to_px(surf, ov.tv_mean), TV_MEAN_COLOR, 2, lo, hi, dash=(8.0, 5.0))
        if ov.ev_plan is not None:
            px = self._to_px(surf, ov.ev_plan)
            self._polyline(surf, px, PLAN_COLOR, 2, lo, hi, dash=(8.0, 5.0))
            for col, row in px[np.all(np.isfinite(px), axis=1)]:
                if lo[0] <= col <= hi[0] and lo[1] <= row <= hi[1]:
                    pygame.draw.circle(surf, PLAN_COLOR, (col, row), 2.5)

    @staticmethod
    def _polyline(
        target: pygame.Surface,
        px: np.ndarray,
        color: Color,
        width: int,
        lo: tuple[float, float],
        hi: tuple[float, float],
        dash: tuple[float, float] | None = None,
    ) -> pygame.Rect | None:
        """A (dashed) polyline through finite points, clipped to the view; returns the drawn box (or None).

        Clipping first keeps far-away or huge points from producing coordinates pygame cannot
        take, or millions of invisible dashes.
        """
        box: pygame.Rect | None = None
        period = 0.0 if dash is None else dash[0] + dash[1]
        phase = 0.0  # arc length into the dash pattern, carried across segments so dashes stay even
        pts = px.tolist()
        for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
            if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(x1) and math.isfinite(y1)):
                phase = 0.0
                continue
            dx, dy = x1 - x0, y1 - y0
            seg_len = math.hypot(dx, dy)
            span = _clip_params(x0, y0, dx, dy, lo, hi) if seg_len > 0.0 else None
            if span is not None:
                t0, t1 = span
                if dash is None:
                    r = pygame.draw.line(
                        target, color, (x0 + t0 * dx, y0 + t0 * dy), (x0 + t1 * dx, y0 + t1 * dy), width
                    )
                    box = r if box is None else box.union(r)
                else:
                    a0, a1 = t0 * seg_len, t1 * seg_len
                    # Dash j starts at arc length j*period - phase along this segment.
                    first = math.floor((a0 + phase) / period) * period - phase
                    starts = np.arange(first, a1, period)
                    ends = np.minimum(starts + dash[0], a1)
                    starts = np.maximum(starts, a0)
                    ux, uy = dx / seg_len, dy / seg_len
                    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
                        if e > s:
                            a, b = (x0 + ux * s, y0 + uy * s), (x0 + ux * e, y0 + uy * e)
                            r = pygame.draw.line(target, color, a, b, width)
                            box = r if box is None else box.union(r)
            if period:
                phase = (phase + seg_len) % period
        return box

    def _draw_rect(
        self,
        surf: WorldSurface,
        target: pygame.Surface,
        rect: np.ndarray,
        color: Color,
        width: int,
        lo: tuple[float, float],
        hi: tuple[float, float],
    ) -> pygame.Rect | None:
        """Dashed outline of an axis-aligned world rectangle ``(center_x, center_y, length, width)``."""
        if not np.all(np.isfinite(rect)):
            return None
        cx, cy, length, wid = (float(z) for z in rect)
        hl, hw = abs(length) / 2.0, abs(wid) / 2.0
        corners = np.array(
            [
                [cx - hl, cy + hw],
                [cx + hl, cy + hw],
                [cx + hl, cy - hw],
                [cx - hl, cy - hw],
                [cx - hl, cy + hw],
            ]
        )
        return self._polyline(target, self._to_px(surf, corners), color, width, lo, hi, dash=(6.0, 4.0))

    @staticmethod
    def _constraint_rows(constraints: np.ndarray | None) -> list[tuple[int, np.ndarray]]:
        """``(k, row)`` of the finite constraint rows with a drawable boundary; the first is the active one."""
        if constraints is None:
            return []
        return [
            (k, row)
            for k, row in enumerate(constraints)
            # all-zero (or q_t-only) rows constrain nothing drawable
            if np.all(np.isfinite(row)) and (row[0] != 0.0 or row[1] != 0.0)
        ]

    def _local_boundary(
        self, surf: WorldSurface, row: np.ndarray, plan: np.ndarray, k: int
    ) -> tuple[list[float], list[float]] | None:
        """Pixel end points of row k's boundary near the plan's point k (about one step long)."""
        s_k, d_k = plan[k]
        if not (math.isfinite(s_k) and math.isfinite(d_k)):
            return None
        half = 4.0
        if k > 0 and np.all(np.isfinite(plan[k - 1])):
            half = max(abs(s_k - plan[k - 1][0]) / 2.0, 1.0)
        q_y, q_x, q_t = row
        if abs(q_y) * half >= abs(q_x) * 0.05:  # not (nearly) vertical: d as a function of s
            ends = np.array([[s, -(q_x * s + q_t) / q_y] for s in (s_k - half, s_k + half)])
        else:
            s_b = -q_t / q_x
            ends = np.array([[s_b, d_k - 2.0], [s_b, d_k + 2.0]])
        (x0, y0), (x1, y1) = self._to_px(surf, ends).tolist()
        if not all(math.isfinite(z) for z in (x0, y0, x1, y1)):
            return None
        span = _clip_params(x0, y0, x1 - x0, y1 - y0, (-20.0, -20.0), (self.width + 20.0, self.height + 20.0))
        if span is None:
            return None
        t0, t1 = span
        return [x0 + t0 * (x1 - x0), y0 + t0 * (y1 - y0)], [x0 + t1 * (x1 - x0), y0 + t1 * (y1 - y0)]

    def _view_corners(self, surf: WorldSurface) -> np.ndarray:
        """The visible window's corners in world ``(s, d)``, counter-clockwise on screen."""
        s0 = surf.origin[0]
        s1 = s0 + self.width / surf.scaling
        d_top = self._half_width - surf.origin[1]
        d_bot = d_top - self.height / surf.scaling
        return np.array([[s0, d_top], [s0, d_bot], [s1, d_bot], [s1, d_top]])

    @staticmethod
    def _hatch(surf: pygame.Surface, row: np.ndarray, seg: tuple[list[float], list[float]]) -> None:
        """Short slanted ticks on the forbidden side of a constraint line (a "wall" symbol)."""
        a, b = np.asarray(seg[0]), np.asarray(seg[1])
        length = float(np.hypot(*(b - a)))
        if length < 1.0:
            return
        u = (b - a) / length
        # Gradient of q_y*d + q_x*s + q_t in pixels: col grows with s, row grows with -d.
        n = np.array([row[1], -row[0]], dtype=np.float64)
        n /= np.hypot(*n)
        tick = 6.0 * (n + 0.6 * u)
        for dist in np.arange(6.0, length, 14.0):
            p = a + u * dist
            pygame.draw.line(surf, CONSTRAINT_COLOR, p, p + tick, 1)

    def _halfplane_boundary(
        self, surf: WorldSurface, row: np.ndarray
    ) -> tuple[list[float], list[float]] | None:
        """Pixel end points of the line ``q_y*d + q_x*s + q_t = 0`` across the view."""
        q_y, q_x, q_t = row
        corners = self._view_corners(surf)
        f = q_y * corners[:, 1] + q_x * corners[:, 0] + q_t
        pts = []
        for i in range(4):
            j = (i + 1) % 4
            if (f[i] > 0) != (f[j] > 0):
                t = f[i] / (f[i] - f[j])
                pts.append(corners[i] + t * (corners[j] - corners[i]))
        if len(pts) < 2:
            return None
        px = self._to_px(surf, np.array(pts[:2]))
        return px[0].tolist(), px[1].tolist()

    def _draw_offscreen_marker(self, surf: WorldSurface, x: float, y: float) -> None:
        """A small red arrow at the frame edge when the TV is out of view, so the viewer knows where it is."""
        col, row = self._to_px(surf, np.array([x, y]))
        if not (math.isfinite(col) and math.isfinite(row)):
            return
        row = min(max(row, 6.0), self.height - 6.0)
        if col > self.width:
            tip = self.width - 2.0
            pygame.draw.polygon(surf, TV_COLOR, [(tip, row), (tip - 10, row - 6), (tip - 10, row + 6)])
        elif col < 0:
            pygame.draw.polygon(surf, TV_COLOR, [(2.0, row), (12.0, row - 6), (12.0, row + 6)])

    def _draw_hud(
        self, surf: WorldSurface, step: int, v_ev: float, v_tv: float, gap: float, label: str | None
    ) -> None:
        font = _font(max(12, int(self.height * 0.11)))
        if font is None:  # no SDL_ttf: frames without text rather than a crash
            return
        text = f"step {step}   EV {v_ev:5.1f} m/s   TV {v_tv:5.1f} m/s   gap x-s {gap:6.1f} m"
        if label:
            text += f"   {label}"
        img = font.render(text, True, HUD_TEXT_COLOR)
        bg = pygame.Surface((img.get_width() + 8, img.get_height() + 4), pygame.SRCALPHA)
        bg.fill(HUD_BG_COLOR)
        surf.blit(bg, (2, 2))
        surf.blit(img, (6, 4))
