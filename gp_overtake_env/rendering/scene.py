"""The road and the cars on one offscreen surface, with a camera that follows the EV.

Only highway-env's *drawing* classes are used: ``WorldSurface``, ``LaneGraphics`` on
``StraightLane``\\ s, and ``VehicleGraphics`` on lightweight ``Vehicle`` proxies whose
dynamics are never stepped (they are on no road).

Coordinates: our lateral ``d`` is positive to the LEFT, 0 on the centre line; pygame's y
axis points down. A world point ``(s, d)`` is drawn at highway-env position
``(s, road_width / 2 - d)`` with heading ``-phi``, so with driving going left to right the
driver's left is up on the screen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pygame
from highway_env.road.graphics import LaneGraphics, WorldSurface
from highway_env.road.lane import LineType, StraightLane
from highway_env.vehicle.graphics import VehicleGraphics
from highway_env.vehicle.kinematics import Vehicle
from numpy.typing import ArrayLike

from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.geometry import ev_pose, tv_pose
from gp_overtake_env.rendering.hud import draw_hud
from gp_overtake_env.rendering.states import History, TVState, entry_opponents, opponent_traces
from gp_overtake_env.rendering.style import (
    EV_COLOR,
    GHOST_OUTLINE,
    GRASS_COLOR,
    LANE_LENGTH,
    LANE_START,
    OPPONENT_COLORS,
    ROAD_COLOR,
    ROAD_FRACTION,
    TV_COLOR,
    Color,
)

__all__ = ["History", "Scene"]

_tobytes = getattr(pygame.image, "tobytes", None) or pygame.image.tostring  # pygame < 2.1.3


class _GhostGraphics(VehicleGraphics):
    """``VehicleGraphics`` whose outline and tyres fade with the body (``BLACK`` set per draw)."""

    BLACK: Color = (*GHOST_OUTLINE, 255)


class _GhostVehicle(Vehicle):
    """Proxy for past boxes. Being a subclass, VehicleGraphics skips its tyres: cheaper and calmer."""


def _build_lanes(road_width: float, lanes: int) -> list[StraightLane]:
    """``lanes`` equal straight lanes, highway-env frame (y down, 0 at the left edge)."""
    out = []
    lane_w = road_width / lanes
    for i in range(lanes):
        left = LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED
        right = LineType.CONTINUOUS_LINE if i == lanes - 1 else LineType.NONE
        y = (i + 0.5) * lane_w
        out.append(
            StraightLane(
                [LANE_START, y], [LANE_START + LANE_LENGTH, y], width=lane_w, line_types=(left, right)
            )
        )
    return out


def _proxy(color: Color, cls: type[Vehicle] = Vehicle) -> Vehicle:
    """A Vehicle only as a container for VehicleGraphics (position, heading, size, colour)."""
    proxy = cls(None, [0.0, 0.0], 0.0, 0.0)
    proxy.color = color
    return proxy


class Scene:
    """One frame's world surface: camera, road, cars and their past boxes.

    ``user_scaling`` is pixels per metre (``None``: the road fills 60 % of the height);
    ``ev_fraction`` is where the EV sits across the width.
    """

    def __init__(self, width: int, height: int, user_scaling: float | None, ev_fraction: float) -> None:
        self.width, self.height = width, height
        self.user_scaling = user_scaling
        size = (width, height)
        self.surface = WorldSurface(size, 0, pygame.Surface(size))
        self.surface.centering_position = [ev_fraction, 0.5]  # own list: the class default is shared
        self.half_width = 6.0
        self._road_key: tuple[float, int] | None = None
        self._lanes: list[StraightLane] = []
        self._ev, self._ghost = _proxy(EV_COLOR), _proxy(EV_COLOR, _GhostVehicle)
        self._tvs = [_proxy(color) for color in OPPONENT_COLORS]  # opponent k in OPPONENT_COLORS[k]

    # --- camera -------------------------------------------------------------------------
    @property
    def scaling(self) -> float:
        """Pixels per metre."""
        return float(self.surface.scaling)

    def configure(self, config: OvertakeConfig) -> None:
        """Lanes, scaling and car sizes for ``config`` (the lanes are rebuilt only when they change)."""
        road_width, lanes = float(config.road_width), int(config.lane_count)
        if self._road_key != (road_width, lanes):
            self._lanes = _build_lanes(road_width, lanes)
            self._road_key = (road_width, lanes)
            self.half_width = road_width / 2.0
        self.surface.scaling = self.user_scaling or ROAD_FRACTION * self.height / road_width
        for proxy in (self._ev, self._ghost, *self._tvs):
            proxy.LENGTH, proxy.WIDTH = float(config.veh_length), float(config.veh_width)

    def follow(self, s: float) -> None:
        """Move the camera so that longitudinal position ``s`` sits at ``ev_fraction`` of the width."""
        self.surface.move_display_window_to(np.array([s, self.half_width]))

    def to_px(self, pts: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` (longitudinal, lateral-left) -> float pixels ``(..., 2)`` ``(col, row)``."""
        surf = self.surface
        out = np.empty_like(pts, dtype=np.float64)
        out[..., 0] = (pts[..., 0] - surf.origin[0]) * surf.scaling
        out[..., 1] = (self.half_width - pts[..., 1] - surf.origin[1]) * surf.scaling
        return out

    def world_to_pixel(self, s: ArrayLike, d: ArrayLike) -> np.ndarray:
        """Pixel coordinates ``(col, row)`` of world points ``(s, d)`` (float, broadcast)."""
        s_arr, d_arr = np.asarray(s, dtype=np.float64), np.asarray(d, dtype=np.float64)
        return self.to_px(np.stack(np.broadcast_arrays(s_arr, d_arr), axis=-1))

    def view_corners(self) -> np.ndarray:
        """The visible window's corners in world ``(s, d)``, counter-clockwise on screen."""
        surf = self.surface
        s0 = surf.origin[0]
        s1 = s0 + self.width / surf.scaling
        d_top = self.half_width - surf.origin[1]
        d_bot = d_top - self.height / surf.scaling
        return np.array([[s0, d_top], [s0, d_bot], [s1, d_bot], [s1, d_top]])

    # --- road ---------------------------------------------------------------------------
    def draw_road(self) -> None:
        """Verges, the road surface, then highway-env's lane markings over the visible stretch only."""
        surf = self.surface
        surf.fill(GRASS_COLOR)
        top = surf.pos2pix(surf.origin[0], 0.0)[1]
        bottom = surf.pos2pix(surf.origin[0], 2.0 * self.half_width)[1]
        surf.fill(ROAD_COLOR, pygame.Rect(0, top, self.width, bottom - top))
        # LaneGraphics.display would place ~2x more stripes than visible (it sizes them for any
        # rotation); calling its line painters on the visible window halves the road's cost.
        spacing = LaneGraphics.STRIPE_SPACING
        view = self.width / surf.scaling
        for lane in self._lanes:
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

    # --- vehicles -----------------------------------------------------------------------
    def _place(self, proxy: Vehicle, s: float, d: float, heading_left: float) -> None:
        proxy.position = np.array([s, self.half_width - d])
        proxy.heading = -heading_left

    def draw_cars(
        self, ev_state: Sequence[float], tv: Sequence[float] | Sequence[Sequence[float]], offscreen: bool
    ) -> None:
        """Every car at its current pose, the opponents in order, the EV on top.

        ``tv`` is one TV state or a sequence of 1 to 4 (each drawn in its ``OPPONENT_COLORS``);
        a TV's heading is that of its velocity; a car with a non-finite pose is not drawn.
        """
        cars = [(proxy, tv_pose(state)) for proxy, state in zip(self._tvs, entry_opponents(tv), strict=False)]
        cars.append((self._ev, ev_pose(ev_state)))
        for proxy, pose in cars:
            if all(math.isfinite(z) for z in pose):
                self._place(proxy, *pose)
                VehicleGraphics.display(proxy, self.surface, offscreen=offscreen)

    def draw_history(self, history: History, offscreen: bool) -> None:
        """Past boxes of every car, older ones fainter; the last entry is the current state and skipped.

        Each history entry's TV part is one TV state or a sequence of them (opponent ``k`` in
        ``OPPONENT_COLORS[k]``); the opponents' boxes are drawn first, the EV's over them.
        """
        history = list(history)
        traces = opponent_traces(history)  # checks every entry, even when none is drawn
        n = len(history) - 1
        if n <= 0:
            return
        ghost = self._ghost
        min_gap = 0.5 * ghost.LENGTH  # a slow car's ghosts would pile up into a solid box
        cars: list[tuple[Sequence[Sequence[float]], Color, bool]] = [
            (trace.tolist(), color, True) for trace, color in zip(traces, OPPONENT_COLORS, strict=False)
        ]
        cars.append(([entry[0] for entry in history], EV_COLOR, False))
        for states, color, is_tv in cars:
            pose = tv_pose if is_tv else ev_pose
            last_drawn = pose(states[-1])[:2]
            for idx in range(n - 1, -1, -1):  # newest first, so spacing is measured from the current car
                ps, pd, heading = pose(states[idx])
                if not (math.isfinite(ps) and math.isfinite(pd) and math.isfinite(heading)):
                    continue
                if math.hypot(ps - last_drawn[0], pd - last_drawn[1]) < min_gap:
                    continue
                last_drawn = (ps, pd)
                alpha = int(25 + 75 * (idx + 1) / n)
                ghost.color = (*color[:3], alpha)
                _GhostGraphics.BLACK = (*GHOST_OUTLINE, alpha)
                self._place(ghost, ps, pd, heading)
                _GhostGraphics.display(ghost, self.surface, offscreen=offscreen)

    def draw_offscreen_marker(self, x: float, y: float, color: Color = TV_COLOR) -> None:
        """A small arrow (in the opponent's ``color``) at the frame edge when a TV at ``(x, y)`` is out of view."""
        col, row = self.to_px(np.array([x, y]))
        if not (math.isfinite(col) and math.isfinite(row)):
            return
        row = min(max(row, 6.0), self.height - 6.0)
        if col > self.width:
            tip = self.width - 2.0
            pygame.draw.polygon(self.surface, color, [(tip, row), (tip - 10, row - 6), (tip - 10, row + 6)])
        elif col < 0:
            pygame.draw.polygon(self.surface, color, [(2.0, row), (12.0, row - 6), (12.0, row + 6)])

    def draw_offscreen_markers(self, tvs: Sequence[TVState]) -> None:
        """:meth:`draw_offscreen_marker` for every opponent, each in its colour."""
        for (x, _, y, _), color in zip(tvs, OPPONENT_COLORS, strict=False):
            self.draw_offscreen_marker(x, y, color)

    def draw_hud(self, text: str) -> None:
        """One line of text in the top-left corner."""
        draw_hud(self.surface, text)

    # --- output -------------------------------------------------------------------------
    def rgb_array(self) -> np.ndarray:
        """The frame as an ``(H, W, 3)`` uint8 array (a copy)."""
        buf = _tobytes(self.surface, "RGB")
        return np.frombuffer(buf, dtype=np.uint8).reshape(self.height, self.width, 3).copy()
