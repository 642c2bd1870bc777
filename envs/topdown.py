"""The picture of ``render_mode="rgb_array"``: a top-down map beside the first-person view.

The map is drawn from the navigable-floor grid (so it works for scanned meshes too): floor the
agent fits on in light grey, floor blocked by furniture in mid grey, walls and outside in dark
grey; revealed exploration cells tinted green, the path in blue from the episode's start (a blue
ring), the agent as a red disc with its heading, the MidNav crate as a brown square and the MidPlan
goal as a green ring. A strip under the map and the view names what is drawn, so the legend
never hides part of the map.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .navgrid import CELL
from .simulator import AGENT_RADIUS
from .tasks import CRATE_SIZE

HEIGHT = 256  # pixels of the map and of the first-person view
LEGEND_HEIGHT = 14  # pixels of the legend's strip below them
AGENT, PATH, CRATE, GOAL, REVEALED = (220, 40, 40, 255), (40, 90, 230, 255), (150, 95, 40, 255), (20, 160, 60, 255), \
    (60, 200, 90, 90)


class TopDownView:
    def __init__(self, sim):
        grid = sim.navgrid
        self.grid = grid
        self.scale = HEIGHT / max(grid.shape)  # pixels per cell
        base = np.full(grid.shape + (3,), 60, np.uint8)
        base[grid.floor] = 130
        base[grid.free] = 215
        image = Image.fromarray(base[::-1]).resize(
            (round(grid.shape[1] * self.scale), round(grid.shape[0] * self.scale)), Image.NEAREST)
        self.base = image

    def _px(self, xy) -> tuple[float, float]:
        x = (xy[0] - self.grid.origin[0]) / CELL * self.scale
        y = (self.grid.shape[0] - (xy[1] - self.grid.origin[1]) / CELL) * self.scale
        return x, y

    def frame(self, pose, path, first_person: np.ndarray, crate=None, goal=None, revealed=None) -> np.ndarray:
        """The map beside the first-person view (both ``HEIGHT`` pixels high), the legend below."""
        image = self.map(pose, path, crate, goal, revealed)
        view = Image.fromarray(first_person).resize((HEIGHT, HEIGHT), Image.NEAREST)
        canvas = Image.new("RGB", (image.width + 4 + HEIGHT, HEIGHT + LEGEND_HEIGHT), (255, 255, 255))
        canvas.paste(image, (0, (HEIGHT - image.height) // 2))
        canvas.paste(view, (image.width + 4, 0))
        marks = [("agent", AGENT), ("start, path", PATH), ("crate", CRATE if crate is not None else None),
                 ("goal", GOAL if goal is not None else None), ("revealed", REVEALED if revealed else None)]
        _legend(ImageDraw.Draw(canvas), [(name, colour) for name, colour in marks if colour is not None])
        return np.asarray(canvas)

    def map(self, pose, path, crate=None, goal=None, revealed=None) -> Image.Image:
        """The top-down map with what the episode has done on it."""
        image = self.base.copy()
        draw = ImageDraw.Draw(image, "RGBA")
        if revealed is not None:
            cells, size = revealed
            for r, c in np.argwhere(cells):
                x0, y0 = self._px(self.grid.origin + np.array([c, r + 1]) * size)
                x1, y1 = self._px(self.grid.origin + np.array([c + 1, r]) * size)
                draw.rectangle([x0, y0, x1, y1], fill=REVEALED)
        if crate is not None:
            (cx, cy), yaw = crate
            h = CRATE_SIZE / 2
            c, s = math.cos(yaw), math.sin(yaw)
            unit_square = ((-1, -1), (1, -1), (1, 1), (-1, 1))
            corners = [(cx + h * (c * a - s * b), cy + h * (s * a + c * b)) for a, b in unit_square]
            draw.polygon([self._px(p) for p in corners], fill=CRATE)
        if goal is not None:
            gx, gy = self._px(goal)
            r = 0.5 / CELL * self.scale
            draw.ellipse([gx - r, gy - r, gx + r, gy + r], outline=GOAL, width=2)
        r = max(2.0, AGENT_RADIUS / CELL * self.scale)
        if len(path) > 0:
            sx, sy = self._px(path[0])
            draw.ellipse([sx - r - 1, sy - r - 1, sx + r + 1, sy + r + 1], outline=PATH, width=2)
        if len(path) > 1:
            draw.line([self._px(p) for p in path], fill=PATH, width=2)
        ax, ay = self._px((pose.x, pose.y))
        draw.ellipse([ax - r, ay - r, ax + r, ay + r], fill=AGENT)
        hx, hy = self._px((pose.x + 0.5 * math.cos(pose.yaw), pose.y + 0.5 * math.sin(pose.yaw)))
        draw.line([(ax, ay), (hx, hy)], fill=AGENT, width=2)
        return image


def _legend(draw: ImageDraw.ImageDraw, entries: list[tuple[str, tuple]]) -> None:
    """A colour swatch and a name per entry, side by side in the strip below the pictures."""
    font = ImageFont.load_default()
    x, y = 3, HEIGHT + 3
    for name, colour in entries:
        draw.rectangle([x, y + 1, x + 7, y + 8], fill=colour[:3])
        draw.text((x + 11, y - 1), name, fill=(20, 20, 20), font=font)
        x += 11 + int(draw.textlength(name, font=font)) + 12
