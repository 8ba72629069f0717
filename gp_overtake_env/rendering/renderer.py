"""The :class:`Renderer`: one env's frames, from its states, history and an agent's overlay.

The env builds one lazily on the first ``render()`` call::

    renderer = Renderer("rgb_array")            # or "human" (a pygame window)
    frame = renderer.render(config=cfg, ev_state=(s, d, phi, v), tv_state=(x, vx, y, vy),
                            history=[(ev_state, tv_state), ...], overlay=None, step=0)
    # several opponents (1 to 4), each drawn in its colour of style.OPPONENT_COLORS:
    frame = renderer.render(config=cfg, ev_state=ev, tv_states=[tv_0, tv_1, tv_2],
                            history=[(ev_state, (tv_0, tv_1, tv_2)), ...])
    renderer.close()

This module imports neither pygame nor highway-env itself: they are imported when the first
renderer is made (see :func:`load_backend`). ``rgb_array`` draws on an offscreen surface and
never initialises pygame's display, so it needs no display and no ``SDL_VIDEODRIVER``;
``human`` opens a window and needs a display (headless, e.g. in tests, set
``SDL_VIDEODRIVER=offscreen`` or ``dummy`` yourself).

On a circuit (``config.on_circuit``) the frame is drawn by
:class:`~gp_overtake_env.rendering.circuit_scene.CircuitScene` (made at the first circuit
frame) and the overlay is converted from Frenet ``(s, d)`` to world coordinates; the straight
road's :class:`~gp_overtake_env.rendering.scene.Scene` and its frames are unchanged.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import sys
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.overlay import Overlay
from gp_overtake_env.rendering.states import History, TVState, hud_text, opponent_states
from gp_overtake_env.rendering.style import RENDER_MODES

if TYPE_CHECKING:
    from gp_overtake_env.rendering.circuit_scene import CircuitScene
    from gp_overtake_env.rendering.overlay_draw import OverlayPainter
    from gp_overtake_env.rendering.scene import Scene
    from gp_overtake_env.rendering.window import Window

__all__ = ["INSTALL_HINT", "Renderer", "live_renderer_count", "load_backend", "require_render_extra"]

INSTALL_HINT = "rendering Overtake-v0 needs pygame and highway-env: pip install 'gp-overtake[render]'"
_BACKEND_MODULES = ("pygame", "highway_env")
STRAIGHT_SIZE = (1200, 160)
"""Default ``(width, height)`` on the straight road: a long, flat strip."""
CIRCUIT_SIZE = (720, 360)
"""Default ``(width, height)`` on a circuit: corners need height."""

# Many renderers may live at once (vector envs, two envs side by side): counted so that closing
# one never breaks another, and for tests.
_LIVE_RENDERERS = 0
_LIVE_WINDOWS = 0


def require_render_extra() -> None:
    """Raise ``ImportError`` (with the pip command) unless pygame and highway-env are installed.

    Only looks them up: nothing is imported.
    """
    missing = [name for name in _BACKEND_MODULES if _find_spec(name) is None]
    if missing:
        raise ImportError(f"{INSTALL_HINT} (missing: {', '.join(missing)})")


def _find_spec(name: str) -> object | None:
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError):  # a broken or half-imported package
        return None


def load_backend() -> None:
    """Import pygame and highway-env, quietly; ``ImportError`` with the pip command if that fails.

    ``PYGAME_HIDE_SUPPORT_PROMPT=1`` is set (unless already set) right before pygame's first
    import, which is the only time pygame reads it: it silences pygame's greeting on stdout.
    (Gymnasium and highway-env set it too, on their own import.)
    """
    if sys.modules.get("pygame") is None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import highway_env.road.graphics  # noqa: F401
        import pygame  # noqa: F401
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc


def live_renderer_count() -> tuple[int, int]:
    """``(open renderers, open human windows)`` in this process (for tests and debugging)."""
    return _LIVE_RENDERERS, _LIVE_WINDOWS


def _check_size(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 16:
        raise ValueError(f"{name} must be an integer >= 16 pixels, got {value!r}")
    return int(value)


class Renderer:
    """Draws one env's frames (``rgb_array``: offscreen, returns ``(H, W, 3)`` uint8; ``human``: a window).

    ``width``/``height`` are the frame size in pixels; ``scaling`` is pixels per metre
    (default: the road fills 60 % of the height, the rest is verge); ``ev_fraction`` is where
    the EV sits across the width (the camera follows it, the TV ahead stays in view).
    The default 1200x160 px at 8 px/m shows 150 m of road: the paper's 80 m start gap and
    most of a 2 s prediction horizon at 60 m/s fit in one frame.

    On a circuit the frame is :data:`CIRCUIT_SIZE` (720x360) unless ``width`` or ``height`` is
    given (then both roads use ``width x height``), at 4.8 px/m by default (150 m across); the
    camera is heading-up (the track's direction at the EV points right, the EV at
    ``ev_fraction`` of the width), or north-up with ``north_up=True`` (the EV in the centre).
    ``width``/``height`` keep the straight road's size.
    """

    def __init__(
        self,
        render_mode: str = "rgb_array",
        width: int | None = None,
        height: int | None = None,
        scaling: float | None = None,
        ev_fraction: float = 0.25,
        show_hud: bool = True,
        north_up: bool = False,
    ) -> None:
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        sized = width is not None or height is not None
        self.width = _check_size("width", STRAIGHT_SIZE[0] if width is None else width)
        self.height = _check_size("height", STRAIGHT_SIZE[1] if height is None else height)
        self.circuit_size = (self.width, self.height) if sized else CIRCUIT_SIZE
        self.north_up = bool(north_up)
        if scaling is not None and not (math.isfinite(scaling) and scaling > 0):
            raise ValueError(f"scaling must be a positive number of pixels per metre, got {scaling!r}")
        if not 0.0 <= ev_fraction <= 1.0:
            raise ValueError(f"ev_fraction must be in [0, 1], got {ev_fraction!r}")
        self.render_mode = render_mode
        self.user_scaling = None if scaling is None else float(scaling)
        self.ev_fraction = float(ev_fraction)
        self.show_hud = show_hud
        self._scene: Scene | None = None
        self._painter: OverlayPainter | None = None
        self._circuit: CircuitScene | None = None
        self._circuit_painter: OverlayPainter | None = None
        self._last: Scene | CircuitScene | None = None  # the scene of the last frame
        self._window: Window | None = None
        self._window_size = (self.width, self.height)
        self._open_resources()

    # --- lifecycle ----------------------------------------------------------------------
    def _open_resources(self) -> Scene:
        global _LIVE_RENDERERS, _LIVE_WINDOWS
        load_backend()
        from gp_overtake_env.rendering.overlay_draw import OverlayPainter
        from gp_overtake_env.rendering.scene import Scene
        from gp_overtake_env.rendering.window import Window

        if self.render_mode == "human":
            self._window = Window((self.width, self.height))
            self._window_size = (self.width, self.height)
            _LIVE_WINDOWS += 1
        # The frame is a plain offscreen surface in both modes; "human" blits it to the window.
        scene = self._scene = Scene(self.width, self.height, self.user_scaling, self.ev_fraction)
        self._painter = OverlayPainter(scene)
        self._last = scene
        _LIVE_RENDERERS += 1
        return scene

    def _open_circuit(self) -> CircuitScene:
        """The circuit scene and its painter (made at the first circuit frame)."""
        if self._circuit is None:
            from gp_overtake_env.rendering.circuit_scene import CircuitScene
            from gp_overtake_env.rendering.overlay_draw import OverlayPainter

            width, height = self.circuit_size
            self._circuit = CircuitScene(width, height, self.user_scaling, self.ev_fraction, self.north_up)
            self._circuit_painter = OverlayPainter(self._circuit, to_world=self._circuit.frenet_to_world)
        return self._circuit

    def _show(self, surface: object, size: tuple[int, int], fps: int) -> None:
        """Show a frame in the window, remade when the frame size changes (straight <-> circuit)."""
        from gp_overtake_env.rendering.window import Window

        assert self._window is not None
        if self._window_size != size:
            self._window.close(quit_display=False)
            self._window = Window(size)
        self._window_size = size
        self._window.show(surface, fps=fps)  # type: ignore[arg-type]

    def close(self) -> None:
        """Release this renderer's surfaces (and the display with the last window). Idempotent."""
        global _LIVE_RENDERERS, _LIVE_WINDOWS
        if self._scene is None:
            return
        self._scene = self._painter = None
        self._circuit = self._circuit_painter = None
        self._last = None
        _LIVE_RENDERERS = max(_LIVE_RENDERERS - 1, 0)
        if self._window is not None:
            _LIVE_WINDOWS = max(_LIVE_WINDOWS - 1, 0)
            # Only the last window closes the display: other human renderers still draw to it.
            self._window.close(quit_display=_LIVE_WINDOWS == 0)
            self._window = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: pygame may already be gone
            self.close()

    @property
    def closed(self) -> bool:
        return self._scene is None

    # --- geometry -----------------------------------------------------------------------
    @property
    def scaling(self) -> float:
        """Pixels per metre of the last frame."""
        return self._last.scaling if self._last is not None else float("nan")

    def world_to_pixel(self, s: ArrayLike, d: ArrayLike) -> np.ndarray:
        """Pixel coordinates ``(col, row)`` of points ``(s, d)`` in the last frame (float).

        On a circuit ``(s, d)`` are Frenet coordinates (converted with the track's ``to_world``).
        """
        if self._last is None:
            raise RuntimeError("renderer is closed")
        return self._last.world_to_pixel(s, d)

    # --- drawing ------------------------------------------------------------------------
    def render(
        self,
        *,
        config: OvertakeConfig,
        ev_state: Sequence[float],
        tv_state: Sequence[float] | None = None,
        tv_states: Sequence[Sequence[float]] | None = None,
        history: History = (),
        overlay: Overlay | Mapping[str, object] | None = None,
        step: int = 0,
    ) -> np.ndarray | None:
        """Draw one frame; ``rgb_array`` returns it as ``(H, W, 3)`` uint8, ``human`` shows it and returns None.

        The opponents are ``tv_state`` (one ``(x, vx, y, vy)``) or ``tv_states`` (1 to 4 of them,
        opponent ``k`` drawn in ``OPPONENT_COLORS[k]``): exactly one of the two, else ``ValueError``.
        ``history`` holds ``(ev_state, tv)`` per step, ``tv`` one TV state or a sequence of them.
        """
        tvs = opponent_states(tv_state, tv_states)
        # Rendering after close() reopens, like a fresh renderer.
        scene = self._scene if self._scene is not None else self._open_resources()
        assert self._painter is not None  # opened with the scene
        overlay = Overlay.coerce(overlay)
        if config.on_circuit:
            return self._render_circuit(config, ev_state, tvs, history, overlay, step)
        self._last = scene
        s, _, _, v = (float(z) for z in ev_state)
        offscreen = self._window is None  # convert_alpha needs a display mode

        scene.configure(config)
        scene.follow(s)
        scene.draw_road()
        scene.draw_history(history, offscreen)
        if overlay is not None:
            self._painter.draw(overlay)
        scene.draw_cars(ev_state, tvs, offscreen)
        scene.draw_offscreen_markers(tvs)
        if self.show_hud:
            scene.draw_hud(hud_text(step, v, s, tvs, overlay.label if overlay is not None else None))

        if self._window is not None:
            self._show(scene.surface, (self.width, self.height), max(1, round(1.0 / float(config.dt))))
            return None
        return scene.rgb_array()

    def _render_circuit(
        self,
        config: OvertakeConfig,
        ev_state: Sequence[float],
        tvs: Sequence[TVState],
        history: History,
        overlay: Overlay | None,
        step: int,
    ) -> np.ndarray | None:
        """:meth:`render` on a circuit: the same layers, drawn by the circuit scene."""
        scene = self._last = self._open_circuit()
        assert self._circuit_painter is not None
        s, _, _, v = (float(z) for z in ev_state)
        offscreen = self._window is None

        scene.configure(config)
        scene.follow(ev_state)
        scene.draw_road()
        scene.draw_history(history, offscreen)
        if overlay is not None:
            self._circuit_painter.draw(overlay)
        scene.draw_cars(ev_state, tvs, offscreen)
        scene.draw_offscreen_markers(tvs)
        if self.show_hud:
            scene.draw_hud(hud_text(step, v, s, tvs, overlay.label if overlay is not None else None))

        if self._window is not None:
            self._show(scene.surface, self.circuit_size, max(1, round(1.0 / float(config.dt))))
            return None
        return scene.rgb_array()
