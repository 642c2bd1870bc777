"""The training target of each of the 20 features, from labelled frames (:mod:`.frames`).

Each entry says what the encoder learns to predict. Dense targets are 32 x 32 (the 64 x 64 label
images pooled 2 x 2); regression targets are scaled to about [0, 1] or [-1, 1]. Four features are
self-supervised and corrupt the input instead (denoising, inpainting, jigsaw) or predict it
(autoencoding). One-line definitions:

- autoencoding: the RGB frame itself.
- class_object: which object classes (crate and the 12 furniture categories) cover >= 1 % of the frame.
- class_scene: the type of the room the camera stands in (7 classes).
- curvature: the magnitude of the normal field's change along x and along y (2 maps).
- denoising: the clean frame from a frame with Gaussian noise (sigma 25 of 255).
- depth_euclidean: distance from the camera centre, log(1 + d) / log(1 + 30 m).
- depth_zbuffer: distance along the view axis, scaled the same way.
- edge_occlusion: depth discontinuities, the Sobel magnitude of log depth.
- edge_texture: 2D edges, the Sobel magnitude of the grey frame.
- inpainting: the clean frame from one whose random 24 x 24 square is blanked.
- jigsaw: which of the 24 orders the frame's 2 x 2 tiles were shuffled into.
- keypoints2d: the Harris corner response of the grey frame.
- keypoints3d: the Harris corner response of the depth image.
- normal: surface normals in the camera frame (3 maps in [-1, 1]).
- reshading: the frame's shading without textures (the renderer's light on each surface).
- room_layout: the camera's distances to its room's front, left, back and right walls, and cos, sin of 4 yaw.
- segment_semantic: the semantic class of each pixel (17 classes).
- segment_unsup25d: boundaries between 2.5D segments (surfaces of one orientation and depth band).
- segment_unsup2d: boundaries between 2D segments (regions of one quantised colour).
- vanishing_point: the horizontal vanishing directions of the building's axes, cos and sin of 4 yaw.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from midbench.envs.buildings import ROOM_TYPES, SEMANTIC_CLASSES
from midbench.envs.raster import AMBIENT, DIFFUSE, LIGHT
from midbench.envs.simulator import FAR

from . import FEATURES
from .frames import OBJECT_CLASSES, Frames, object_presence

JIGSAW_ORDERS = list(itertools.permutations(range(4)))
NOISE_SIGMA = 25.0
HOLE = 24


@dataclass(frozen=True)
class Label:
    kind: str  # "dense" (L1 maps), "dense_classes" (per-pixel classes), "vector" (L1), "classes", "multilabel"
    channels: int  # maps, vector length or number of classes
    target: Callable[[Frames], np.ndarray] | None  # None: the target comes with the corrupted input
    corrupt: Callable[[np.ndarray, np.random.Generator], tuple[np.ndarray, np.ndarray]] | None = None
    from_rgb: bool = False  # the target is computed from the frame's colours, so it follows colour augmentation


def _pool(maps: np.ndarray) -> np.ndarray:
    """(n, 64, 64[, c]) -> (n, c, 32, 32) by 2 x 2 means."""
    if maps.ndim == 3:
        maps = maps[..., None]
    n, h, w, c = maps.shape
    return maps.reshape(n, h // 2, 2, w // 2, 2, c).mean((2, 4)).transpose(0, 3, 1, 2).astype(np.float32)


def _grey(frames: Frames) -> np.ndarray:
    return frames.rgb.astype(np.float32).mean(-1) / 255.0


def _sobel_magnitude(images: np.ndarray) -> np.ndarray:
    return np.hypot(ndimage.sobel(images, axis=1), ndimage.sobel(images, axis=2))


def _harris(images: np.ndarray) -> np.ndarray:
    ix, iy = ndimage.sobel(images, axis=2), ndimage.sobel(images, axis=1)
    smooth = lambda a: ndimage.gaussian_filter(a, sigma=(0, 1, 1))  # noqa: E731
    xx, yy, xy = smooth(ix * ix), smooth(iy * iy), smooth(ix * iy)
    response = xx * yy - xy * xy - 0.05 * (xx + yy) ** 2
    return np.clip(response, 0, None) ** 0.25  # compress the range


def _log_depth(depth: np.ndarray) -> np.ndarray:
    return np.log1p(depth) / math.log1p(FAR)


def _boundaries(labels: np.ndarray) -> np.ndarray:
    edge = np.zeros(labels.shape, np.float32)
    edge[:, :, :-1] += labels[:, :, :-1] != labels[:, :, 1:]
    edge[:, :-1, :] += labels[:, :-1, :] != labels[:, 1:, :]
    return np.minimum(edge, 1.0)


def _world_normals(frames: Frames) -> np.ndarray:
    """Camera-frame normals (x right, y up, z backwards) turned into the world frame."""
    c, s = np.cos(frames.yaw)[:, None, None], np.sin(frames.yaw)[:, None, None]
    nx, ny, nz = frames.normal[..., 0], frames.normal[..., 1], frames.normal[..., 2]
    # right = (s, -c, 0), up = (0, 0, 1), backwards = (-c, -s, 0)
    return np.stack([nx * s - nz * c, -nx * c - nz * s, ny], -1)


def _reshading(frames: Frames) -> np.ndarray:
    shade = AMBIENT + DIFFUSE * np.abs(_world_normals(frames) @ LIGHT)
    return np.where(frames.depth < FAR, shade, 0.0)


def _curvature(frames: Frames) -> np.ndarray:
    n = frames.normal
    along_x = np.sqrt(sum(ndimage.sobel(n[..., k], axis=2) ** 2 for k in range(3)))
    along_y = np.sqrt(sum(ndimage.sobel(n[..., k], axis=1) ** 2 for k in range(3)))
    return np.clip(np.stack([along_x, along_y], -1) / 4.0, 0, 1)


def _segments_2d(frames: Frames) -> np.ndarray:
    bins = (frames.rgb // 64).astype(np.int64)  # 4 levels a channel
    return _boundaries(bins[..., 0] * 16 + bins[..., 1] * 4 + bins[..., 2])


def _segments_25d(frames: Frames) -> np.ndarray:
    n = frames.normal
    axis = np.argmax(np.abs(n), -1)
    sign = np.take_along_axis(n, axis[..., None], -1)[..., 0] > 0
    depth_band = np.minimum((_log_depth(frames.depth) * 16).astype(np.int64), 15)
    return _boundaries((axis * 2 + sign) * 16 + depth_band)


def _noisy(rgb, rng):
    noisy = np.clip(rgb + rng.normal(0, NOISE_SIGMA, rgb.shape), 0, 255).astype(np.uint8)
    return noisy, _pool(rgb.astype(np.float32) / 255.0)


def _with_hole(rgb, rng):
    corrupted = rgb.copy()
    for image in corrupted:
        r, c = rng.integers(0, rgb.shape[1] - HOLE, 2)
        image[r:r + HOLE, c:c + HOLE] = 128
    return corrupted, _pool(rgb.astype(np.float32) / 255.0)


def _shuffled_tiles(rgb, rng):
    h = rgb.shape[1] // 2
    tiles = [rgb[:, :h, :h], rgb[:, :h, h:], rgb[:, h:, :h], rgb[:, h:, h:]]
    orders = rng.integers(len(JIGSAW_ORDERS), size=len(rgb))
    shuffled = np.empty_like(rgb)
    for k, order in enumerate(orders):
        t = [tiles[i][k] for i in JIGSAW_ORDERS[order]]
        shuffled[k] = np.concatenate([np.concatenate(t[:2], 1), np.concatenate(t[2:], 1)], 0)
    return shuffled, orders


LABELS: dict[str, Label] = {
    "autoencoding": Label("dense", 3, lambda f: _pool(f.rgb.astype(np.float32) / 255.0), from_rgb=True),
    "class_object": Label("multilabel", len(OBJECT_CLASSES), lambda f: object_presence(f.semantic)),
    "class_scene": Label("classes", len(ROOM_TYPES), lambda f: np.maximum(f.room_type, 0)),
    "curvature": Label("dense", 2, lambda f: _pool(_curvature(f))),
    "denoising": Label("dense", 3, None, _noisy),
    "depth_euclidean": Label("dense", 1, lambda f: _pool(_log_depth(f.depth_euclidean))),
    "depth_zbuffer": Label("dense", 1, lambda f: _pool(_log_depth(f.depth))),
    "edge_occlusion": Label("dense", 1, lambda f: _pool(np.clip(_sobel_magnitude(_log_depth(f.depth)) * 4, 0, 1))),
    "edge_texture": Label("dense", 1, lambda f: _pool(np.clip(_sobel_magnitude(_grey(f)), 0, 1)), from_rgb=True),
    "inpainting": Label("dense", 3, None, _with_hole),
    "jigsaw": Label("classes", len(JIGSAW_ORDERS), None, _shuffled_tiles),
    "keypoints2d": Label("dense", 1, lambda f: _pool(np.clip(_harris(_grey(f)) * 2, 0, 1)), from_rgb=True),
    "keypoints3d": Label("dense", 1, lambda f: _pool(np.clip(_harris(_log_depth(f.depth)) * 4, 0, 1))),
    "normal": Label("dense", 3, lambda f: _pool(f.normal)),
    "reshading": Label("dense", 1, lambda f: _pool(_reshading(f))),
    "room_layout": Label("vector", 6, lambda f: np.concatenate([f.room_layout[:, :4] / 10, f.room_layout[:, 4:]], 1)),
    "segment_semantic": Label("dense_classes", len(SEMANTIC_CLASSES),
                              lambda f: f.semantic[:, ::2, ::2].astype(np.int64)),
    "segment_unsup25d": Label("dense", 1, lambda f: _pool(_segments_25d(f))),
    "segment_unsup2d": Label("dense", 1, lambda f: _pool(_segments_2d(f)), from_rgb=True),
    "vanishing_point": Label("vector", 2,
                             lambda f: np.stack([np.cos(4 * f.yaw), np.sin(4 * f.yaw)], 1).astype(np.float32)),
}
assert set(LABELS) == set(FEATURES)


def inputs_and_targets(name: str, frames: Frames, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The encoder's input frames (uint8, possibly corrupted) and the targets of feature ``name``."""
    label = LABELS[name]
    if label.corrupt is not None:
        return label.corrupt(frames.rgb, rng)
    return frames.rgb, label.target(frames)
