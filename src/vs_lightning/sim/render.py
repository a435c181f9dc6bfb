"""SAPIEN render core: textured primitives, mesh files, lights and a pinhole camera.

``Renderer.render(T_w_c)`` places the camera by its pose in the OpenCV convention
(x right, y down, z forward; see :mod:`vs_lightning.sim.camera`) and returns an RGB
uint8 image and a metric depth map (z along the optical axis, metres, 0 = no surface).

SAPIEN renders through Vulkan; on CPU-only machines that is Mesa's lavapipe driver
(Mesa >= 24, installed by ``make install``).
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.camera import PinholeCamera
from vs_lightning.sim.camera import opencv_to_sapien_pose


@dataclass
class Material:
    """Surface appearance.

    Args:
        color: RGB base colour in [0, 1] (multiplies the texture).
        texture: optional (S, S, 3) uint8 RGB image, repeated over the surface.
        texture_scale: metres covered by one repetition of the texture.
        roughness, specular, metallic: PBR parameters.
        emission: RGB emission (self-lit surfaces, e.g. lamps, sky).
    """

    color: Sequence[float] = (0.8, 0.8, 0.8)
    texture: np.ndarray | None = None
    texture_scale: float = 1.0
    roughness: float = 0.8
    specular: float = 0.2
    metallic: float = 0.0
    emission: Sequence[float] = (0.0, 0.0, 0.0)


def box_mesh(half_size: Sequence[float], texture_scale: float = 1.0):
    """Triangle mesh of an axis-aligned box centred at the origin, with per-face UVs.

    UVs are in metres / ``texture_scale`` so a repeated texture keeps its metric size
    regardless of the box dimensions.

    Returns:
        vertices (24, 3) float32, triangles (12, 3) uint32, normals (24, 3) float32, uvs (24, 2) float32.
    """
    h = np.asarray(half_size, dtype=np.float64)
    verts, norms, uvs, tris = [], [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            a, b = [i for i in range(3) if i != axis]
            if sign < 0:  # keep counter-clockwise winding seen from outside
                a, b = b, a
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign * h[axis]
                p[a] = du * h[a]
                p[b] = dv * h[b]
                verts.append(p)
                norms.append(n)
                uvs.append(((du + 1) * h[a] / texture_scale, (dv + 1) * h[b] / texture_scale))
            tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return (np.asarray(verts, np.float32), np.asarray(tris, np.uint32),
            np.asarray(norms, np.float32), np.asarray(uvs, np.float32))


_PIPELINE_ANCHOR = None


def _keep_pipelines_alive(sapien) -> None:
    """Keep one tiny scene alive for the life of the process.

    SAPIEN releases its compiled render pipelines when the last scene is destroyed; on lavapipe
    recompiling them costs ≈ 9 s, so without an anchor every new scene would pay it again.
    """
    global _PIPELINE_ANCHOR
    if _PIPELINE_ANCHOR is None:
        scene = sapien.Scene()
        cam = scene.add_camera("anchor", 8, 8, 1.0, 0.01, 10.0)
        scene.update_render()
        cam.take_picture()
        _PIPELINE_ANCHOR = (scene, cam)


class Renderer:
    """A SAPIEN scene with one pinhole camera.

    Args:
        camera: :class:`~vs_lightning.camera.PinholeCamera` with square pixels and a centred
            principal point (:meth:`~vs_lightning.camera.PinholeCamera.from_fov`: SAPIEN takes
            a size, a vertical field of view and clipping distances).
        background: RGB colour of empty space in [0, 1] (rendered as a huge emissive sky box
            when not None, so every pixel has content).

    Example:
        >>> r = Renderer(PinholeCamera.from_fov(128, 96, 60.0))
        >>> r.add_box((0, 0, 0), (1, 1, 0.01), material=Material(color=(0.8, 0.2, 0.2)))
        >>> r.add_ambient_light((0.5, 0.5, 0.5))
        >>> rgb, depth = r.render(look_at((0, 0, 2), (0, 0, 0)))
    """

    def __init__(self, camera: PinholeCamera, background: Sequence[float] | None = None):
        import sapien

        if not camera.is_square_centred:
            raise VSLightningError(
                f"Renderer: SAPIEN renders square pixels with the principal point at the image centre "
                f"((W - 1)/2, (H - 1)/2); got {camera} — build the camera with PinholeCamera.from_fov")
        self._sapien = sapien
        self.camera = camera
        try:
            self.scene = sapien.Scene()
        except RuntimeError as exc:  # no Vulkan device
            raise VSLightningError(
                f"SAPIEN could not create a renderer ({exc}). On a CPU-only machine install Mesa >= 24 "
                "(lavapipe): run `make install` (it does this on Debian 12) or see scripts/ensure_vulkan.sh."
            ) from exc
        _keep_pipelines_alive(sapien)
        self._cam = self.scene.add_camera("camera", camera.width, camera.height, math.radians(camera.fovy_deg),
                                          camera.near, camera.far)
        # keyed by content, not id(): a texture array freed after its box was added can hand its
        # id to the next array, which would then silently get the old texture — a scene's look
        # (and every result in it) depended on what the process had allocated before
        self._textures: dict[tuple, object] = {}
        self.n_objects = 0
        self._ambient = np.zeros(3)
        self._lights: list[tuple[str, object, np.ndarray, object]] = []  # (kind, light, colour, pose)
        if background is not None:
            self.add_box((0, 0, 0), (0.45 * camera.far,) * 3,
                         material=Material(color=(0, 0, 0), emission=tuple(background)), inward=True)

    # ------------------------------------------------------------------ geometry
    @property
    def K(self) -> np.ndarray:
        """3×3 intrinsics, OpenCV pixel convention (see :mod:`vs_lightning.camera`)."""
        return self.camera.K

    def _material(self, m: Material):
        render = self._sapien.render
        mat = render.RenderMaterial(
            base_color=[*map(float, m.color), 1.0],
            roughness=float(m.roughness), specular=float(m.specular), metallic=float(m.metallic),
            emission=[*map(float, m.emission), 1.0 if any(m.emission) else 0.0],
        )
        if m.texture is not None:
            tex = np.ascontiguousarray(m.texture)
            if tex.dtype != np.uint8 or tex.ndim != 3 or tex.shape[2] not in (3, 4):
                raise VSLightningError(f"texture must be an (H, W, 3|4) uint8 image, got {tex.dtype} {tex.shape}")
            if tex.shape[2] == 3:
                tex = np.concatenate([tex, np.full(tex.shape[:2] + (1,), 255, np.uint8)], axis=2)
            key = (tex.shape, hashlib.blake2b(tex.tobytes(), digest_size=16).digest())
            if key not in self._textures:
                # mipmaps: without them minified textures alias (shimmer) when the camera moves
                # by a fraction of a pixel, which caps the precision of every controller
                levels = int(np.log2(max(tex.shape[:2]))) + 1
                self._textures[key] = render.RenderTexture2D(tex, "R8G8B8A8Unorm", mipmap_levels=levels,
                                                             address_mode="repeat", srgb=True)
            mat.base_color_texture = self._textures[key]
        return mat

    def _add_shape(self, shape, T_w_o: np.ndarray | None) -> None:
        sapien = self._sapien
        comp = sapien.render.RenderBodyComponent()
        comp.attach(shape)
        ent = sapien.Entity()
        ent.add_component(comp)
        if T_w_o is not None:
            ent.set_pose(_pose_from_matrix(T_w_o))
        self.scene.add_entity(ent)
        self.n_objects += 1

    def add_box(self, center: Sequence[float], half_size: Sequence[float], rotation: np.ndarray | None = None,
                material: Material | None = None, inward: bool = False) -> None:
        """Add a (textured) box.

        Args:
            center: (3,) world position of the box centre (metres).
            half_size: (3,) half extents along the box axes (metres).
            rotation: optional (3, 3) rotation of the box axes in the world.
            material: :class:`Material`; default light grey.
            inward: flip faces to point inwards (rooms, sky boxes).
        """
        m = material or Material()
        v, t, n, uv = box_mesh(half_size, m.texture_scale)
        if inward:
            t = t[:, ::-1].copy()
            n = -n
        shape = self._sapien.render.RenderShapeTriangleMesh(v, t, n, uv, self._material(m))
        T = np.eye(4)
        T[:3, 3] = center
        if rotation is not None:
            T[:3, :3] = rotation
        self._add_shape(shape, T)

    def add_mesh(self, path: str | Path, T_w_o: np.ndarray | None = None, scale: float | Sequence[float] = 1.0,
                 material: Material | None = None) -> None:
        """Add a mesh file (obj, glb, gltf, ply, …) with its own materials, or ``material`` if given.

        Args:
            path: mesh file.
            T_w_o: (4, 4) pose of the mesh frame in the world (default identity).
            scale: uniform or per-axis scale applied to the mesh's vertices.
        """
        path = Path(path)
        if not path.is_file():
            raise VSLightningError(f"mesh file not found: {path}")
        s = np.broadcast_to(np.asarray(scale, dtype=np.float32), (3,)).copy()
        try:
            shape = self._sapien.render.RenderShapeTriangleMesh(
                str(path), s, self._material(material) if material else None)
        except Exception as exc:  # SAPIEN raises RuntimeError for unreadable meshes
            raise VSLightningError(f"could not load mesh {path}: {exc}") from exc
        self._add_shape(shape, T_w_o)

    # ------------------------------------------------------------------ lights
    def add_ambient_light(self, color: Sequence[float]) -> None:
        """Uniform ambient light, RGB intensity."""
        self._ambient = np.asarray(color, dtype=np.float64)
        self.scene.set_ambient_light(list(map(float, color)))

    def _keep(self, kind: str, light, color) -> None:
        self._lights.append((kind, light, np.asarray(color, dtype=np.float64), light.get_entity_pose()))

    def add_directional_light(self, direction: Sequence[float], color: Sequence[float]) -> None:
        """Sun-like light travelling along ``direction`` (world frame)."""
        self._keep("directional", self.scene.add_directional_light(list(map(float, direction)),
                                                                   list(map(float, color)), shadow=False), color)

    def add_point_light(self, position: Sequence[float], color: Sequence[float]) -> None:
        """Omnidirectional light at ``position`` (world frame); intensity falls off with distance²."""
        self._keep("point", self.scene.add_point_light(list(map(float, position)), list(map(float, color)),
                                                       shadow=False), color)

    def add_spot_light(self, position: Sequence[float], direction: Sequence[float], color: Sequence[float],
                       inner_fov_deg: float = 30.0, outer_fov_deg: float = 60.0) -> None:
        """Cone light at ``position`` pointing along ``direction`` (world frame)."""
        self._keep("spot", self.scene.add_spot_light(list(map(float, position)), list(map(float, direction)),
                                                     np.radians(inner_fov_deg), np.radians(outer_fov_deg),
                                                     list(map(float, color)), shadow=False), color)

    def set_lighting(self, scale: float = 1.0, tint: Sequence[float] = (1.0, 1.0, 1.0),
                     offset: Sequence[float] = (0.0, 0.0, 0.0), yaw_deg: float = 0.0) -> None:
        """Change every light relative to how the scene was built (no arguments: as built).

        Args:
            scale: intensity factor of every light, ambient included.
            tint: RGB factor of every light's colour (a recolouring).
            offset: (3,) world translation of point and spot lights (metres).
            yaw_deg: rotation of every light's direction (and the point/spot lights' positions,
                about their centroid) about the world z axis.
        """
        import sapien

        from vs_lightning.geometry import matrix_to_quaternion, quaternion_to_matrix

        f = float(scale) * np.asarray(tint, dtype=np.float64)
        self.scene.set_ambient_light(list(map(float, self._ambient * f)))
        c, s_ = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
        Rz = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        placed = [np.asarray(p.p, np.float64) for k, _, _, p in self._lights if k != "directional"]
        centre = np.mean(placed, axis=0) if placed else np.zeros(3)
        for kind, light, color, pose in self._lights:
            light.set_color(list(map(float, color * f)))
            R = quaternion_to_matrix(np.asarray(pose.q, np.float64))
            q = matrix_to_quaternion(Rz @ R)
            p = np.asarray(pose.p, np.float64)
            if kind != "directional":
                p = centre + Rz @ (p - centre) + np.asarray(offset, np.float64)
            light.set_entity_pose(sapien.Pose(p.astype(np.float32), np.asarray(q, np.float32)))

    # ------------------------------------------------------------------ render
    def render(self, T_w_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Render from camera pose ``T_w_c``.

        Args:
            T_w_c: (4, 4) camera-to-world, OpenCV camera frame.

        Returns:
            rgb: (H, W, 3) uint8.
            depth: (H, W) float32 metres along the optical axis; 0 where no surface was hit.
        """
        T_w_c = np.asarray(T_w_c, dtype=np.float64)
        if T_w_c.shape != (4, 4) or not np.all(np.isfinite(T_w_c)):
            raise VSLightningError(f"camera pose must be a finite 4×4 matrix, got shape {T_w_c.shape}")
        self._cam.entity.set_pose(opencv_to_sapien_pose(T_w_c))
        self.scene.update_render()
        self._cam.take_picture()
        color = self._cam.get_picture("Color")  # (H, W, 4) float32 in [0, 1]
        rgb = (np.clip(color[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        pos = self._cam.get_picture("Position")  # OpenGL camera coords: z backwards
        depth = np.ascontiguousarray(-pos[..., 2], dtype=np.float32)
        depth[depth < 0] = 0.0
        return rgb, depth


def _pose_from_matrix(T: np.ndarray):
    import sapien

    from vs_lightning.geometry import matrix_to_quaternion

    T = np.asarray(T, dtype=np.float64)
    return sapien.Pose(T[:3, 3].astype(np.float32), matrix_to_quaternion(T[:3, :3]).astype(np.float32))
