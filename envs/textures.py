"""Procedural texture bank, split into disjoint train / val / test textures.

Every texture is a small RGB image drawn from a seed by one of a few pattern families (wood grain,
tiles, bricks, stripes, noise, dots, checkers). The bank is generated once by
``midbench make-splits`` and shipped as PNG files under ``envs/data/textures``; the simulator only
ever reads the shipped files, so changing this generator cannot move the benchmark.

Names are ``<split>_<index:02d>``: a name says which split owns it, and a test asserts that no
building uses a texture of another split. The wooden crate of MidNav has its own texture
(``crate``), shown identically in every split.
"""

from __future__ import annotations

import numpy as np

TEXTURE_SIZE = 64
TEXTURES_PER_SPLIT = {"train": 24, "val": 12, "test": 24}
# Seeds are disjoint per split, so no image can repeat across splits.
SPLIT_SEED_OFFSET = {"train": 1_000, "val": 2_000, "test": 3_000}
FAMILIES = ("wood", "tiles", "bricks", "stripes", "noise", "dots", "checkers")


def texture_names(split: str) -> list[str]:
    return [f"{split}_{i:02d}" for i in range(TEXTURES_PER_SPLIT[split])]


def _smooth_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Value noise in [0, 1]: a random coarse grid, bilinearly upsampled, tileable."""
    coarse = rng.random((cells, cells))
    coords = np.arange(size) * cells / size
    i0 = np.floor(coords).astype(int)
    frac = coords - i0
    i1 = (i0 + 1) % cells
    rows = coarse[i0] * (1 - frac)[:, None] + coarse[i1] * frac[:, None]
    return rows[:, i0] * (1 - frac)[None, :] + rows[:, i1] * frac[None, :]


def _palette(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    base = rng.uniform(40, 230, 3)
    accent = np.clip(base + rng.uniform(-110, 110, 3), 0, 255)
    return base, accent


def _pattern(family: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """A [0, 1] mixing mask between the palette's base and accent colours."""
    y, x = np.mgrid[0:n, 0:n] / n
    if family == "wood":
        rings = np.sin((y * rng.integers(3, 9) + 0.4 * _smooth_noise(rng, n, 4)) * 2 * np.pi)
        return 0.5 + 0.5 * rings
    if family == "tiles":
        k = int(rng.integers(2, 5))
        grout = ((x * k) % 1 < 0.06) | ((y * k) % 1 < 0.06)
        return np.where(grout, 1.0, 0.15 * _smooth_noise(rng, n, 8))
    if family == "bricks":
        rows = int(rng.integers(4, 9))
        offset = (np.floor(y * rows) % 2) * 0.5
        mortar = ((y * rows) % 1 < 0.1) | (((x * rows / 2) + offset) % 1 < 0.05)
        return np.where(mortar, 1.0, 0.25 * _smooth_noise(rng, n, 16))
    if family == "stripes":
        k = int(rng.integers(2, 8))
        return (np.floor((x + y * rng.integers(0, 2)) * k) % 2).astype(float)
    if family == "noise":
        return _smooth_noise(rng, n, int(rng.integers(4, 16)))
    if family == "dots":
        k = int(rng.integers(3, 7))
        return (np.hypot((x * k) % 1 - 0.5, (y * k) % 1 - 0.5) < 0.25).astype(float)
    if family == "checkers":
        k = int(rng.integers(2, 6))
        return ((np.floor(x * k) + np.floor(y * k)) % 2).astype(float)
    raise ValueError(f"unknown texture family {family!r}; allowed: {', '.join(FAMILIES)}")


def make_texture(split: str, index: int) -> np.ndarray:
    """The (TEXTURE_SIZE, TEXTURE_SIZE, 3) uint8 image of texture ``<split>_<index>``."""
    rng = np.random.default_rng(SPLIT_SEED_OFFSET[split] + index)
    family = FAMILIES[int(rng.integers(len(FAMILIES)))]
    base, accent = _palette(rng)
    mask = _pattern(family, rng, TEXTURE_SIZE)[..., None]
    grain = rng.normal(0, 6, (TEXTURE_SIZE, TEXTURE_SIZE, 1))
    return np.clip(base * (1 - mask) + accent * mask + grain, 0, 255).astype(np.uint8)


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
