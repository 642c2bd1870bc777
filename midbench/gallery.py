"""What the benchmark's first-person frames look like: contact sheets, and two numbers a change of
materials or image formation must move in the right direction.

- :func:`random_views`: ``count`` poses uniform over the navigable floor of a split's buildings
  (``splits.view_buildings``: MidNav's and MidExplore's, or the vision split's), rendered at a
  resolution, the same for a seed in every process.
- :func:`contact_sheet`: those frames as one picture (``midbench gallery``).
- :func:`frame_statistics` (``midbench bench-frames``): the median HSV saturation of every pixel
  of the views (real indoor scenes are mostly muted: low saturation), and the shimmer, the mean
  absolute change of a pixel (0-255, over the three channels) between two renders 1 cm apart
  sideways, which is what aliased texture sampling turns into noise at low resolution.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image
from tqdm import tqdm

from midbench.envs import splits
from midbench.envs.episodes import sample_start
from midbench.envs.meshes import scene_from_spec
from midbench.envs.pose import Pose
from midbench.envs.simulator import TEXTURE_FILTER, Simulator

SIDEWAYS = 0.01  # m between the two renders of the shimmer measure


def view_simulators(split: str, count: int, resolution: int, texture_filter: str = TEXTURE_FILTER,
                    buildings: list[str] | None = None):
    """(building, simulator, views) for each building of a split, ``count`` views spread evenly over
    them (``splits.view_buildings``, or the subset ``buildings`` of those); each simulator has the
    MidNav crate added and is closed when the caller moves on. Shared by the contact sheets and the
    feature bank's frames."""
    names = splits.view_buildings(split)
    if buildings is not None:
        outside = sorted(set(buildings) - set(names))
        if outside:
            raise ValueError(f"{', '.join(outside)} are not buildings of the {split} split")
        names = [n for n in names if n in set(buildings)]
    per_building = np.diff(np.linspace(0, count, len(names) + 1).astype(int))
    for name, n in zip(names, per_building, strict=True):
        if n == 0:
            continue
        sim = Simulator(scene_from_spec(splits.load_spec(name)), resolution, texture_filter=texture_filter)
        sim.add_crate()
        try:
            yield name, sim, int(n)
        finally:
            sim.close()


def random_views(split: str, count: int, resolution: int, seed: int = 0, shifted: bool = False,
                 progress: bool = False, texture_filter: str = TEXTURE_FILTER) -> tuple[np.ndarray, np.ndarray | None]:
    """(count, resolution, resolution, 3) uint8 frames spread evenly over the split's buildings,
    with the MidNav crate at a random spot of each building; with ``shifted``, also each view
    rendered again :data:`SIDEWAYS` metres to its right. ``texture_filter`` overrides the
    rasteriser's (to measure another one)."""
    rng = np.random.default_rng([seed, len(split), resolution])
    frames, moved = [], []
    bar = tqdm(total=count, desc=f"render {split} views", unit="view", disable=not progress)
    for _, sim, n in view_simulators(split, count, resolution, texture_filter):
        spot = sample_start(rng, sim)
        sim.place_crate(spot.x, spot.y, spot.yaw)
        for _ in range(n):
            pose = sample_start(rng, sim)
            frames.append(sim.render_rgb(pose))
            if shifted:
                right = Pose(pose.x + SIDEWAYS * math.sin(pose.yaw), pose.y - SIDEWAYS * math.cos(pose.yaw), pose.yaw)
                moved.append(sim.render_rgb(right))
            bar.update()
    bar.close()
    return np.stack(frames), (np.stack(moved) if shifted else None)


def saturation(frames: np.ndarray) -> np.ndarray:
    """HSV saturation in [0, 1] of every pixel: (max - min) / max over the channels (0 for black)."""
    rgb = frames.astype(np.float32)
    high, low = rgb.max(-1), rgb.min(-1)
    return np.where(high > 0, (high - low) / np.maximum(high, 1e-6), 0.0)


def frame_statistics(split: str, views: int = 256, resolution: int = 64, seed: int = 0,
                     progress: bool = False, texture_filter: str = TEXTURE_FILTER) -> dict:
    """Median saturation and shimmer of ``views`` random views of a split (see the module docstring)."""
    frames, moved = random_views(split, views, resolution, seed, shifted=True, progress=progress,
                                 texture_filter=texture_filter)
    shimmer = np.abs(frames.astype(np.int16) - moved.astype(np.int16)).mean()
    return {"split": split, "views": views, "resolution": resolution, "texture_filter": texture_filter,
            "median_saturation": float(np.median(saturation(frames))), "shimmer": float(shimmer)}


def contact_sheet(frames: np.ndarray, columns: int = 8, cell: int = 128, gap: int = 2) -> Image.Image:
    """The frames in a grid, each scaled to ``cell`` pixels (box filter down, nearest up, so a
    64 x 64 frame shows its own pixels)."""
    rows = math.ceil(len(frames) / columns)
    sheet = Image.new("RGB", (columns * (cell + gap) - gap, rows * (cell + gap) - gap), (255, 255, 255))
    for k, frame in enumerate(frames):
        image = Image.fromarray(frame)
        resample = Image.NEAREST if image.width <= cell else Image.BOX
        sheet.paste(image.resize((cell, cell), resample), ((k % columns) * (cell + gap), (k // columns) * (cell + gap)))
    return sheet
