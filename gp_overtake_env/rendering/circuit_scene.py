"""The scene on a circuit: a curved road drawn with highway-env's lanes, a camera following the EV.

The road is cut into pieces of :data:`~.circuit_road.PIECE_LENGTH` (150) metres of centre
line; each piece is a highway-env ``PolyLane`` through the centre line with the left and right
edges as its boundaries (sampled every 1-10 m, densest where an edge bends; see
:mod:`.circuit_road`), built the first time it comes into view and kept. A frame draws only the pieces whose bounding box reaches the view: their road surface
(a filled polygon between the edges), the start/finish line, then the white edges with
``LaneGraphics.display``. Cars are highway-env ``VehicleGraphics`` on proxies, as on the
straight road, at their world poses.

Coordinates: the track's world frame ``(X, Y)`` (metres, ``Y`` up, headings ``ψ``
counter-clockwise from ``+X``); Frenet ``(s, d)`` converts with ``track.to_world``. The lanes and
proxies hold world coordinates; the surface's ``pos2pix`` does the camera: translate so the
EV sits at ``(ev_fraction · width, height / 2)``, rotate by the camera angle, flip ``Y`` (pygame
rows grow downwards), scale. The camera angle is the track heading at the EV's ``s``
("heading-up": driving goes left to right, the driver's left is up, as on the straight road;
it follows the centre line, not the car, so it does not swing when the car yaws) or 0
(``north_up=True``: world north up, the EV in the frame centre).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pygame
from highway_env.road.graphics import LaneGraphics
from highway_env.vehicle.graphics import VehicleGraphics
from highway_env.vehicle.kinematics import Vehicle

from gp_overtake_env import tracks
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.rendering.circuit_road import CameraSurface, FrenetMap, TrackGeometry
from gp_overtake_env.rendering.hud import draw_hud
from gp_overtake_env.rendering.scene import _GhostGraphics, _GhostVehicle, _proxy, _tobytes
from gp_overtake_env.rendering.states import History, TVState, entry_opponents, opponent_traces
from gp_overtake_env.rendering.style import (
    EV_COLOR,
    GHOST_OUTLINE,
    GRASS_COLOR,
    OPPONENT_COLORS,
    ROAD_COLOR,
    TV_COLOR,
    Color,
)

VIEW_LENGTH = 150.0
"""Default zoom: the frame's width spans this many metres (4.8 px/m at 720 px)."""
START_LINE_COLOR = (245, 245, 245)

Pose = tuple[float, float, float]
"""World ``(X, Y, ψ)``."""


class CircuitScene:
    """One frame on a circuit: camera, road pieces, cars and their past boxes (see the module doc).

    Same drawing interface as :class:`~gp_overtake_env.rendering.scene.Scene`, except that
    :meth:`to_px` takes WORLD ``(X, Y)`` points (the overlay painter converts Frenet points
    with :meth:`frenet_to_world` first) and :meth:`world_to_pixel` takes Frenet ``(s, d)``.
    ``user_scaling`` is pixels per metre (``None``: the width spans :data:`VIEW_LENGTH` m).
    """

    def __init__(
        self, width: int, height: int, user_scaling: float | None, ev_fraction: float, north_up: bool = False
    ) -> None:
        self.width, self.height = width, height
        self.user_scaling = user_scaling
        self.north_up = north_up
        self.anchor = (0.5 * width, 0.5 * height) if north_up else (ev_fraction * width, 0.5 * height)
        self.surface = CameraSurface((width, height))
        self.surface.scaling = user_scaling or width / VIEW_LENGTH
        self._track_name: str | None = None
        self.geometry: TrackGeometry | None = None
        self._ev, self._ghost = _proxy(EV_COLOR), _proxy(EV_COLOR, _GhostVehicle)
        self._tvs = [_proxy(color) for color in OPPONENT_COLORS]  # opponent k in OPPONENT_COLORS[k]
        self._s_cam = 0.0

    @property
    def track(self) -> tracks.Track:
        """The track drawn (after :meth:`configure`)."""
        if self.geometry is None:
            raise RuntimeError("CircuitScene.configure() has not been called")
        return self.geometry.track

    @property
    def scaling(self) -> float:
        """Pixels per metre."""
        return float(self.surface.scaling)

    @property
    def _map(self) -> FrenetMap:
        assert self.geometry is not None
        return self.geometry.map

    # --- camera -------------------------------------------------------------------------
    def configure(self, config: OvertakeConfig) -> None:
        """Track (loaded and cut into pieces only when ``config.track`` changes), zoom and car sizes."""
        if config.track != self._track_name or self.geometry is None:
            self.geometry = TrackGeometry(tracks.load(config.track))
            self._track_name = config.track
        self.surface.scaling = self.user_scaling or self.width / VIEW_LENGTH
        for proxy in (self._ev, self._ghost, *self._tvs):
            proxy.LENGTH, proxy.WIDTH = float(config.veh_length), float(config.veh_width)

    def follow(self, ev_state: Sequence[float]) -> None:
        """Centre the camera on the EV (at the anchor pixel); heading-up turns it with the track at ``s``."""
        s, d = float(ev_state[0]), float(ev_state[1])
        if not (math.isfinite(s) and math.isfinite(d)):
            s, d = self._s_cam, 0.0
        self._s_cam = s
        x, y, psi = (float(z) for z in self._map(s, d))
        angle = 0.0 if self.north_up else psi
        self.surface.set_camera((x, y), self.anchor, angle, self.surface.scaling)

    def frenet_to_world(self, pts: np.ndarray) -> np.ndarray:
        """Frenet ``(..., 2)`` ``(s, d)`` to world ``(..., 2)``; rows with a non-finite value give NaN."""
        pts = np.asarray(pts, dtype=np.float64)
        out = np.full(pts.shape, np.nan)
        ok = np.all(np.isfinite(pts), axis=-1)
        if np.any(ok):
            x, y, _ = self._map(pts[ok][:, 0], pts[ok][:, 1])
            out[ok] = np.column_stack([x, y])
        return out

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` ``(X, Y)`` to float pixels ``(..., 2)`` ``(col, row)``."""
        return self.surface.to_px(xy)

    def world_to_pixel(self, s: object, d: object) -> np.ndarray:
        """Pixel coordinates ``(col, row)`` of Frenet points ``(s, d)`` (float, broadcast)."""
        s_arr, d_arr = np.broadcast_arrays(np.asarray(s, dtype=np.float64), np.asarray(d, dtype=np.float64))
        return self.to_px(self.frenet_to_world(np.stack([s_arr, d_arr], axis=-1)))

    def view_radius(self) -> float:
        """Distance [m] from the anchor (the EV) to the farthest frame corner."""
        ax, ay = self.anchor
        return math.hypot(max(ax, self.width - ax), max(ay, self.height - ay)) / self.scaling

    def view_corners(self) -> np.ndarray:
        """A Frenet ``(s, d)`` box that covers the view, counter-clockwise like ``Scene.view_corners``:
        ``s`` within the view radius of the camera's ``s``, ``d`` across the road plus 10 m."""
        w_left, w_right = self.track.widths_at(self._s_cam)
        r = self.view_radius()
        s0, s1 = self._s_cam - r, self._s_cam + r
        d_top, d_bot = w_left + 10.0, -(w_right + 10.0)
        return np.array([[s0, d_top], [s0, d_bot], [s1, d_bot], [s1, d_top]])

    # --- road ---------------------------------------------------------------------------
    def draw_road(self) -> None:
        """Grass, then the visible pieces' road surface, the start/finish line and highway-env's edges."""
        geo = self.geometry
        assert geo is not None
        surf = self.surface
        surf.fill(GRASS_COLOR)
        centre = surf.to_world(np.array([0.5 * self.width, 0.5 * self.height]))
        radius = 0.5 * math.hypot(self.width, self.height) / self.scaling + 1.0
        visible = geo.visible(centre, radius)
        for k in visible:
            sl = geo.piece(k)
            poly = np.concatenate([self.to_px(geo.left[sl]), self.to_px(geo.right[sl])[::-1]])
            pygame.draw.polygon(surf, ROAD_COLOR, poly.tolist())
        a, b = self.to_px(geo.start_line)
        if min(a[0], b[0]) < self.width and max(a[0], b[0]) > 0 and min(a[1], b[1]) < self.height:
            pygame.draw.line(surf, START_LINE_COLOR, a.tolist(), b.tolist(), max(2, surf.pix(1.0)))
        for k in visible:
            LaneGraphics.display(geo.lane(k), surf)

    # --- vehicles -----------------------------------------------------------------------
    def ev_world(self, ev_state: Sequence[float]) -> Pose:
        """World pose of an EV state ``(s, d, phi, v)``."""
        return self._poses(np.array([ev_state], dtype=np.float64), tv=False)[0]

    def tv_world(self, tv_state: Sequence[float]) -> Pose:
        """World pose of a TV state ``(x, vx, y, vy)``; relative heading ``atan2(vy, vx (1 - κ y))``."""
        return self._poses(np.array([tv_state], dtype=np.float64), tv=True)[0]

    def _poses(self, states: np.ndarray, tv: bool) -> list[Pose]:
        """World poses of ``(n, 4)`` EV (``tv=False``) or TV states, vectorised; NaN for bad rows."""
        out = np.full((len(states), 3), np.nan)
        ok = np.all(np.isfinite(states), axis=1)
        if np.any(ok):
            st = states[ok]
            if tv:
                along = st[:, 1] * (1.0 - np.asarray(self.track.curvature(st[:, 0])) * st[:, 2])
                phi = np.where(np.abs(along) > 1e-3, np.arctan2(st[:, 3], along), 0.0)
                s, d = st[:, 0], st[:, 2]
            else:
                s, d, phi = st[:, 0], st[:, 1], st[:, 2]
            out[ok] = np.column_stack(self._map(s, d, phi))
        return [(float(a), float(b), float(c)) for a, b, c in out.tolist()]

    def _place(self, proxy: Vehicle, pose: Pose) -> None:
        proxy.position = np.array([pose[0], pose[1]])
        proxy.heading = self.surface.angle - pose[2]  # the sprite's clockwise angle on screen

    def draw_cars(
        self, ev_state: Sequence[float], tv: Sequence[float] | Sequence[Sequence[float]], offscreen: bool
    ) -> None:
        """Every car at its current world pose, the opponents in order, the EV on top.

        ``tv`` is one TV state or a sequence of 1 to 4 (each drawn in its ``OPPONENT_COLORS``).
        """
        cars = [
            (proxy, self.tv_world(state))
            for proxy, state in zip(self._tvs, entry_opponents(tv), strict=False)
        ]
        cars.append((self._ev, self.ev_world(ev_state)))
        for proxy, pose in cars:
            if all(math.isfinite(z) for z in pose):
                self._place(proxy, pose)
                VehicleGraphics.display(proxy, self.surface, offscreen=offscreen)

    def draw_history(self, history: History, offscreen: bool) -> None:
        """Past boxes of every car, older ones fainter (as on the straight road); the last entry is skipped."""
        history = list(history)
        traces = opponent_traces(history)  # checks every entry, even when none is drawn
        n = len(history) - 1
        if n <= 0:
            return
        ghost = self._ghost
        min_gap = 0.5 * ghost.LENGTH
        cars: list[tuple[np.ndarray, Color, bool]] = [
            (trace, color, True) for trace, color in zip(traces, OPPONENT_COLORS, strict=False)
        ]
        cars.append((np.array([entry[0] for entry in history], dtype=np.float64), EV_COLOR, False))
        for states, color, is_tv in cars:
            poses = self._poses(states, tv=is_tv)  # one to_world call for the whole history
            last = poses[-1]
            for idx in range(n - 1, -1, -1):
                pose = poses[idx]
                if not all(math.isfinite(z) for z in pose):
                    continue
                if math.hypot(pose[0] - last[0], pose[1] - last[1]) < min_gap:
                    continue
                last = pose
                alpha = int(25 + 75 * (idx + 1) / n)
                ghost.color = (*color[:3], alpha)
                _GhostGraphics.BLACK = (*GHOST_OUTLINE, alpha)
                self._place(ghost, pose)
                _GhostGraphics.display(ghost, self.surface, offscreen=offscreen)

    def draw_offscreen_marker(self, tv_state: Sequence[float], color: Color = TV_COLOR) -> None:
        """A small arrow (in the opponent's ``color``) at the frame edge, pointing at a TV out of view."""
        x, y, _ = self.tv_world(tv_state)
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        col, row = self.surface.to_px_scalar(x, y)
        if 0.0 <= col <= self.width and 0.0 <= row <= self.height:
            return
        ax, ay = self.anchor
        ux, uy = col - ax, row - ay
        norm = math.hypot(ux, uy)
        ux, uy = ux / norm, uy / norm
        # Where the ray from the anchor leaves the frame (6 px inside).
        t = min(
            ((self.width - 6.0 - ax) / ux if ux > 0 else (6.0 - ax) / ux) if ux != 0 else math.inf,
            ((self.height - 6.0 - ay) / uy if uy > 0 else (6.0 - ay) / uy) if uy != 0 else math.inf,
        )
        tx, ty = ax + t * ux, ay + t * uy
        px, py = -uy, ux
        pts = [
            (tx, ty),
            (tx - 10 * ux + 6 * px, ty - 10 * uy + 6 * py),
            (tx - 10 * ux - 6 * px, ty - 10 * uy - 6 * py),
        ]
        pygame.draw.polygon(self.surface, color, pts)

    def draw_offscreen_markers(self, tvs: Sequence[TVState]) -> None:
        """:meth:`draw_offscreen_marker` for every opponent, each in its colour."""
        for tv_state, color in zip(tvs, OPPONENT_COLORS, strict=False):
            self.draw_offscreen_marker(tv_state, color)

    def draw_hud(self, text: str) -> None:
        """One line of text in the top-left corner, sized as on a frame at most 160 px tall."""
        draw_hud(self.surface.subsurface((0, 0, self.width, min(self.height, 160))), text)

    # --- output -------------------------------------------------------------------------
    def rgb_array(self) -> np.ndarray:
        """The frame as an ``(H, W, 3)`` uint8 array (a copy)."""
        buf = _tobytes(self.surface, "RGB")
        return np.frombuffer(buf, dtype=np.uint8).reshape(self.height, self.width, 3).copy()
