"""MidBench's CPU rasteriser: textured triangles, z-buffer, one fixed light shading each face,
times a light per vertex interpolated across the face (the rooms' light, falloff toward the
floor: see ``meshes.py``), compiled by numba.

Why not pybullet's TinyRenderer (still available as ``renderer="tiny"``): it pays for every
covered pixel, overdraw included, and on this project's 2-core machine
``midbench bench --envs MidNav-v0 --resolutions 64 --renderer tiny`` spends about ten times
longer rendering a step than ``--renderer raster`` (docs/performance.md has the figures). This rasteriser
does the same job: pinhole camera, near-plane clipping, back-face culling, perspective-correct
texture coordinates, and one of two texture filters (``FILTERS``):

- ``nearest``: the nearest texel of the full-size texture (benchmark 1.0's pixels). Distant
  surfaces alias: their texels are far smaller than a pixel, and a 1 cm move changes which texel
  a pixel samples.
- ``mipmap``: a prefiltered pyramid per texture (2 x 2 box averages down to 1 x 1); each pixel
  takes the nearest texel of the level whose texels match its footprint (the screen-space
  derivatives of the perspective-correct texture coordinates, computed exactly from each
  triangle's plane equations). Bilinear sampling of magnified texels was tried and dropped: at
  64 x 64, where most close-up views are magnified, ``midbench bench --envs MidNav-v0`` profiled
  217 us of rendering a step with it against 152 without.

Determinism: float64 arithmetic with no fast-math, so the same scene and pose give the same bytes
in every process; pixel centres are sampled at (i + 0.5, j + 0.5).

Conventions: world z up; the camera looks along its yaw in the ground plane. Camera frame:
x right, y up, z forward (depth). Triangles are counter-clockwise seen from their front.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

BACKGROUND = 255
FILTERS = ("nearest", "mipmap")
LIGHT = np.array([0.35, 0.55, 0.76])  # unit vector towards the light
AMBIENT, DIFFUSE = 0.62, 0.38


def face_shades(normals: np.ndarray) -> np.ndarray:
    """Fixed directional light: ambient plus Lambert, per triangle (world-space unit normals)."""
    return AMBIENT + DIFFUSE * np.abs(normals @ LIGHT)


@njit(cache=True)
def _wrap(i, n):
    """i modulo n (non-negative), a bit mask when n is a power of two: an integer division costs
    more than the rest of a texel fetch."""
    return i & (n - 1) if n & (n - 1) == 0 else i % n


@njit(cache=True)
def _gradient(inv_area, x0, y0, x1, y1, x2, y2, a):
    """(d/dx, d/dy) on screen of the attribute interpolated linearly from the vertex values ``a``."""
    dx = -((y2 - y1) * a[0] + (y0 - y2) * a[1] + (y1 - y0) * a[2]) * inv_area
    dy = ((x2 - x1) * a[0] + (x0 - x2) * a[1] + (x1 - x0) * a[2]) * inv_area
    return dx, dy


@njit(cache=True)
def _raster_triangle(p, q, iz, uz, vz, sz, flat, tri, tex_id, color, mip, mip_off, mip_shape, mip_levels, filtering,
                     rgb, depth, ids, n):
    """Rasterise one screen-space triangle (already clipped, front-facing): its shade is ``flat``
    when the face is lit uniformly (flat >= 0), else interpolated from the vertex shades over
    depth ``sz`` (perspective-correct)."""
    x0, y0, x1, y1, x2, y2 = p[0], q[0], p[1], q[1], p[2], q[2]
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    if area <= 0.0:
        return
    inv_area = 1.0 / area
    mipmapped = tex_id >= 0 and filtering == 1
    if mipmapped:
        diz_x, diz_y = _gradient(inv_area, x0, y0, x1, y1, x2, y2, iz)
        duz_x, duz_y = _gradient(inv_area, x0, y0, x1, y1, x2, y2, uz)
        dvz_x, dvz_y = _gradient(inv_area, x0, y0, x1, y1, x2, y2, vz)
    if tex_id >= 0:
        tex_h, tex_w, top = mip_shape[tex_id, 0, 0], mip_shape[tex_id, 0, 1], mip_levels[tex_id] - 1
    shade = flat
    c0 = max(0, int(math.floor(min(x0, min(x1, x2)))))
    c1 = min(n - 1, int(math.ceil(max(x0, max(x1, x2)))))
    r0 = max(0, int(math.floor(min(y0, min(y1, y2)))))
    r1 = min(n - 1, int(math.ceil(max(y0, max(y1, y2)))))
    for r in range(r0, r1 + 1):
        py = r + 0.5
        for c in range(c0, c1 + 1):
            px = c + 0.5
            w0 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1)
            w1 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2)
            w2 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)
            if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                continue
            b0, b1, b2 = w0 * inv_area, w1 * inv_area, w2 * inv_area
            inv_z = b0 * iz[0] + b1 * iz[1] + b2 * iz[2]
            z = 1.0 / inv_z
            if z >= depth[r, c]:
                continue
            depth[r, c] = z
            ids[r, c] = tri
            if flat < 0.0:
                shade = (b0 * sz[0] + b1 * sz[1] + b2 * sz[2]) * z
            if tex_id >= 0:
                u = (b0 * uz[0] + b1 * uz[1] + b2 * uz[2]) * z
                v = (b0 * vz[0] + b1 * vz[1] + b2 * vz[2]) * z
                level = 0
                if mipmapped:
                    # texture coordinates per screen pixel: d(uz / iz) = (d uz - u d iz) / iz
                    ux, uy = (duz_x - u * diz_x) * z, (duz_y - u * diz_y) * z
                    vx, vy = (dvz_x - v * diz_x) * z, (dvz_y - v * diz_y) * z
                    footprint = max((ux * tex_w) ** 2 + (vx * tex_h) ** 2, (uy * tex_w) ** 2 + (vy * tex_h) ** 2)
                    bound = 2.0  # the nearest level: footprint above (2^(level - 1/2))^2 texels
                    while footprint > bound and level < top:
                        level += 1
                        bound *= 4.0
                off, h, w = mip_off[tex_id, level], mip_shape[tex_id, level, 0], mip_shape[tex_id, level, 1]
                i = off + (_wrap(int(math.floor(v * h)), h) * w + _wrap(int(math.floor(u * w)), w)) * 3
                for k in range(3):
                    rgb[r, c, k] = np.uint8(min(255.0, mip[i + k] * shade))
            else:
                for k in range(3):
                    rgb[r, c, k] = np.uint8(min(255.0, color[k] * shade))


@njit(cache=True)
def _clip_near(cam, uv, shade, near, out_cam, out_uv, out_shade):
    """Sutherland-Hodgman clip of a triangle against z >= near; returns the vertex count (0-4)."""
    count = 0
    for i in range(3):
        j = (i + 1) % 3
        zi, zj = cam[i, 2], cam[j, 2]
        if zi >= near:
            out_cam[count] = cam[i]
            out_uv[count] = uv[i]
            out_shade[count] = shade[i]
            count += 1
        if (zi >= near) != (zj >= near):
            t = (near - zi) / (zj - zi)
            out_cam[count] = cam[i] + t * (cam[j] - cam[i])
            out_uv[count] = uv[i] + t * (uv[j] - uv[i])
            out_shade[count] = shade[i] + t * (shade[j] - shade[i])
            count += 1
    return count


@njit(cache=True)
def render(vertices, uvs, tex_ids, colors, shades, mip, mip_off, mip_shape, mip_levels, filtering, eye, yaw, n,
           tan_half_fov, near, far):
    """Render the triangles (T, 3, 3) from a camera at ``eye`` facing ``yaw``; textures are the
    pyramids packed by :func:`_packed_pyramids` (level 0 alone for ``nearest``), ``filtering`` is
    the index of the texture filter in :data:`FILTERS`.

    Returns rgb (n, n, 3) uint8, depth (n, n) float64 (distance along the view axis, inf where
    nothing was hit) and ids (n, n) int32 (triangle index, -1 where nothing was hit).
    """
    rgb = np.full((n, n, 3), BACKGROUND, np.uint8)
    depth = np.full((n, n), np.inf)
    ids = np.full((n, n), -1, np.int32)
    focal = 0.5 * n / tan_half_fov
    cy, sy = math.cos(yaw), math.sin(yaw)
    cam = np.empty((3, 3))
    clipped = np.empty((4, 3))
    clipped_uv = np.empty((4, 2))
    sx = np.empty(3)
    syy = np.empty(3)
    iz = np.empty(3)
    uz = np.empty(3)
    vz = np.empty(3)
    sz = np.empty(3)
    clipped_shade = np.empty(4)
    for t in range(vertices.shape[0]):
        for i in range(3):
            dx = vertices[t, i, 0] - eye[0]
            dy = vertices[t, i, 1] - eye[1]
            cam[i, 0] = dx * sy - dy * cy  # right
            cam[i, 1] = vertices[t, i, 2] - eye[2]  # up
            cam[i, 2] = dx * cy + dy * sy  # forward
        # Frustum culling: skip a triangle wholly beyond one plane.
        if cam[0, 2] < near and cam[1, 2] < near and cam[2, 2] < near:
            continue
        if cam[0, 2] > far and cam[1, 2] > far and cam[2, 2] > far:
            continue
        outside = False
        for axis in range(2):
            for sign in (-1.0, 1.0):
                if (sign * cam[0, axis] > tan_half_fov * cam[0, 2] and sign * cam[1, axis] > tan_half_fov * cam[1, 2]
                        and sign * cam[2, axis] > tan_half_fov * cam[2, 2]):
                    outside = True
        if outside:
            continue
        count = _clip_near(cam, uvs[t], shades[t], near, clipped, clipped_uv, clipped_shade)
        flat = shades[t, 0] if shades[t, 0] == shades[t, 1] and shades[t, 1] == shades[t, 2] else -1.0
        for k in range(1, count - 1):
            for m, vi in enumerate((0, k, k + 1)):
                z = clipped[vi, 2]
                sx[m] = 0.5 * n + focal * clipped[vi, 0] / z
                syy[m] = 0.5 * n - focal * clipped[vi, 1] / z
                iz[m] = 1.0 / z
                uz[m] = clipped_uv[vi, 0] / z
                vz[m] = clipped_uv[vi, 1] / z
                sz[m] = clipped_shade[vi] / z
            # Counter-clockwise in the world is clockwise on screen (rows grow downwards).
            sx[1], sx[2] = sx[2], sx[1]
            syy[1], syy[2] = syy[2], syy[1]
            iz[1], iz[2] = iz[2], iz[1]
            uz[1], uz[2] = uz[2], uz[1]
            vz[1], vz[2] = vz[2], vz[1]
            sz[1], sz[2] = sz[2], sz[1]
            _raster_triangle(sx, syy, iz, uz, vz, sz, flat, t, tex_ids[t], colors[t], mip, mip_off, mip_shape,
                             mip_levels, filtering, rgb, depth, ids, n)
    return rgb, depth, ids


def mip_pyramid(image: np.ndarray, depth: int | None = None) -> list[np.ndarray]:
    """Levels of an (h, w, 3) texture, full size first, each a 2 x 2 box average of the one before
    (an odd last row or column is dropped; a side of 1 stays 1), down to 1 x 1 or to ``depth``
    levels; float32 in 0-255 (a uint8 texel is exact in it)."""
    levels = [image.astype(np.float32)]
    while max(levels[-1].shape[:2]) > 1 and (depth is None or len(levels) < depth):
        a = levels[-1]
        if a.shape[0] > 1:
            a = 0.5 * (a[0:a.shape[0] // 2 * 2:2] + a[1:a.shape[0] // 2 * 2:2])
        if a.shape[1] > 1:
            a = 0.5 * (a[:, 0:a.shape[1] // 2 * 2:2] + a[:, 1:a.shape[1] // 2 * 2:2])
        levels.append(a)
    return levels


def _packed_pyramids(images: list[np.ndarray], depth: int | None = None) -> dict:
    """Every texture's pyramid (or its first ``depth`` levels) in one flat float32 buffer, with
    offsets and shapes per level."""
    pyramids = [mip_pyramid(image, depth) for image in images] or [mip_pyramid(np.zeros((1, 1, 3), np.uint8))]
    depth = max(len(p) for p in pyramids)
    offsets = np.zeros((len(pyramids), depth), np.int64)
    shapes = np.ones((len(pyramids), depth, 2), np.int64)
    parts, start = [], 0
    for t, pyramid in enumerate(pyramids):
        for level, image in enumerate(pyramid):
            offsets[t, level], shapes[t, level] = start, image.shape[:2]
            parts.append(image.ravel())
            start += image.size
    levels = np.array([len(p) for p in pyramids], np.int64)
    return {"mip": np.concatenate(parts), "mip_off": offsets, "mip_shape": shapes, "mip_levels": levels}


class RasterScene:
    """The triangles, textures and per-triangle body ids that :func:`render` draws, with one of
    the texture filters of :data:`FILTERS`."""

    def __init__(self, filtering: str = "nearest"):
        if filtering not in FILTERS:
            raise ValueError(f"texture filter {filtering!r} is not allowed; allowed: {', '.join(FILTERS)}")
        self.filtering = filtering
        self._chunks = []  # (vertices, uvs, texture index, colour, shades, body)
        self._texture_list: list[np.ndarray] = []
        self._texture_index: dict[str, int] = {}
        self._arrays = None
        self._body_slices: dict[int, slice] = {}
        self._body_local: dict[int, np.ndarray] = {}
        self._body_light: dict[int, np.ndarray] = {}

    def texture(self, name: str, image: np.ndarray) -> int:
        if name not in self._texture_index:
            self._texture_index[name] = len(self._texture_list)
            self._texture_list.append(np.ascontiguousarray(image[..., :3], np.uint8))
            self._arrays = None
        return self._texture_index[name]

    def add_mesh(self, body: int, mesh, uvs: np.ndarray, texture: int, color, vertex_light=None) -> None:
        """A body's triangles; ``vertex_light`` (n_vertices,) multiplies the face shading per vertex."""
        faces = np.asarray(mesh.faces)
        light = np.ones(len(mesh.vertices)) if vertex_light is None else np.asarray(vertex_light, float)
        self._chunks.append((np.asarray(mesh.vertices, float)[faces], np.asarray(uvs, float)[faces], texture,
                             np.asarray(color[:3], float) * 255, face_shades(np.asarray(mesh.face_normals)), body,
                             light[faces]))
        self._body_local[body] = np.asarray(mesh.vertices, float)[faces]
        self._arrays = None

    def move_body(self, body: int, position, yaw: float) -> None:
        """Place a body's mesh (given in its own frame) at ``position`` turned by ``yaw``."""
        arrays = self._build()
        c, s = math.cos(yaw), math.sin(yaw)
        rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        world = self._body_local[body] @ rotation.T + np.asarray(position, float)
        arrays["vertices"][self._body_slices[body]] = world
        normals = np.cross(world[:, 1] - world[:, 0], world[:, 2] - world[:, 0])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        arrays["shades"][self._body_slices[body]] = face_shades(normals)[:, None] * self._body_light[body]
        arrays["normals"][self._body_slices[body]] = normals

    def _build(self) -> dict:
        if self._arrays is None:
            start = 0
            for chunk in self._chunks:
                self._body_slices[chunk[5]] = slice(start, start + len(chunk[0]))
                self._body_light[chunk[5]] = chunk[6]
                start += len(chunk[0])
            self._arrays = {
                "vertices": np.ascontiguousarray(np.concatenate([c[0] for c in self._chunks])),
                "uvs": np.ascontiguousarray(np.concatenate([c[1] for c in self._chunks])),
                "tex_ids": np.concatenate([np.full(len(c[0]), c[2], np.int64) for c in self._chunks]),
                "colors": np.concatenate([np.tile(c[3], (len(c[0]), 1)) for c in self._chunks]),
                "shades": np.concatenate([c[4][:, None] * c[6] for c in self._chunks]),  # (T, 3) per vertex
                "bodies": np.concatenate([np.full(len(c[0]), c[5], np.int64) for c in self._chunks]),
                **_packed_pyramids(self._texture_list, None if self.filtering == "mipmap" else 1),
            }
            v = self._arrays["vertices"]
            normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
            self._arrays["normals"] = normals / (np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12)
        return self._arrays

    def draw(self, eye, yaw: float, n: int, tan_half_fov: float, near: float, far: float):
        a = self._build()
        return render(a["vertices"], a["uvs"], a["tex_ids"], a["colors"], a["shades"], a["mip"], a["mip_off"],
                      a["mip_shape"], a["mip_levels"], FILTERS.index(self.filtering), np.asarray(eye, float),
                      float(yaw), n, tan_half_fov, near, far)

    def triangle_bodies(self) -> np.ndarray:
        return self._build()["bodies"]

    def triangle_normals(self) -> np.ndarray:
        """World-space unit normals per triangle, kept up to date as bodies move."""
        return self._build()["normals"]
