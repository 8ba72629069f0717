"""The head-up display: one line of text in the frame's top-left corner."""

from __future__ import annotations

import pygame

from gp_overtake_env.rendering.style import HUD_BG_COLOR, HUD_TEXT_COLOR

_FONTS: dict[int, pygame.font.Font] = {}
"""Size -> font; cached because creating one per frame costs time."""


def font(size: int) -> pygame.font.Font | None:
    """A cached pygame font, or ``None`` when pygame has no font support."""
    try:
        if not pygame.font.get_init():
            pygame.font.init()
            _FONTS.clear()  # fonts made before a font.quit() are dead
        cached = _FONTS.get(size)
        if cached is None:
            cached = _FONTS[size] = pygame.font.Font(None, size)
        return cached
    except (pygame.error, NotImplementedError, ImportError, AttributeError, OSError):
        return None


def draw_hud(surface: pygame.Surface, text: str) -> None:
    """``text`` in white on a translucent black box; nothing if pygame has no fonts (no SDL_ttf)."""
    f = font(max(12, int(surface.get_height() * 0.11)))
    if f is None:
        return
    img = f.render(text, True, HUD_TEXT_COLOR)
    bg = pygame.Surface((img.get_width() + 8, img.get_height() + 4), pygame.SRCALPHA)
    bg.fill(HUD_BG_COLOR)
    surface.blit(bg, (2, 2))
    surface.blit(img, (6, 4))
