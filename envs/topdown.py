"""The picture of ``render_mode="rgb_array"``: a top-down map beside the first-person view.

The map is drawn from the navigable-floor grid (so it works for scanned meshes too): floor the
agent fits on in light grey, floor blocked by furniture in mid grey, walls and outside in dark
grey; revealed exploration cells tinted green, the path in blue, the agent as a red disc with its
heading, the MidNav crate as a brown square and the MidPlan goal as a green ring.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

from .navgrid import CELL
from .simulator import AGENT_RADIUS, CRATE_SIZE

HEIGHT = 256  # pixels of the whole frame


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
        image = self.base.copy()
        draw = ImageDraw.Draw(image, "RGBA")
        if revealed is not None:
            cells, size = revealed
            for r, c in np.argwhere(cells):
                x0, y0 = self._px(self.grid.origin + np.array([c, r + 1]) * size)
                x1, y1 = self._px(self.grid.origin + np.array([c + 1, r]) * size)
                draw.rectangle([x0, y0, x1, y1], fill=(60, 200, 90, 90))
        if crate is not None:
            (cx, cy), yaw = crate
            h = CRATE_SIZE / 2
            c, s = math.cos(yaw), math.sin(yaw)
            unit_square = ((-1, -1), (1, -1), (1, 1), (-1, 1))
            corners = [(cx + h * (c * a - s * b), cy + h * (s * a + c * b)) for a, b in unit_square]
            draw.polygon([self._px(p) for p in corners], fill=(150, 95, 40, 255))
        if goal is not None:
            gx, gy = self._px(goal)
            r = 0.5 / CELL * self.scale
            draw.ellipse([gx - r, gy - r, gx + r, gy + r], outline=(20, 160, 60, 255), width=2)
        if len(path) > 1:
            draw.line([self._px(p) for p in path], fill=(40, 90, 230, 255), width=2)
        ax, ay = self._px((pose.x, pose.y))
        r = max(2.0, AGENT_RADIUS / CELL * self.scale)
        draw.ellipse([ax - r, ay - r, ax + r, ay + r], fill=(220, 40, 40, 255))
        hx, hy = self._px((pose.x + 0.5 * math.cos(pose.yaw), pose.y + 0.5 * math.sin(pose.yaw)))
        draw.line([(ax, ay), (hx, hy)], fill=(220, 40, 40, 255), width=2)
        view = Image.fromarray(first_person).resize((HEIGHT, HEIGHT), Image.NEAREST)
        canvas = Image.new("RGB", (image.width + 4 + HEIGHT, HEIGHT), (255, 255, 255))
        canvas.paste(image, (0, (HEIGHT - image.height) // 2))
        canvas.paste(view, (image.width + 4, 0))
        return np.asarray(canvas)
