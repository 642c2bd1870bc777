"""Meshes of a building, built with trimesh: from a frozen spec, or from any mesh file.

A :class:`Scene` is what the simulator loads: a list of :class:`Part` (one textured mesh each, with
a semantic category and the room it belongs to), the floor height and, for generated buildings,
the rooms. Each part becomes one pybullet body, both its visual and its collision shape, so the
renderer and the collision checks see exactly the same geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from .buildings import SEMANTIC_CLASSES, BuildingSpec, Room

TEXTURE_METRES = 1.0  # one texture tile per metre on every surface
MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply", ".stl", ".off")


@dataclass
class Part:
    name: str
    category: str
    room: int
    texture: str | None  # a texture name of the bank, or None for a flat colour
    mesh: trimesh.Trimesh
    uvs: np.ndarray  # (n_vertices, 2)
    # Which closed solid (a box) each face belongs to, for filling floor-plan sections; None for
    # open surfaces such as scans, whose sections only block where they are drawn.
    solid_ids: np.ndarray | None = None
    color: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    # (n_vertices,) factors on the shading, interpolated across faces: the light of the room a
    # surface faces, darker toward the floor on vertical surfaces; None for uniform light.
    vertex_light: np.ndarray | None = None

    @property
    def class_id(self) -> int:
        return SEMANTIC_CLASSES.index(self.category)


@dataclass
class Scene:
    name: str
    parts: list[Part]
    floor_z: float = 0.0
    rooms: list[Room] = field(default_factory=list)
    texture_images: dict[str, np.ndarray] = field(default_factory=dict)  # for textures not in the bank


# Box faces as (axis, sign); corners are listed counter-clockwise seen from outside.
_FACE_CORNERS = {
    (0, 1): [(1, -1, -1), (1, 1, -1), (1, 1, 1), (1, -1, 1)],
    (0, -1): [(-1, 1, -1), (-1, -1, -1), (-1, -1, 1), (-1, 1, 1)],
    (1, 1): [(1, 1, -1), (-1, 1, -1), (-1, 1, 1), (1, 1, 1)],
    (1, -1): [(-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1)],
    (2, 1): [(-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)],
    (2, -1): [(-1, 1, -1), (1, 1, -1), (1, -1, -1), (-1, -1, -1)],
}


def box_arrays(center, size, yaw=0.0, floor_z=None, ceiling_z=None):
    """Vertices, faces, normals and world-projected uvs of a yawed box (24 vertices, 12 tris).

    A bottom face resting on ``floor_z`` or a top face against ``ceiling_z`` can never be seen; it
    is left out, since TinyRenderer pays for every rasterised pixel (side faces keep the box
    closed for collisions and floor-plan sections).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    half = np.asarray(size, float) / 2
    vertices, normals, uvs, faces = [], [], [], []
    for (axis, sign), corners in _FACE_CORNERS.items():
        face_z = center[2] + sign * half[2]
        if axis == 2 and any(z is not None and abs(face_z - z) < 1e-6 for z in (floor_z, ceiling_z)):
            continue
        local = np.array(corners, float) * half
        world = local @ rotation.T + center
        normal = rotation[:, axis] * sign
        u_axis, v_axis = [a for a in range(3) if a != axis]
        base = len(vertices)
        vertices.extend(world)
        normals.extend([normal] * 4)
        uvs.extend(np.stack([local[:, u_axis] + center[u_axis], local[:, v_axis] + center[v_axis]], 1) / TEXTURE_METRES)
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return np.array(vertices), np.array(faces), np.array(normals), np.array(uvs)


def quad_arrays(rect, z, facing_up):
    """A horizontal rectangle at height z, its face up (floors) or down (ceilings)."""
    x0, y0, x1, y1 = rect
    vertices = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]]) if facing_up else np.array([[0, 2, 1], [0, 3, 2]])
    normals = np.tile([0, 0, 1.0 if facing_up else -1.0], (4, 1))
    return vertices, faces, normals, vertices[:, :2] / TEXTURE_METRES


def _part(name, category, room, texture, arrays_list, closed=True) -> Part:
    vertices, faces, normals, uvs, solid_ids, offset = [], [], [], [], [], 0
    for solid, (v, f, n, uv) in enumerate(arrays_list):
        vertices.append(v)
        faces.append(f + offset)
        normals.append(n)
        uvs.append(uv)
        solid_ids.append(np.full(len(f), solid))
        offset += len(v)
    mesh = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces),
                           vertex_normals=np.concatenate(normals), process=False)
    return Part(name, category, room, texture, mesh, np.concatenate(uvs),
                np.concatenate(solid_ids) if closed else None)


FLOOR_SHADOW = 0.8  # light at the foot of a vertical surface, rising linearly to 1 at the ceiling


def room_of_points(rooms: list[Room], xy: np.ndarray) -> np.ndarray:
    """Index of the room containing each point, -1 for none."""
    index = np.full(len(xy), -1)
    for i, room in enumerate(rooms):
        x0, y0, x1, y1 = room.rect
        inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        index[inside & (index < 0)] = i
    return index


def _with_light(part: Part, rooms: list[Room], wall_height: float) -> Part:
    """The part with the light of the room each vertex faces (a vertex is moved 15 cm along its
    normal first, so a wall's two sides take their own rooms) and the falloff toward the floor."""
    mesh = part.mesh
    normals = np.asarray(mesh.vertex_normals)
    room = room_of_points(rooms, np.asarray(mesh.vertices)[:, :2] + 0.15 * normals[:, :2])
    light = np.array([r.light for r in rooms] + [1.0])[room]
    vertical = np.abs(normals[:, 2]) < 0.5
    height = np.clip(np.asarray(mesh.vertices)[:, 2] / wall_height, 0.0, 1.0)
    part.vertex_light = light * np.where(vertical, FLOOR_SHADOW + (1 - FLOOR_SHADOW) * height, 1.0)
    return part


def scene_from_spec(spec: BuildingSpec) -> Scene:
    """The meshes of a generated building: walls, one floor and one ceiling per room, furniture,
    each lit by its room (:func:`_with_light`)."""
    pad = 0.06  # floors reach under the walls so door openings have floor
    # Drawing order matters to TinyRenderer: near surfaces first make hidden pixels fail the depth
    # test early, so furniture comes first, then walls, then floors and the ceiling.
    parts = []
    for i, obj in enumerate(spec.objects):
        parts.append(_part(f"{obj.category}_{i}", obj.category, obj.room, obj.texture,
                           [box_arrays(np.array(b[:3]), b[3:6], b[6], floor_z=0.0) for b in obj.boxes]))
    parts.append(_part("walls", "wall", -1, spec.wall_texture,
                       [box_arrays(np.array(b[:3]), b[3:6], 0.0, 0.0, spec.wall_height) for b in spec.walls]))
    for i, room in enumerate(spec.rooms):
        x0, y0, x1, y1 = room.rect
        parts.append(_part(f"floor_{i}", "floor", i, room.floor_texture,
                           [quad_arrays((x0 - pad, y0 - pad, x1 + pad, y1 + pad), 0.0, True)], closed=False))
    for i, room in enumerate(spec.rooms):
        x0, y0, x1, y1 = room.rect
        parts.append(_part(f"ceiling_{i}", "ceiling", i, spec.ceiling_texture,
                           [quad_arrays((x0 - pad, y0 - pad, x1 + pad, y1 + pad), spec.wall_height, False)],
                           closed=False))
    return Scene(spec.name, [_with_light(p, spec.rooms, spec.wall_height) for p in parts], 0.0, list(spec.rooms))


def _floor_height(mesh: trimesh.Trimesh) -> float | None:
    """The lowest height holding at least a quarter of the largest upward-facing area."""
    up = mesh.face_normals[:, 2] > 0.9
    if not up.any():
        return None
    heights = mesh.triangles_center[up, 2]
    areas = mesh.area_faces[up]
    bins = np.round(heights / 0.05).astype(int)
    levels, inverse = np.unique(bins, return_inverse=True)
    level_area = np.bincount(inverse, weights=areas)
    if level_area.max() < 1.0:  # less than a square metre of floor: not a building
        return None
    first = np.flatnonzero(level_area >= 0.25 * level_area.max())[0]
    in_level = inverse == first
    return float(np.average(heights[in_level], weights=areas[in_level]))


def scene_from_mesh(path: str | Path, up_axis: str | None = None) -> Scene:
    """A building from any mesh file trimesh reads (OBJ, GLB, PLY, ...), e.g. a scanned home.

    ``up_axis`` is "z" or "y"; by default glTF files (y-up by their standard) are turned z-up and
    other files are taken as z-up. The whole mesh is one part labelled ``unlabeled``; its navigable
    floor is derived from the geometry by :mod:`midbench.envs.navgrid`.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"mesh file {str(path)!r} does not exist")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"mesh file {str(path)!r} has suffix {path.suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    if up_axis is None:
        up_axis = "y" if path.suffix.lower() in (".glb", ".gltf") else "z"
    if up_axis not in ("y", "z"):
        raise ValueError(f"up_axis {up_axis!r} is not allowed; allowed: 'y', 'z'")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many types for unreadable files
        raise ValueError(f"mesh file {str(path)!r} could not be read: {error}") from error
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh file {str(path)!r} holds no triangles")
    if len(mesh.faces) > MAX_MESH_TRIANGLES:
        raise ValueError(f"mesh file {str(path)!r} has {len(mesh.faces):,} triangles; allowed: at most "
                         f"{MAX_MESH_TRIANGLES:,} (simplify it first, e.g. with trimesh's simplify_quadric_decimation)")
    if up_axis == "y":
        mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    _check_extent(mesh, path)
    floor_z = _floor_height(mesh)
    if floor_z is None:
        raise ValueError(f"mesh file {str(path)!r} holds no floor (no upward-facing area of 1 m^2 or more)")
    uvs, texture, images = np.zeros((len(mesh.vertices), 2)), None, {}
    visual = mesh.visual
    if isinstance(visual, trimesh.visual.TextureVisuals) and visual.uv is not None:
        image = getattr(visual.material, "baseColorTexture", None) or getattr(visual.material, "image", None)
        if image is not None:
            texture = f"mesh:{path.stem}"
            images[texture] = np.asarray(image.convert("RGB"))
            uvs = np.asarray(visual.uv, float)
    part = Part(path.stem, "unlabeled", -1, texture, mesh, uvs, closed_component_ids(mesh))
    return Scene(path.stem, [part], floor_z, [], images)


MAX_MESH_TRIANGLES = 500_000  # pybullet's createVisualShape fails past about a million, after minutes and GBs
MAX_MESH_EXTENT = 500.0  # m: a building, and a navigation grid of at most 5,000 x 5,000 cells
MAX_MESH_COORDINATE = 10_000.0  # m: beyond this, float32 rendering loses centimetres


def _check_extent(mesh: trimesh.Trimesh, path: Path) -> None:
    vertices = np.asarray(mesh.vertices)
    if not np.isfinite(vertices).all():
        raise ValueError(f"mesh file {str(path)!r} has vertices that are not finite numbers (NaN or inf)")
    lo, hi = vertices.min(0), vertices.max(0)
    size = hi - lo
    if size.max() > MAX_MESH_EXTENT or np.abs(vertices).max() > MAX_MESH_COORDINATE:
        raise ValueError(
            f"mesh file {str(path)!r} spans {size[0]:.4g} x {size[1]:.4g} x {size[2]:.4g} m, from "
            f"{np.round(lo, 1).tolist()} to {np.round(hi, 1).tolist()}; allowed: at most {MAX_MESH_EXTENT:g} m "
            f"across, within {MAX_MESH_COORDINATE:g} m of the origin, in metres (a mesh in millimetres or "
            "centimetres needs scaling; one far from the origin needs centring)")


def closed_component_ids(mesh: trimesh.Trimesh) -> np.ndarray:
    """Per face, the id of its connected component if that component is closed (watertight), else -1.

    Closed pieces of a mesh file (modelled furniture, say) are filled in floor-plan sections;
    open surfaces (most scans) only block where they are drawn.
    """
    merged = mesh.copy()
    merged.merge_vertices(merge_tex=True, merge_norm=True)
    labels = trimesh.graph.connected_component_labels(merged.face_adjacency, node_count=len(merged.faces))
    edges = np.sort(merged.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    open_edge = counts[inverse.ravel()] != 2
    edge_label = np.repeat(labels, 3)
    is_open = np.bincount(edge_label[open_edge], minlength=labels.max() + 1) > 0
    return np.where(is_open[labels], -1, labels)
