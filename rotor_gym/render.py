"""pygame renderer of ``RotorFriction-v0``: the two discs with angle marks, the twisted
string between them, and traces of the disc speeds and the voltage."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotor_gym.extras import requires_extra

__all__ = ["RotorRenderer"]

_W, _H = 640, 400
_TRACE_SECONDS = 6.0
_BG = (250, 250, 247)
_UPPER = (70, 110, 170)
_LOWER = (176, 124, 64)
_STRING = (90, 90, 90)
_REF = (40, 160, 80)
_STUCK = (200, 50, 50)


class RotorRenderer:
    """Draws one frame per call; keeps a short history for the speed traces."""

    def __init__(self, render_mode: str, fps: int = 50) -> None:
        with requires_extra("rendering RotorFriction-v0"):
            import pygame
        if render_mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self._pg = pygame
        self.render_mode = render_mode
        self.fps = fps
        pygame.font.init()  # not pygame.init(): no audio device is needed
        if render_mode == "human":
            pygame.display.init()
            self.window: Any = pygame.display.set_mode((_W, _H))
            pygame.display.set_caption("RotorFriction-v0")
            self.clock: Any = pygame.time.Clock()
        else:
            self.window = None
            self.clock = None
        self.font = pygame.font.Font(None, 20)

    def draw(
        self,
        *,
        theta_u: float,
        theta_l: float,
        state: tuple[float, float, float],
        u: float,
        u_max: float,
        omega_ref: float,
        t: float,
        history: Sequence[tuple[float, float, float, float]],
    ) -> NDArray[np.uint8] | None:
        """One frame; ``history`` holds recent ``(t, x2, x3, u)`` samples for the traces."""
        pg = self._pg
        x1, x2, x3 = state
        surf = pg.Surface((_W, _H))
        surf.fill(_BG)

        # --- discs (top view) and the string between them (side view, twist as a helix)
        cx, r = 130, 62
        cu, cl = (cx, 95), (cx, 305)
        n_wave = 2.0 + 0.6 * abs(x1)  # more windings as the string twists further
        pts = []
        for i in range(61):
            s = i / 60.0
            y = cu[1] + r * 0.45 + s * (cl[1] - cu[1] - r * 0.9)
            x = cx + 10.0 * math.sin(2.0 * math.pi * n_wave * s + theta_l)
            pts.append((x, y))
        pg.draw.lines(surf, _STRING, False, pts, 2)
        for (px, py), th, col, name in (
            (cu, theta_u, _UPPER, "upper"),
            (cl, theta_l, _LOWER, "lower"),
        ):
            pg.draw.circle(surf, col, (px, py), r)
            pg.draw.circle(surf, (30, 30, 30), (px, py), r, 2)
            ex = px + 0.9 * r * math.cos(th)
            ey = py - 0.9 * r * math.sin(th)
            pg.draw.line(surf, (255, 255, 255), (px, py), (ex, ey), 4)
            surf.blit(self.font.render(name, True, (20, 20, 20)), (px + r + 6, py - 8))
        if x3 == 0.0:
            surf.blit(self.font.render("STICK", True, _STUCK), (cl[0] - 20, cl[1] + r + 8))
        surf.blit(
            self.font.render(f"t = {t:6.2f} s   twist = {x1:+.3f} rad", True, (20, 20, 20)),
            (10, 8),
        )

        # --- traces: x2, x3 and omega_ref (top), u (bottom)
        left, top, width = 270, 30, _W - 290
        h_speed, h_u = 220, 90
        pg.draw.rect(surf, (255, 255, 255), (left, top, width, h_speed))
        pg.draw.rect(surf, (255, 255, 255), (left, top + h_speed + 30, width, h_u))
        hist = [*history, (t, x2, x3, u)] if not history or history[-1][0] != t else list(history)
        t_end = hist[-1][0]
        t0 = t_end - _TRACE_SECONDS
        v_max = max(1.0, abs(omega_ref) * 1.5, *(max(abs(h[1]), abs(h[2])) for h in hist))

        def px_t(tt: float) -> float:
            return left + width * (tt - t0) / _TRACE_SECONDS

        def px_v(v: float) -> float:
            return top + h_speed * (0.5 - 0.5 * v / v_max)

        def px_u(v: float) -> float:
            return top + h_speed + 30 + h_u * (0.5 - 0.5 * v / u_max)

        pg.draw.line(surf, _REF, (left, px_v(omega_ref)), (left + width, px_v(omega_ref)), 1)
        pg.draw.line(surf, (200, 200, 200), (left, px_v(0)), (left + width, px_v(0)), 1)
        vis = [h for h in hist if h[0] >= t0]
        if len(vis) >= 2:
            pg.draw.lines(surf, _UPPER, False, [(px_t(h[0]), px_v(h[1])) for h in vis], 2)
            pg.draw.lines(surf, _LOWER, False, [(px_t(h[0]), px_v(h[2])) for h in vis], 2)
            pg.draw.lines(surf, (60, 60, 60), False, [(px_t(h[0]), px_u(h[3])) for h in vis], 2)
        surf.blit(
            self.font.render("speeds x2 (blue), x3 (brown), ref (green)", True, (20, 20, 20)),
            (left, top - 18),
        )
        surf.blit(
            self.font.render(f"voltage u (+-{u_max:g} V)", True, (20, 20, 20)),
            (left, top + h_speed + 12),
        )

        if self.render_mode == "human":
            assert self.window is not None
            self.window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.update()
            self.clock.tick(self.fps)
            return None
        return np.ascontiguousarray(np.transpose(pg.surfarray.pixels3d(surf), (1, 0, 2)))

    def close(self) -> None:
        if self.window is not None:
            self._pg.display.quit()
            self.window = None
