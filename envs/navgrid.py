"""The navigable floor of a building, derived from its meshes, and geodesic distances on it.

A 0.1 m grid over the building's footprint. A cell is *floor* when a downward ray from the agent's
height first hits an upward-facing surface at the floor height; it is *blocked* when any
geometry crosses the agent's height band above it, found by slicing the meshes with horizontal
planes (closed solids are filled, open surfaces such as scans block where they are drawn). The
agent fits where the distance to the nearest non-free cell exceeds its radius. This works the same
for generated buildings and for any mesh file, so a scanned home gets a navigable floor too.

Geodesic distances (for SPL and reachable goals) are shortest 8-connected paths over the cells
the agent fits in (scipy's Dijkstra).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

CELL = 0.1  # m
SLICE_STEP = 0.05  # m between horizontal section planes


@dataclass
class NavGrid:
    origin: np.ndarray  # world (x, y) of cell (0, 0)'s corner
    floor: np.ndarray  # (rows, cols) bool, rows along y
    free: np.ndarray  # floor and not blocked
    clearance: np.ndarray  # metres from each cell centre to the nearest non-free cell
    fits: np.ndarray  # the agent fits: clearance > agent radius, in the largest component
    agent_radius: float

    def __post_init__(self):
        self._graph = None
        self._node_of_cell = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.floor.shape

    def to_cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        ij = np.floor((np.asarray(xy, float) - self.origin) / CELL).astype(int)
        cols = np.clip(ij[..., 0], 0, self.shape[1] - 1)
        rows = np.clip(ij[..., 1], 0, self.shape[0] - 1)
        return rows, cols

    def cell_centers(self, rows, cols) -> np.ndarray:
        return self.origin + (np.stack([cols, rows], -1) + 0.5) * CELL

    def inside(self, xy) -> bool:
        ij = np.floor((np.asarray(xy, float) - self.origin) / CELL)
        return bool(0 <= ij[0] < self.shape[1] and 0 <= ij[1] < self.shape[0])

    def fits_at(self, xy) -> bool:
        return self.inside(xy) and bool(self.fits[self.to_cell(xy)])

    def floor_area(self) -> float:
        return float(self.floor.sum()) * CELL * CELL

    def _build_graph(self):
        rows, cols = np.nonzero(self.fits)
        node = -np.ones(self.shape, int)
        node[rows, cols] = np.arange(len(rows))
        src, dst, weight = [], [], []
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r2, c2 = rows + dr, cols + dc
            ok = (r2 < self.shape[0]) & (c2 >= 0) & (c2 < self.shape[1])
            ok[ok] = node[r2[ok], c2[ok]] >= 0
            src.append(node[rows[ok], cols[ok]])
            dst.append(node[r2[ok], c2[ok]])
            weight.append(np.full(ok.sum(), CELL * np.hypot(dr, dc)))
        n = len(rows)
        self._graph = coo_matrix((np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))), (n, n)).tocsr()
        self._node_of_cell = node

    def distance_field(self, goal_mask: np.ndarray) -> np.ndarray:
        """Geodesic metres from every cell to the nearest cell of ``goal_mask`` (inf where unreachable)."""
        if self._graph is None:
            self._build_graph()
        sources = self._node_of_cell[goal_mask & self.fits]
        field = np.full(self.shape, np.inf)
        if len(sources) == 0:
            return field
        dist = dijkstra(self._graph, directed=False, indices=sources, min_only=True)
        rows, cols = np.nonzero(self.fits)
        field[rows, cols] = dist
        return field

    def disk_mask(self, center_xy, radius) -> np.ndarray:
        rows, cols = np.indices(self.shape)
        centers = self.cell_centers(rows, cols)
        return np.hypot(*(centers - center_xy).transpose(2, 0, 1)) <= radius


def _rasterize_segments(segments: np.ndarray, origin, shape) -> np.ndarray:
    """Cells touched by 2D segments (n, 2, 2), sampled at a quarter cell."""
    mask = np.zeros(shape, bool)
    if len(segments) == 0:
        return mask
    a, b = segments[:, 0], segments[:, 1]
    steps = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / (CELL / 4)).astype(int))
    seg = np.repeat(np.arange(len(segments)), steps + 1)
    t = np.concatenate([np.linspace(0, 1, s + 1) for s in steps])
    points = a[seg] + (b[seg] - a[seg]) * t[:, None]
    ij = np.floor((points - origin) / CELL).astype(int)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < shape[0])
    mask[ij[ok, 1], ij[ok, 0]] = True
    return mask


def _fill_closed_sections(segments: np.ndarray, groups: np.ndarray, origin, shape) -> np.ndarray:
    """Even-odd scanline fill of each group's closed section loops (one group = one solid, one plane)."""
    mask = np.zeros(shape, bool)
    if len(segments) == 0:
        return mask
    row_y = origin[1] + (np.arange(shape[0]) + 0.5) * CELL
    y1, y2 = segments[:, 0, 1], segments[:, 1, 1]
    lo, hi = np.minimum(y1, y2), np.maximum(y1, y2)
    first = np.searchsorted(row_y, lo, side="left")
    last = np.searchsorted(row_y, hi, side="left")  # half-open [lo, hi): vertices count once
    counts = np.maximum(last - first, 0)
    seg = np.repeat(np.arange(len(segments)), counts)
    if len(seg) == 0:
        return mask
    rows = first[seg] + np.arange(len(seg)) - np.repeat(np.cumsum(counts) - counts, counts)
    a, b = segments[seg, 0], segments[seg, 1]
    x = a[:, 0] + (row_y[rows] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    key = groups[seg] * shape[0] + rows
    order = np.lexsort((x, key))
    key, x, rows = key[order], x[order], rows[order]
    run_start = np.r_[0, np.flatnonzero(np.diff(key)) + 1]
    run_len = np.diff(np.r_[run_start, len(key)])
    position = np.arange(len(key)) - np.repeat(run_start, run_len)
    even_run = np.repeat(run_len % 2 == 0, run_len)
    starts = np.flatnonzero((position % 2 == 0) & even_run)
    c0 = np.ceil((x[starts] - origin[0]) / CELL - 0.5).astype(int)
    c1 = np.floor((x[starts + 1] - origin[0]) / CELL - 0.5).astype(int)
    ok = c1 >= c0
    diff = np.zeros((shape[0], shape[1] + 1), int)
    np.add.at(diff, (rows[starts][ok], np.clip(c0[ok], 0, shape[1])), 1)
    np.add.at(diff, (rows[starts][ok], np.clip(c1[ok] + 1, 0, shape[1])), -1)
    return np.cumsum(diff, axis=1)[:, :-1] > 0


def _blocked_cells(parts, floor_z, agent_height, origin, shape) -> np.ndarray:
    meshes, solid_ids, offset = [], [], 0
    for part in parts:
        meshes.append(part.mesh)
        ids = np.full(len(part.mesh.faces), -1) if part.solid_ids is None else np.asarray(part.solid_ids)
        solid_ids.append(np.where(ids >= 0, ids + offset, -1))
        offset += int(ids.max()) + 1 if (ids >= 0).any() else 0
    mesh = trimesh.util.concatenate(meshes)
    solid_ids = np.concatenate(solid_ids)
    # Offset so that no plane runs exactly through the typical box faces of the generator.
    heights = floor_z + np.arange(SLICE_STEP, agent_height + 1e-9, SLICE_STEP) + 0.0131
    blocked = np.zeros(shape, bool)
    all_segments, all_groups = [], []
    for k, h in enumerate(heights):
        segments, faces = trimesh.intersections.mesh_plane(mesh, [0, 0, 1], [0, 0, h], return_faces=True)
        if len(segments) == 0:
            continue
        segments = segments[:, :, :2]
        blocked |= _rasterize_segments(segments, origin, shape)
        solid = solid_ids[faces]
        closed = solid >= 0
        all_segments.append(segments[closed])
        all_groups.append(solid[closed] * len(heights) + k)
    if all_segments:
        blocked |= _fill_closed_sections(np.concatenate(all_segments), np.concatenate(all_groups), origin, shape)
    return blocked


def build_navgrid(parts, floor_z: float, ray_hits, agent_radius: float, agent_height: float) -> NavGrid:
    """Derive the navigable floor of ``parts`` (a building's :class:`~midbench.envs.meshes.Part` list).

    ``ray_hits(starts, ends)`` returns, per ray, the hit position (n, 3) and normal (n, 3), NaN for
    a miss; the simulator provides it from pybullet.
    """
    lo = np.min([p.mesh.bounds[0, :2] for p in parts], axis=0) - 2 * CELL
    hi = np.max([p.mesh.bounds[1, :2] for p in parts], axis=0) + 2 * CELL
    shape = tuple(np.ceil((hi - lo) / CELL).astype(int)[::-1])
    rows, cols = np.indices(shape)
    xy = (lo + (np.stack([cols, rows], -1) + 0.5) * CELL).reshape(-1, 2)
    # From the top of the agent down: a first hit above the floor (a table top, a bed) is no floor.
    starts = np.column_stack([xy, np.full(len(xy), floor_z + agent_height)])
    ends = np.column_stack([xy, np.full(len(xy), floor_z - 0.3)])
    hit, normal = ray_hits(starts, ends)
    floor = (np.abs(hit[:, 2] - floor_z) < 0.1) & (normal[:, 2] > 0.7)
    floor = floor.reshape(shape)
    free = floor & ~_blocked_cells(parts, floor_z, agent_height, lo, shape)
    clearance = ndimage.distance_transform_edt(free) * CELL - CELL / 2
    fits = clearance > agent_radius + 0.02
    labels, count = ndimage.label(fits, structure=np.ones((3, 3)))
    if count > 1:
        largest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
        fits = labels == largest
    return NavGrid(lo, floor, free, clearance, fits, agent_radius)
