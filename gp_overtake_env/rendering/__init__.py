"""Drawing of ``Overtake-v0`` with highway-env's road and vehicle graphics, plus agent overlays.

The optional ``render`` extra: it needs pygame and highway-env (``pip install
'gp-overtake[render]'``); without them importing this package raises ``ImportError`` saying
so. The env imports it only when ``render()`` is first called, and pygame itself is imported
only when the first :class:`Renderer` is made. The overlay data contract,
:class:`~gp_overtake_env.overlay.Overlay`, needs neither.

* :mod:`.renderer` — :class:`Renderer`: frame size, lifecycle, one frame from the states.
* :mod:`.scene` — the world surface, camera, road, cars and their fading past boxes.
* :mod:`.circuit_scene` and :mod:`.circuit_road` — the same on a circuit, and its geometry.
* :mod:`.states` — the opponents' states (one TV or up to four), the history, the HUD line.
* :mod:`.overlay_draw` — the agent's overlay: plan, TV predictions, band, constraints, rectangles.
* :mod:`.hud` and :mod:`.window` — the HUD text, and the ``human`` mode's window.
* :mod:`.style` — colours and layout constants.
"""

from __future__ import annotations

from gp_overtake_env.overlay import Overlay  # re-exported: older code imports it from here
from gp_overtake_env.rendering.renderer import (
    INSTALL_HINT,
    Renderer,
    live_renderer_count,
    require_render_extra,
)
from gp_overtake_env.rendering.style import EV_COLOR, MAX_OPPONENTS, OPPONENT_COLORS, ROAD_COLOR, TV_COLOR

require_render_extra()  # fail on import, with the pip command, rather than at the first frame

__all__ = [
    "EV_COLOR",
    "INSTALL_HINT",
    "MAX_OPPONENTS",
    "OPPONENT_COLORS",
    "ROAD_COLOR",
    "TV_COLOR",
    "Overlay",
    "Renderer",
    "live_renderer_count",
]
