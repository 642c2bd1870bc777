"""The pybullet world of one environment: a building, a kinematic agent and its camera.

One ``pybullet.DIRECT`` client per simulator (so several live in one process). Every building part
is one static body whose visual and collision shapes are the same mesh. The agent is a collision
cylinder moved kinematically: a move is tried, checked against the bodies whose bounding boxes it
touches (``getClosestPoints``), and undone when it would intersect them; a blocked move counts as a
collision. The camera renders with MidBench's CPU rasteriser (:mod:`.raster`, the default and the
benchmark's pixels) or pybullet's TinyRenderer (``renderer="tiny"``); both are CPU-only and
deterministic. Label renders (depth, normals, semantics, rooms) are for the feature bank and never
part of a policy's observation.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

from .buildings import ROOM_TYPES, SEMANTIC_CLASSES, data_path
from .meshes import Part, Scene, box_arrays
from .navgrid import NavGrid, build_navgrid
from .pose import Pose
from .raster import RasterScene
from .tasks import CRATE_SIZE, DEFAULT_RESOLUTION, check_resolution


def _import_pybullet_quietly():
    """pybullet prints "pybullet build time: ..." on standard error when imported, into every
    command's output; that line goes to /dev/null instead (an import error is still raised)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


pybullet = _import_pybullet_quietly()

FORWARD_STEP = 0.10  # m (paper)
TURN_STEP = 0.24  # rad (paper)
AGENT_RADIUS = 0.18
AGENT_HEIGHT = 1.0
AGENT_LIFT = 0.08  # the collision cylinder floats this far above the floor: bumps are not walls
CAMERA_HEIGHT = 0.8
VERTICAL_FOV = 75.0  # degrees; square images, so the horizontal FOV is the same
NEAR, FAR = 0.05, 30.0
SCAN_RANGE = 1.5  # m (paper)
SCAN_SAMPLES = 16  # the scanner reads a 16 x 16 grid of depth pixels from its strip of the image
RAY_BATCH = 16_000  # pybullet takes at most 16 x 1024 rays a batch
# "raster": MidBench's rasteriser (the benchmark's pixels); "tiny": pybullet's TinyRenderer.
RENDERERS = ("raster", "tiny")
TEXTURE_FILTER = "mipmap"  # the raster's texture filter (raster.FILTERS; benchmark 1.0 sampled the nearest texel)


def check_renderer(renderer) -> str:
    if renderer not in RENDERERS:
        raise ValueError(f"renderer {renderer!r} is not allowed; allowed: {', '.join(map(repr, RENDERERS))}")
    return renderer



class Simulator:
    def __init__(self, scene: Scene, resolution: int = DEFAULT_RESOLUTION, renderer: str = "raster",
                 texture_filter: str = TEXTURE_FILTER, navgrid: NavGrid | None = None):
        """``navgrid``: the scene's navigable floor when it is already known (derived from the same
        parts it is the same grid: :mod:`.sim_pool` keeps one a building), else derived here."""
        self.scene = scene
        self.navgrid = navgrid
        self.resolution = check_resolution(resolution)
        self.renderer = check_renderer(renderer)
        self.raster = RasterScene(texture_filter)
        self.client = pybullet.connect(pybullet.DIRECT)
        # Only TinyRenderer reads textures from files; a raster-only process (every worker of a sweep, which
        # exits without running finalizers) must not leave a folder behind.
        self._texture_dir = tempfile.TemporaryDirectory(prefix="midbench-textures-") if renderer == "tiny" else None
        self._textures: dict[str, int] = {}
        self.body_class: dict[int, int] = {}  # pybullet body id -> semantic class id
        self.crate = None
        self.agent = -1  # created after the navigable floor is found, so floor rays cannot hit it
        self._class_lut = None
        self._scan_samples: dict[int, tuple] = {}  # resolution -> scan_samples(resolution)
        try:
            self._build_world()
        except BaseException:
            self.close()  # a failed construction must not keep its pybullet client
            raise

    def _build_world(self) -> None:
        self.bodies = [self._load_part(part) for part in self.scene.parts]
        if self.navgrid is None:
            self.navgrid = build_navgrid(self.scene.parts, self.scene.floor_z, self.ray_hits, AGENT_RADIUS,
                                         AGENT_HEIGHT)
        self.agent = self._call(pybullet.createMultiBody, 0, self._call(
            pybullet.createCollisionShape, pybullet.GEOM_CYLINDER, radius=AGENT_RADIUS,
            height=AGENT_HEIGHT - AGENT_LIFT), -1)
        # TinyRenderer draws collision-only bodies; a fully transparent one it skips.
        self._call(pybullet.changeVisualShape, self.agent, -1, rgbaColor=[0, 0, 0, 0])
        self._projection = self._call(pybullet.computeProjectionMatrixFOV, VERTICAL_FOV, 1.0, NEAR, FAR)
        self._tan_half_fov = math.tan(math.radians(VERTICAL_FOV) / 2)

    def _call(self, fn, *args, **kwargs):
        return fn(*args, physicsClientId=self.client, **kwargs)

    # --- loading -------------------------------------------------------------------------------
    def _texture(self, name: str) -> tuple[int, int]:
        """(pybullet texture id, raster texture index) of a bank or scene texture."""
        if name not in self._textures:
            if name in self.scene.texture_images:
                image = self.scene.texture_images[name]
                path = None  # the raster takes the image itself; only TinyRenderer loads a file
                if self._texture_dir is not None:
                    path = Path(self._texture_dir.name) / f"{len(self._textures)}.png"
                    Image.fromarray(image).save(path)
            else:
                path = data_path("textures", f"{name}.png")
                if not path.is_file():
                    raise ValueError(f"texture {name!r} is not in the texture bank ({path.parent})")
                image = np.asarray(Image.open(path).convert("RGB"))
            # TinyRenderer samples rows bottom-up: flip so both renderers show the same orientation.
            tiny = self._call(pybullet.loadTexture, str(path)) if self.renderer == "tiny" else -1
            self._textures[name] = (tiny, self.raster.texture(name, image[::-1]))
        return self._textures[name]

    def _load_body(self, mesh, uvs, texture, color, class_id, vertex_light=None) -> int:
        vertices = mesh.vertices.tolist()
        indices = mesh.faces.ravel().tolist()
        visual = -1  # pybullet's visual shapes serve TinyRenderer only (and leak memory in pybullet 3.2.7)
        if self.renderer == "tiny":
            visual = self._call(pybullet.createVisualShape, pybullet.GEOM_MESH, vertices=vertices, indices=indices,
                                uvs=uvs.tolist(), normals=mesh.vertex_normals.tolist(), rgbaColor=list(color))
        collision = self._call(pybullet.createCollisionShape, pybullet.GEOM_MESH, vertices=vertices,
                               indices=indices, flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH)
        body = self._call(pybullet.createMultiBody, 0, collision, visual)
        raster_texture = -1
        if texture is not None:
            tiny_texture, raster_texture = self._texture(texture)
            if self.renderer == "tiny":
                self._call(pybullet.changeVisualShape, body, -1, textureUniqueId=tiny_texture, rgbaColor=[1, 1, 1, 1])
        self.raster.add_mesh(body, mesh, uvs, raster_texture, color if texture is None else (1, 1, 1, 1), vertex_light)
        self.body_class[body] = class_id
        return body

    def _load_part(self, part: Part) -> int:
        return self._load_body(part.mesh, part.uvs, part.texture, part.color, part.class_id, part.vertex_light)

    def add_crate(self) -> None:
        """The MidNav target: a wooden crate, identical in every building (added once)."""
        if self.crate is not None:
            self.park_crate()
            return
        v, f, n, uv = box_arrays(np.zeros(3), [CRATE_SIZE] * 3)
        mesh = trimesh.Trimesh(v, f, vertex_normals=n, process=False)
        crate_class = SEMANTIC_CLASSES.index("crate")
        self.crate = self._load_body(mesh, uv / CRATE_SIZE + 0.5, "crate", (1, 1, 1, 1), crate_class)
        self._class_lut = None
        self.park_crate()

    def park_crate(self) -> None:
        """Put the crate (if any) out of the way, where it waits until an episode places it."""
        if self.crate is not None:
            self.place_crate(-1000.0, -1000.0, 0.0)

    def place_crate(self, x: float, y: float, yaw: float) -> None:
        quaternion = pybullet.getQuaternionFromEuler([0, 0, yaw])
        z = self.scene.floor_z + CRATE_SIZE / 2
        self._call(pybullet.resetBasePositionAndOrientation, self.crate, [x, y, z], quaternion)
        self.raster.move_body(self.crate, [x, y, z], yaw)

    def close(self) -> None:
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None
        if self._texture_dir is not None:
            self._texture_dir.cleanup()

    # --- motion --------------------------------------------------------------------------------
    def collides(self, x: float, y: float) -> bool:
        """Would the agent's cylinder at (x, y) intersect the building or the crate?"""
        z = self.scene.floor_z + AGENT_LIFT + (AGENT_HEIGHT - AGENT_LIFT) / 2
        self._call(pybullet.resetBasePositionAndOrientation, self.agent, [x, y, z], [0, 0, 0, 1])
        lo, hi = self._call(pybullet.getAABB, self.agent)
        for body, _link in self._call(pybullet.getOverlappingObjects, lo, hi) or ():
            if body != self.agent and self._call(pybullet.getClosestPoints, self.agent, body, 0.0):
                return True
        return False

    def step_pose(self, pose: Pose, action: int) -> tuple[Pose, bool]:
        """The pose after ``action`` (0 forward, 1 left, 2 right) and whether it was blocked."""
        if action == 0:
            moved = pose.forward(FORWARD_STEP)
            if self.collides(moved.x, moved.y):
                return pose, True
            return moved, False
        return pose.turned(TURN_STEP if action == 1 else -TURN_STEP), False

    # --- camera --------------------------------------------------------------------------------
    def _eye(self, pose: Pose) -> list[float]:
        return [pose.x, pose.y, self.scene.floor_z + CAMERA_HEIGHT]

    def _tiny_camera(self, pose: Pose, flags: int):
        eye = self._eye(pose)
        target = [pose.x + math.cos(pose.yaw), pose.y + math.sin(pose.yaw), eye[2]]
        view = self._call(pybullet.computeViewMatrix, eye, target, [0, 0, 1])
        n = self.resolution
        return self._call(pybullet.getCameraImage, n, n, view, self._projection,
                          renderer=pybullet.ER_TINY_RENDERER, flags=flags, shadow=0)

    def _raster_camera(self, pose: Pose):
        return self.raster.draw(self._eye(pose), pose.yaw, self.resolution, self._tan_half_fov, NEAR, FAR)

    def render_rgb(self, pose: Pose) -> np.ndarray:
        """The first-person RGB frame, (H, W, 3) uint8, a fresh array."""
        if self.renderer == "raster":
            return self._raster_camera(pose)[0]
        rgba = self._tiny_camera(pose, pybullet.ER_NO_SEGMENTATION_MASK)[2]
        return np.ascontiguousarray(np.asarray(rgba, np.uint8).reshape(self.resolution, self.resolution, 4)[..., :3])

    def render_rgb_depth(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """The RGB frame and its depth image (metres along the view axis, FAR where nothing is hit)."""
        if self.renderer == "raster":
            rgb, depth, _ = self._raster_camera(pose)
            return rgb, np.minimum(depth, FAR)
        n = self.resolution
        _, _, rgba, zbuffer, _ = self._tiny_camera(pose, pybullet.ER_NO_SEGMENTATION_MASK)
        zbuffer = np.asarray(zbuffer, np.float64).reshape(n, n)
        rgb = np.ascontiguousarray(np.asarray(rgba, np.uint8).reshape(n, n, 4)[..., :3])
        return rgb, FAR * NEAR / (FAR - (FAR - NEAR) * zbuffer)

    def scan(self, pose: Pose, depth: np.ndarray) -> np.ndarray:
        """The exploration scanner (paper): world (x, y) of the points seen up to SCAN_RANGE ahead.

        The points are the depth image's strip from the middle row to the bottom, central half of
        the columns, read at a fixed 16 x 16 grid of image positions (so every resolution scans the
        same directions to within a pixel), back-projected and kept within 1.5 m horizontally.
        """
        rows, cols, _ = self.scan_samples(depth.shape[0])
        points = self._camera_points(depth[np.ix_(rows, cols)], rows, cols).reshape(-1, 3)
        keep = np.hypot(points[:, 0], points[:, 2]) <= SCAN_RANGE
        return self._camera_to_world_xy(pose, points[keep])

    def scan_samples(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The image rows and columns :meth:`scan` reads at resolution ``n`` (int64, read-only) and
        the columns' view tangents (:meth:`_tangents`), made once a resolution."""
        if n not in self._scan_samples:
            fractions = (np.arange(SCAN_SAMPLES) + 0.5) / SCAN_SAMPLES
            rows = np.minimum(n - 1, (n / 2 + fractions * n / 2).astype(np.int64))
            cols = np.minimum(n - 1, (n / 4 + fractions * n / 2).astype(np.int64))
            samples = rows, cols, self._tangents(cols, n)
            for array in samples:
                array.flags.writeable = False
            self._scan_samples[n] = samples
        return self._scan_samples[n]

    def _class_table(self) -> np.ndarray:
        if self._class_lut is None:
            lut = np.zeros(max(self.body_class) + 2, np.uint8)
            for body, class_id in self.body_class.items():
                lut[body + 1] = class_id
            self._class_lut = lut
        return self._class_lut

    def _tiny_labels(self, pose: Pose):
        n = self.resolution
        _, _, rgba, zbuffer, segmentation = self._tiny_camera(pose, 0)
        zbuffer = np.asarray(zbuffer, np.float64).reshape(n, n)
        depth = FAR * NEAR / (FAR - (FAR - NEAR) * zbuffer)
        seg = np.asarray(segmentation, np.int64).reshape(n, n)
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        points = self._camera_points(depth)
        normal = np.cross(np.gradient(points, axis=1), np.gradient(points, axis=0))
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True) + 1e-12
        rgb = np.ascontiguousarray(np.asarray(rgba, np.uint8).reshape(n, n, 4)[..., :3])
        return rgb, depth, body, normal

    def _raster_labels(self, pose: Pose):
        rgb, depth, triangle = self._raster_camera(pose)
        hit = triangle >= 0
        body = np.where(hit, self.raster.triangle_bodies()[np.maximum(triangle, 0)], -1)
        world = self.raster.triangle_normals()[np.maximum(triangle, 0)]
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        right = world[..., 0] * s - world[..., 1] * c
        forward = world[..., 0] * c + world[..., 1] * s
        normal = np.where(hit[..., None], np.stack([right, world[..., 2], -forward], -1), 0.0)
        return rgb, np.where(hit, depth, FAR), body, normal

    def _camera_points(self, depth: np.ndarray, rows=None, cols=None) -> np.ndarray:
        """Camera-frame points (OpenGL convention: x right, y up, z backwards) of a depth image,
        or of the pixels at ``rows`` x ``cols`` when ``depth`` holds only those."""
        n = self.resolution
        rows = np.arange(n) if rows is None else rows
        cols = np.arange(n) if cols is None else cols
        u, v = np.meshgrid(self._tangents(cols, n), -self._tangents(rows, n))
        return np.stack([u * depth, v * depth, -depth], -1)

    def _tangents(self, index: np.ndarray, n: int) -> np.ndarray:
        """Of the view angles of pixel centres ``index`` at resolution ``n``: -tan(fov / 2) to tan(fov / 2)."""
        return ((index + 0.5) / n * 2 - 1) * self._tan_half_fov

    def render_labels(self, pose: Pose) -> dict[str, np.ndarray]:
        """What the simulator knows about each pixel, for training the feature bank.

        Returns rgb (H, W, 3) uint8; depth_zbuffer and depth_euclidean (H, W) float32 metres
        (FAR where nothing was hit); normal (H, W, 3) float32 unit vectors in the camera frame
        (x right, y up, z backwards); segment_semantic (H, W) uint8 ids of
        :data:`SEMANTIC_CLASSES`; room (H, W) int16 room index (-1 none); room_type (H, W) int16
        index of :data:`ROOM_TYPES` (-1 none); camera_room_type, the type of the camera's room.
        """
        rgb, depth, body, normal = (self._raster_labels if self.renderer == "raster" else self._tiny_labels)(pose)
        semantic = self._class_table()[np.clip(body + 1, 0, None)]
        points = self._camera_points(depth)
        room = self.room_index(self._camera_to_world_xy(pose, points))
        room_type = self._room_type_ids()[room + 1]
        camera_room = self.room_index(np.array([[pose.x, pose.y]]))[0]
        return {
            "rgb": rgb,
            "depth_zbuffer": depth.astype(np.float32),
            "depth_euclidean": np.linalg.norm(points, axis=-1).astype(np.float32),
            "normal": normal.astype(np.float32),
            "segment_semantic": semantic,
            "room": room.astype(np.int16),
            "room_type": room_type.astype(np.int16),
            "camera_room_type": np.int16(self._room_type_ids()[camera_room + 1]),
        }

    def _camera_to_world_xy(self, pose: Pose, points: np.ndarray) -> np.ndarray:
        forward = -points[..., 2]
        right = points[..., 0]
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        return np.stack([pose.x + forward * c + right * s, pose.y + forward * s - right * c], -1)

    def _room_type_ids(self) -> np.ndarray:
        return np.array([-1] + [ROOM_TYPES.index(r.type) for r in self.scene.rooms], np.int64)

    def room_index(self, xy: np.ndarray, tolerance: float = 0.15) -> np.ndarray:
        """Index of the room containing each (x, y) (within ``tolerance`` of its walls), -1 for none."""
        shape = xy.shape[:-1]
        xy = xy.reshape(-1, 2)
        best = np.full(len(xy), -1)
        best_gap = np.full(len(xy), tolerance)
        for i, room in enumerate(self.scene.rooms):
            x0, y0, x1, y1 = room.rect
            gap = np.maximum.reduce([x0 - xy[:, 0], xy[:, 0] - x1, y0 - xy[:, 1], xy[:, 1] - y1])
            better = gap < best_gap
            best[better], best_gap[better] = i, gap[better]
        return best.reshape(shape)

    # --- rays ----------------------------------------------------------------------------------
    def ray_hits(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hit positions and normals (n, 3) of rays from ``starts`` to ``ends``; NaN where a ray misses."""
        hits = np.full((len(starts), 3), np.nan)
        normals = np.full((len(starts), 3), np.nan)
        for lo in range(0, len(starts), RAY_BATCH):
            batch = self._call(pybullet.rayTestBatch, starts[lo:lo + RAY_BATCH], ends[lo:lo + RAY_BATCH])
            for k, (body, _link, _fraction, position, normal) in enumerate(batch):
                if body >= 0 and body != self.agent:
                    hits[lo + k], normals[lo + k] = position, normal
        return hits, normals
