"""Procedural building generator: a seed and a target area in, a :class:`BuildingSpec` out.

The floor plan is a binary space partition of a rectangular footprint. Every split line becomes a
wall with one door (sometimes two) placed between the T-junctions that later splits make on it, so
each split connects its two halves and the whole plan is connected by construction. Large regions
are sometimes split by a corridor instead: two parallel walls, each with its doors, around a
narrow room of type "corridor". Rooms get a type, a floor texture of a material their type calls
for (tiles in bathrooms, wood or carpet in bedrooms, ...) and furniture of the categories their type
calls for, each in one of its materials, kept off doorways. Every texture comes from the split's
own textures (:mod:`.textures`).

This module only writes specs. ``midbench make-splits`` runs it once for the frozen splits; the
benchmark itself reads the frozen files, so editing this code cannot move the benchmark.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from .buildings import ROOM_TYPES, BuildingSpec, Room, SceneObject
from .textures import CEILING_MATERIALS, FLOOR_MATERIALS, FURNITURE_MATERIALS, WALL_MATERIALS, texture_names

WALL_THICKNESS = 0.12
WALL_HEIGHT = 2.6
DOOR_WIDTH = 1.0
DOOR_HEIGHT = 2.1
MIN_ROOM_SIDE = 2.6
CORRIDOR_WIDTH = (1.3, 1.7)  # m
CORRIDOR_CHANCE = 0.4  # of splitting a region of over twice the largest room area by a corridor
DOOR_KEEP_OUT = 1.1  # furniture keeps this far (m) from a door centre
ROOM_LIGHT = (0.8, 1.1)  # range of a room's light level
FURNITURE_GAP = 0.55  # free space kept between two pieces of furniture (m)

ROOM_FURNITURE = {
    "kitchen": ("table", "chair", "cabinet", "fridge"),
    "bedroom": ("bed", "cabinet", "shelf", "plant"),
    "office": ("desk", "chair", "shelf", "plant"),
    "living_room": ("sofa", "table", "shelf", "plant", "tv"),
    "bathroom": ("cabinet", "bathtub", "toilet"),
    "dining_room": ("table", "chair", "cabinet", "plant"),
    "corridor": ("plant", "shelf"),
}

# Footprint (width along the wall, depth away from it) in metres, per category.
FOOTPRINT = {
    "chair": (0.5, 0.5), "table": (1.2, 0.8), "desk": (1.4, 0.7), "sofa": (1.9, 0.9),
    "bed": (1.6, 2.0), "shelf": (1.0, 0.35), "cabinet": (0.8, 0.5), "plant": (0.45, 0.45),
    "fridge": (0.7, 0.7), "bathtub": (1.6, 0.75), "toilet": (0.45, 0.65), "tv": (1.1, 0.4),
}

# Boxes of each category in its own frame: (x, y, z0, width, depth, height), fractions of the
# footprint for x, y, width, depth and metres for z0 and height. y = 0 is the wall side.
SHAPES = {
    "chair": [(0, 0.1, 0, 1, 0.8, 0.45), (0, -0.4, 0, 1, 0.2, 0.9)],
    "table": [(0, 0, 0.7, 1, 1, 0.08)] + [
        (sx * 0.45, sy * 0.42, 0, 0.06, 0.08, 0.7) for sx in (-1, 1) for sy in (-1, 1)
    ],
    "desk": [(0, 0, 0.72, 1, 1, 0.06), (-0.47, 0, 0, 0.06, 1, 0.72), (0.47, 0, 0, 0.06, 1, 0.72)],
    "sofa": [(0, 0.1, 0, 1, 0.8, 0.45), (0, -0.4, 0, 1, 0.2, 0.85)],
    "bed": [(0, 0.03, 0, 1, 0.94, 0.5), (0, -0.47, 0, 1, 0.06, 1.0)],
    "shelf": [(0, 0, 0, 1, 1, 1.8)],
    "cabinet": [(0, 0, 0, 1, 1, 0.9)],
    "plant": [(0, 0, 0, 0.7, 0.7, 0.4), (0, 0, 0.4, 1, 1, 0.7)],
    "fridge": [(0, 0, 0, 1, 1, 1.8)],
    "bathtub": [(0, 0, 0, 1, 1, 0.55)],
    "toilet": [(0, 0.2, 0, 0.9, 0.6, 0.42), (0, -0.35, 0, 1, 0.3, 0.8)],
    "tv": [(0, 0, 0, 1, 1, 0.5), (0, -0.2, 0.5, 0.95, 0.1, 0.6)],
}


@dataclass
class Split:
    """One BSP split line: ``axis`` 0 = vertical line x = coord, 1 = horizontal y = coord."""

    axis: int
    coord: float
    lo: float
    hi: float


def _uniform(rng, low: float, high: float) -> float:
    """``rng.uniform(low, high)``, where a range the checks above allow only up to rounding (high a
    hair under low) is the point ``low``: the same draw as before wherever numpy accepted it."""
    return float(rng.uniform(low, max(low, high)))


def _partition(rng, rect, max_room_area, splits, rooms):
    """Split ``rect`` recursively; appends the split lines and the leaf cells (with corridor flags)."""
    x0, y0, x1, y1 = rect
    w, d = x1 - x0, y1 - y0
    can_split = max(w, d) >= 2 * MIN_ROOM_SIDE
    wants_split = w * d > max_room_area * rng.uniform(0.7, 1.3)
    if not (can_split and wants_split):
        rooms.append((rect, False))
        return
    axis = 0 if w >= d else 1
    lo, hi = (x0, x1) if axis == 0 else (y0, y1)
    corridor = round(float(rng.uniform(*CORRIDOR_WIDTH)), 1)
    if w * d > 2 * max_room_area and hi - lo >= 2 * MIN_ROOM_SIDE + corridor and rng.random() < CORRIDOR_CHANCE:
        cut = round(_uniform(rng, lo + MIN_ROOM_SIDE, hi - MIN_ROOM_SIDE - corridor), 1)
        cuts = [cut, round(cut + corridor, 1)]
    else:
        cuts = [round(_uniform(rng, lo + MIN_ROOM_SIDE, hi - MIN_ROOM_SIDE), 1)]
    bounds = [lo] + cuts + [hi]
    for cut in cuts:
        splits.append(Split(axis, cut, y0, y1) if axis == 0 else Split(axis, cut, x0, x1))
    for k, (a, b) in enumerate(pairwise(bounds)):
        piece = (a, y0, b, y1) if axis == 0 else (x0, a, x1, b)
        if len(cuts) == 2 and k == 1:
            rooms.append((piece, True))  # the corridor is one room
        else:
            _partition(rng, piece, max_room_area, splits, rooms)


def _junctions(split: Split, splits: list[Split]) -> list[float]:
    """Positions along ``split`` where perpendicular walls meet it."""
    points = [split.lo, split.hi]
    for other in splits:
        if other.axis == split.axis:
            continue
        touches = math.isclose(other.lo, split.coord) or math.isclose(other.hi, split.coord)
        if touches and split.lo < other.coord < split.hi:
            points.append(other.coord)
    return sorted(points)


def _doors(rng, split: Split, splits: list[Split]) -> list[float]:
    """Door centres along a split wall, one per split plus an occasional second one."""
    junctions = _junctions(split, splits)
    margin = DOOR_WIDTH / 2 + 0.3
    spans = [(a + margin, b - margin) for a, b in pairwise(junctions) if b - a > 2 * margin]
    if not spans:
        raise RuntimeError("no room for a door on a split wall")
    order = rng.permutation(len(spans))
    count = 2 if len(spans) > 1 and rng.random() < 0.3 else 1
    return [round(float(rng.uniform(*spans[i])), 2) for i in order[:count]]


def _wall_boxes(axis, coord, lo, hi, doors) -> list[list[float]]:
    """Boxes of one wall line from ``lo`` to ``hi`` with door openings and lintels."""
    t, boxes = WALL_THICKNESS, []
    cuts = [lo] + [c for door in sorted(doors) for c in (door - DOOR_WIDTH / 2, door + DOOR_WIDTH / 2)] + [hi]
    pieces = [(cuts[i], cuts[i + 1], 0.0, WALL_HEIGHT) for i in range(0, len(cuts), 2)]
    pieces += [(d - DOOR_WIDTH / 2, d + DOOR_WIDTH / 2, DOOR_HEIGHT, WALL_HEIGHT) for d in doors]
    for a, b, z0, z1 in pieces:
        mid, length, zc, zh = (a + b) / 2, b - a, (z0 + z1) / 2, z1 - z0
        box = [coord, mid, zc, t, length, zh] if axis == 0 else [mid, coord, zc, length, t, zh]
        boxes.append([round(v, 4) for v in box])
    return boxes


def _object_boxes(category, cx, cy, yaw) -> list[list[float]]:
    width, depth = FOOTPRINT[category]
    c, s = math.cos(yaw), math.sin(yaw)
    boxes = []
    for bx, by, z0, bw, bd, bh in SHAPES[category]:
        lx, ly = bx * width, by * depth
        boxes.append([round(v, 4) for v in (
            cx + c * lx - s * ly, cy + s * lx + c * ly, z0 + bh / 2, bw * width, bd * depth, bh, yaw
        )])
    return boxes


def _texture(rng, split: str, materials: tuple[str, ...]) -> str:
    """One of the split's textures of one of ``materials`` (drawn uniformly, then the texture)."""
    return str(rng.choice(texture_names(split, str(rng.choice(materials)))))


def _place_furniture(rng, room_id, room: Room, doors_xy, split, placed) -> list[SceneObject]:
    x0, y0, x1, y1 = room.rect
    objects = []
    if room.type == "corridor":
        count = int(rng.integers(0, 2))
    else:
        count = int(rng.integers(1, 4 if room.area < 15 else 5))
    for _ in range(count * 6):  # a few tries per piece
        if len(objects) == count:
            break
        category = str(rng.choice(ROOM_FURNITURE[room.type]))
        width, depth = FOOTPRINT[category]
        side = int(rng.integers(4))  # the wall it stands against: 0 south, 1 east, 2 north, 3 west
        yaw = side * math.pi / 2
        along = rng.uniform(0.1, 0.9)
        if side == 0:
            cx, cy = x0 + width / 2 + along * (x1 - x0 - width), y0 + depth / 2
        elif side == 1:
            cx, cy = x1 - depth / 2, y0 + width / 2 + along * (y1 - y0 - width)
        elif side == 2:
            cx, cy = x0 + width / 2 + along * (x1 - x0 - width), y1 - depth / 2
        else:
            cx, cy = x0 + depth / 2, y0 + width / 2 + along * (y1 - y0 - width)
        half = np.array([width, depth]) / 2 if side % 2 == 0 else np.array([depth, width]) / 2
        lo, hi = np.array([cx, cy]) - half, np.array([cx, cy]) + half
        if (lo < [x0, y0]).any() or (hi > [x1, y1]).any():
            continue
        near_door = any(np.hypot(*(np.clip(d, lo, hi) - d)) < DOOR_KEEP_OUT for d in doors_xy)
        overlaps = any((lo < b_hi + FURNITURE_GAP).all() and (b_lo < hi + FURNITURE_GAP).all() for b_lo, b_hi in placed)
        if near_door or overlaps:
            continue
        placed.append((lo, hi))
        texture = _texture(rng, split, FURNITURE_MATERIALS[category])
        objects.append(SceneObject(category, room_id, texture, _object_boxes(category, cx, cy, yaw)))
    return objects


def generate_building(name: str, split: str, family: str, area: float, max_room_area: float,
                      seed: int) -> BuildingSpec:
    """A building whose footprint is about ``area`` m^2, all textures drawn from ``split``'s."""
    rng = np.random.default_rng(seed)
    aspect = rng.uniform(1.0, 1.7)
    width = round(math.sqrt(area * aspect), 1)
    depth = round(area / width, 1)
    splits: list[Split] = []
    cells: list[tuple] = []
    _partition(rng, (0.0, 0.0, width, depth), max_room_area, splits, cells)

    half = WALL_THICKNESS / 2
    room_types = [t for t in ROOM_TYPES if t != "corridor"]
    rooms = []
    for (x0, y0, x1, y1), is_corridor in cells:
        kind = "corridor" if is_corridor else str(rng.choice(room_types))
        rect = [round(x0 + half, 4), round(y0 + half, 4), round(x1 - half, 4), round(y1 - half, 4)]
        rooms.append(Room(kind, rect, _texture(rng, split, FLOOR_MATERIALS[kind]),
                          round(float(rng.uniform(*ROOM_LIGHT)), 3)))
    walls, doors_xy = [], []
    for s in splits:
        doors = _doors(rng, s, splits)
        doors_xy += [np.array([s.coord, d]) if s.axis == 0 else np.array([d, s.coord]) for d in doors]
        walls += _wall_boxes(s.axis, s.coord, s.lo + half, s.hi - half, doors)
    for axis, coord, extent in ((0, 0.0, depth), (0, width, depth), (1, 0.0, width), (1, depth, width)):
        walls += _wall_boxes(axis, coord, -half, extent + half, [])

    objects, placed = [], []
    for room_id, room in enumerate(rooms):
        objects += _place_furniture(rng, room_id, room, doors_xy, split, placed)
    return BuildingSpec(
        name=name, split=split, family=family, wall_height=WALL_HEIGHT,
        wall_texture=_texture(rng, split, WALL_MATERIALS), ceiling_texture=_texture(rng, split, CEILING_MATERIALS),
        rooms=rooms, walls=walls, objects=objects,
    )
