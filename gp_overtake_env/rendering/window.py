"""The ``human`` render mode's pygame window.

pygame has one display per process, but several human renderers may be open at once: the
renderer counts its windows and the last one to close also closes the display
(``pygame.display.quit``), so closing one env never breaks another. ``pygame.quit()`` is never
called: it would kill the fonts and surfaces of renderers that are still alive.
"""

from __future__ import annotations

import pygame


class Window:
    """A window of ``size`` pixels that shows frames at a given rate. Needs a display (or an SDL video driver)."""

    def __init__(self, size: tuple[int, int], caption: str = "Overtake-v0") -> None:
        pygame.display.init()
        self._screen = pygame.display.set_mode(size)
        pygame.display.set_caption(caption)
        self._clock = pygame.time.Clock()

    def show(self, frame: pygame.Surface, fps: int) -> None:
        """Blit ``frame``, flip, and wait so that frames come at most ``fps`` per second."""
        pygame.event.pump()  # keeps the window responsive; the env owns the control flow
        self._screen.blit(frame, (0, 0))
        pygame.display.flip()
        self._clock.tick(fps)

    def close(self, quit_display: bool) -> None:
        """Forget the window; ``quit_display`` (the last open window) also closes pygame's display."""
        if quit_display and pygame.display.get_init():
            pygame.display.quit()
