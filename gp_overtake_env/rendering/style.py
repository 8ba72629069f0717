"""Colours and layout constants of the renderer (plain data: no pygame needed to read them)."""

from __future__ import annotations

Color = tuple[int, ...]
"""RGB or RGBA, 0-255."""

EV_COLOR: Color = (30, 90, 230)
"""The ego vehicle is blue, as in the paper."""
TV_COLOR: Color = (225, 45, 45)
"""The target vehicle is red, as in the paper."""
OPPONENT_COLORS: tuple[Color, ...] = (TV_COLOR, (245, 200, 20), (170, 60, 215), (0, 190, 190))
"""Opponent ``k`` is drawn in ``OPPONENT_COLORS[k]``: 0 is :data:`TV_COLOR`, then amber, purple and
teal (far from the EV's blue, the road's grey, the grass and each other)."""
MAX_OPPONENTS = len(OPPONENT_COLORS)
"""The renderer draws 1 to 4 opponents."""
ROAD_COLOR: Color = (100, 100, 100)
"""The road surface (highway-env's ``WorldSurface.GREY``)."""
GRASS_COLOR: Color = (86, 150, 70)
PLAN_COLOR: Color = (20, 50, 190)
TV_MEAN_COLOR: Color = (190, 0, 0)
TV_SAMPLE_COLOR: Color = (255, 70, 70, 70)
BAND_COLOR: Color = (235, 235, 235, 120)
CONSTRAINT_COLOR: Color = (255, 150, 0)
RECT_COLOR: Color = (210, 0, 0)
HUD_TEXT_COLOR: Color = (255, 255, 255)
HUD_BG_COLOR: Color = (0, 0, 0, 140)
GHOST_OUTLINE: Color = (60, 60, 60)
"""Outline and tyre colour of the fading past boxes (their alpha is set per box)."""

RENDER_MODES = ("rgb_array", "human")
ROAD_FRACTION = 0.6
"""Default scaling: the road fills 60 % of the frame height, the verges the rest."""
LANE_START = -1.0e5
"""Lanes must cover every ``s`` an episode reaches (stripes are clipped to the lane)."""
LANE_LENGTH = 1.0e7
VIEW_MARGIN = 20.0
"""Overlay drawing is clipped to the frame grown by this many pixels on each side."""
