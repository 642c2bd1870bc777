"""Procedural indoor materials, split into disjoint train / val / test textures.

Every texture is a tileable RGB image of one metre square (:data:`TEXTURE_SIZE` pixels; surfaces
map one tile per metre) drawn from a seed by the generator of one material family: painted
plaster, wallpaper, brick, concrete, wood planks, parquet, ceramic tiles, stone tiles, carpet,
ceiling plaster, wood veneer, upholstery fabric, appliance metal and plastic, and foliage. Colours
are drawn from the ranges the real materials have (:data:`PALETTES`, in HSV), not from the whole
hue circle: walls and ceilings are muted, woods are browns, plastics are greys.

The bank is generated once by ``midbench make-splits`` and shipped as PNG files under
``envs/data/textures``; the simulator only ever reads the shipped files, so changing this
generator cannot move the benchmark. Names are ``<split>_<material>_<index:02d>``: a name says
which split owns it (a test asserts that no building uses a texture of another split), and every
split draws its seeds from its own range, so no image repeats across splits. The wooden crate of
MidNav has its own texture (``crate``), shown identically in every split.
"""

from __future__ import annotations

import colorsys

import numpy as np

from .buildings import CHALLENGE, DATA_SPLITS

TEXTURE_SIZE = 64  # pixels per metre
# Seeds are disjoint per split, so no image can repeat across splits; a challenge split's come from
# its secret (envs/challenge.py).
SPLIT_SEED_OFFSET = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000, "vision": 4_000_000}
TEXTURES_PER_MATERIAL = {"train": 3, "val": 3, "test": 4, "vision": 8, CHALLENGE: 4}

# (hue range in degrees, saturation range, value range) of each material's base colour.
PALETTES = {
    "plaster": ((0, 360), (0.02, 0.2), (0.66, 0.93)),
    "wallpaper": ((0, 360), (0.04, 0.22), (0.62, 0.90)),
    "brick": ((5, 22), (0.35, 0.55), (0.38, 0.62)),
    "concrete": ((30, 60), (0.0, 0.06), (0.50, 0.72)),
    "planks": ((22, 38), (0.35, 0.60), (0.35, 0.78)),
    "parquet": ((24, 40), (0.35, 0.55), (0.40, 0.75)),
    "ceramic": ((0, 360), (0.0, 0.18), (0.70, 0.95)),
    "stone": ((25, 50), (0.04, 0.18), (0.50, 0.78)),
    "carpet": ((0, 360), (0.08, 0.32), (0.30, 0.62)),
    "ceiling": ((30, 60), (0.0, 0.05), (0.86, 0.96)),
    "veneer": ((20, 38), (0.30, 0.60), (0.30, 0.80)),
    "fabric": ((0, 360), (0.10, 0.42), (0.28, 0.72)),
    "appliance": ((0, 360), (0.0, 0.04), (0.15, 0.92)),
    "foliage": ((85, 135), (0.40, 0.65), (0.25, 0.50)),
}
MATERIALS = tuple(PALETTES)
# Which materials each kind of surface takes (the generator draws among a split's textures of them).
WALL_MATERIALS = ("plaster", "plaster", "wallpaper", "brick", "concrete")
CEILING_MATERIALS = ("ceiling",)
FLOOR_MATERIALS = {
    "kitchen": ("ceramic", "stone", "planks"), "bathroom": ("ceramic", "stone"),
    "bedroom": ("planks", "parquet", "carpet"), "living_room": ("planks", "parquet", "carpet"),
    "office": ("carpet", "concrete", "planks"), "dining_room": ("planks", "parquet", "stone"),
    "corridor": ("planks", "stone", "ceramic", "carpet"),
}
FURNITURE_MATERIALS = {
    "chair": ("veneer", "fabric"), "table": ("veneer",), "desk": ("veneer", "appliance"), "sofa": ("fabric",),
    "bed": ("fabric",), "shelf": ("veneer",), "cabinet": ("veneer", "appliance"), "plant": ("foliage",),
    "fridge": ("appliance",), "bathtub": ("ceramic",), "toilet": ("ceramic",), "tv": ("appliance",),
}


def texture_names(split: str, material: str | None = None) -> list[str]:
    """The split's texture names, of one material or of all."""
    materials = MATERIALS if material is None else (material,)
    return [f"{split}_{m}_{i:02d}" for m in materials for i in range(TEXTURES_PER_MATERIAL[split])]


def _smooth_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Value noise in [0, 1]: a random coarse grid, bilinearly upsampled, tileable."""
    coarse = rng.random((cells, cells))
    coords = np.arange(size) * cells / size
    i0 = np.floor(coords).astype(int)
    frac = coords - i0
    i1 = (i0 + 1) % cells
    rows = coarse[i0] * (1 - frac)[:, None] + coarse[i1] * frac[:, None]
    return rows[:, i0] * (1 - frac)[None, :] + rows[:, i1] * frac[None, :]


def _fractal(rng: np.random.Generator, n: int, octaves=(4, 8, 16, 32)) -> np.ndarray:
    """Tileable multi-octave noise, zero mean, about unit spread."""
    total = sum(_smooth_noise(rng, n, cells) / (k + 1) for k, cells in enumerate(octaves))
    return (total - total.mean()) / (total.std() + 1e-9)


def _colour(rng: np.random.Generator, material: str) -> np.ndarray:
    (h0, h1), (s0, s1), (v0, v1) = PALETTES[material]
    h, s, v = rng.uniform(h0, h1) / 360 % 1.0, rng.uniform(s0, s1), rng.uniform(v0, v1)
    return np.array(colorsys.hsv_to_rgb(h, s, v)) * 255


def _tone(base: np.ndarray, shade: np.ndarray) -> np.ndarray:
    """The base colour brightened or darkened per pixel by ``shade`` (1 = unchanged)."""
    return base * shade[..., None]


def _boards(rng, n: int, boards: int, grain_period: float) -> tuple[np.ndarray, np.ndarray]:
    """(shade, seams) of rows of boards across the tile: per-board tone, grain along the boards
    (lines about ``grain_period`` pixels apart, wavering), a staggered end joint per board row."""
    y, x = np.mgrid[0:n, 0:n]
    row = y * boards // n
    tones = 1 + rng.normal(0, 0.09, boards)
    offsets = rng.integers(0, n, boards)
    grain = np.sin(2 * np.pi * (y / grain_period + 0.6 * _smooth_noise(rng, n, 4) + 0.2 * _smooth_noise(rng, n, 16)))
    fine = _smooth_noise(rng, n, 32)
    shade = tones[row] * (1 + 0.05 * grain + 0.06 * (fine - 0.5))
    seams = ((y * boards) % n < boards) | ((x - offsets[row]) % n == 0)
    return shade, seams


def _planks(rng, n, base):
    shade, seams = _boards(rng, n, int(rng.choice([4, 5, 6, 8])), rng.uniform(3.0, 6.0))
    return np.where(seams[..., None], base * 0.62, _tone(base, shade))


def _parquet(rng, n, base):
    block = int(rng.choice([16, 32]))
    strips = 4
    y, x = np.mgrid[0:n, 0:n]
    by, bx = y // block, x // block
    turned = (by + bx) % 2 == 1
    along = np.where(turned, x, y) % block  # position across the strips of a block
    strip = along * strips // block + 8 * (by * 5 + bx)
    tones = 1 + rng.normal(0, 0.1, strips * 8 * 64)
    grain = _smooth_noise(rng, n, 32)
    shade = tones[strip % len(tones)] * (1 + 0.08 * (grain - 0.5))
    seams = (along % (block // strips) == 0) | (y % block == 0) | (x % block == 0)
    return np.where(seams[..., None], base * 0.7, _tone(base, shade))


def _tiles(rng, n, base, variation: float, grout_colour: np.ndarray):
    k = int(rng.choice([2, 3, 4]))  # tiles per metre
    y, x = np.mgrid[0:n, 0:n]
    tile = (y * k // n) * k + x * k // n
    tones = 1 + rng.normal(0, variation, k * k)
    shade = tones[tile] * (1 + 0.03 * _fractal(rng, n))
    grout = ((y * k) % n < k) | ((x * k) % n < k)
    return np.where(grout[..., None], grout_colour, _tone(base, shade))


def _brick(rng, n, base):
    rows = 16  # 6.25 cm courses, 25 cm bricks
    y, x = np.mgrid[0:n, 0:n]
    course = y * rows // n
    shifted = (x + (course % 2) * (n // 8)) % n
    brick = course * 8 + shifted * 4 // n
    tones = 1 + rng.normal(0, 0.1, rows * 8)
    shade = tones[brick] * (1 + 0.05 * _fractal(rng, n))
    mortar = ((y * rows) % n < rows) | (shifted % (n // 4) == 0)
    return np.where(mortar[..., None], np.array([200.0, 196, 186]) * rng.uniform(0.75, 1.0), _tone(base, shade))


def _wallpaper(rng, n, base):
    y, x = np.mgrid[0:n, 0:n] / n
    k = int(rng.choice([4, 8, 16]))
    if rng.random() < 0.5:  # stripes
        pattern = (np.floor(x * k) % 2) * 0.5 + 0.5 * (np.abs(((x * k) % 1) - 0.5) < 0.08)
    else:  # a small repeating motif
        pattern = (np.hypot((x * k) % 1 - 0.5, (y * k + 0.5 * (np.floor(x * k) % 2)) % 1 - 0.5) < 0.18)
    contrast = rng.uniform(0.04, 0.1)
    return _tone(base, 1 + contrast * (pattern.astype(float) - 0.5) + 0.015 * _fractal(rng, n))


def _carpet(rng, n, base):
    pile = rng.normal(0, 1, (n, n))
    return _tone(base, 1 + 0.05 * pile + 0.05 * _fractal(rng, n, (2, 4, 8)))


def _fabric(rng, n, base):
    y, x = np.mgrid[0:n, 0:n]
    weave = ((x + y) % 2) * 0.5 + 0.25 * ((x // 2 + y // 2) % 2)
    return _tone(base, 1 + 0.05 * (weave - 0.5) + 0.04 * _fractal(rng, n, (4, 8)))


def _appliance(rng, n, base):
    y, _ = np.mgrid[0:n, 0:n]
    brushed = rng.normal(0, 1, n)[y] * rng.uniform(0, 0.03)  # horizontal brushing, if any
    return _tone(base, 1 + brushed + 0.01 * _fractal(rng, n))


def _foliage(rng, n, base):
    leaves = _fractal(rng, n, (8, 16, 32))
    return _tone(base, 1 + 0.25 * np.tanh(leaves))


def _plaster(rng, n, base):
    return _tone(base, 1 + 0.015 * _fractal(rng, n))


def _concrete(rng, n, base):
    return _tone(base, 1 + 0.03 * _fractal(rng, n) + 0.025 * rng.normal(0, 1, (n, n)))


def _veneer(rng, n, base):
    shade, _ = _boards(rng, n, 1, rng.uniform(5.0, 10.0))
    return _tone(base, shade)


def _ceramic(rng, n, base):
    grout = base * 0.8 if rng.random() < 0.5 else np.array([215.0, 212, 205])
    return _tiles(rng, n, base, 0.02, grout)


def _stone(rng, n, base):
    return _tiles(rng, n, base, 0.07, base * 0.7)


# Each material's drawing function: (rng, size, base colour) -> float RGB image.
DRAW = {
    "plaster": _plaster, "wallpaper": _wallpaper, "brick": _brick, "concrete": _concrete, "planks": _planks,
    "parquet": _parquet, "ceramic": _ceramic, "stone": _stone, "carpet": _carpet, "ceiling": _plaster,
    "veneer": _veneer, "fabric": _fabric, "appliance": _appliance, "foliage": _foliage,
}


def make_texture(name: str, seed_offset: int | None = None) -> np.ndarray:
    """The (TEXTURE_SIZE, TEXTURE_SIZE, 3) uint8 image of the texture ``<split>_<material>_<index>``;
    a challenge texture's seeds start at ``seed_offset`` (from the challenge's secret)."""
    split, material, index = name.rsplit("_", 2)
    if split not in DATA_SPLITS + (CHALLENGE,) or material not in MATERIALS or not index.isdigit():
        raise ValueError(f"{name!r} is not a texture name: <split>_<material>_<index> with a split of "
                         f"{', '.join(DATA_SPLITS + (CHALLENGE,))} and a material of {', '.join(MATERIALS)}")
    if (split == CHALLENGE) != (seed_offset is not None):
        raise ValueError(f"texture {name!r}: a seed offset is given for challenge textures, and only for them")
    offset = SPLIT_SEED_OFFSET[split] if seed_offset is None else seed_offset
    seed = offset + 1000 * MATERIALS.index(material) + int(index)
    rng = np.random.default_rng(seed)
    base = _colour(rng, material)
    return np.clip(DRAW[material](rng, TEXTURE_SIZE, base), 0, 255).round().astype(np.uint8)


def make_crate_texture() -> np.ndarray:
    """The wooden crate of MidNav: planks, a dark frame and a diagonal brace."""
    n = TEXTURE_SIZE
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:n, 0:n] / n
    wood = np.array([176, 124, 66]) * (0.8 + 0.25 * _smooth_noise(rng, n, 8))[..., None]
    seams = ((y * 5) % 1 < 0.06)[..., None]
    frame = ((x < 0.1) | (x > 0.9) | (y < 0.1) | (y > 0.9) | (np.abs(x - y) < 0.07))[..., None]
    dark = np.array([92, 58, 26])
    image = np.where(frame, dark, np.where(seams, dark * 1.2, wood))
    return np.clip(image, 0, 255).astype(np.uint8)
