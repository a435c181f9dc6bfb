"""Mesh files in their real formats for the scene=mesh tests: a textured OBJ + MTL + PNG object,
a y-up GLB with node transforms and embedded textures, a PLY, and a yard tens of metres across."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def texture_image(size: int = 128, seed: int = 0) -> np.ndarray:
    """(size, size, 3) uint8: blurred multi-scale noise (texture at every scale the camera sees)."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.zeros((size, size, 3), np.float32)
    for cells in (4, 16, 64):
        small = rng.uniform(0, 1, (cells, cells, 3)).astype(np.float32)
        img += cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    img = (img - img.min()) / (img.max() - img.min())
    return (40 + 200 * img).astype(np.uint8)


def _textured_box(center, half, tex_m: float = 0.5):
    """trimesh box with unshared vertices and planar UVs in metres / ``tex_m`` per face."""
    import trimesh

    box = trimesh.creation.box(extents=2 * np.asarray(half, float))
    box.apply_translation(center)
    box.unmerge_vertices()
    v = box.vertices
    n = np.zeros_like(v)
    n[box.faces.reshape(-1)] = np.repeat(box.face_normals, 3, axis=0)
    axis = np.abs(n).argmax(axis=1)
    uv = np.where(axis[:, None] == 2, v[:, [0, 1]], np.where(axis[:, None] == 0, v[:, [1, 2]], v[:, [0, 2]]))
    return box, uv / tex_m


def write_textured_obj(folder: Path, name: str = "crate", half=(0.4, 0.3, 0.25)) -> Path:
    """An OBJ box resting on z = 0 with an MTL file and a PNG texture (the three-file format)."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    box, uv = _textured_box((0, 0, half[2]), half, tex_m=0.3)
    cv2.imwrite(str(folder / f"{name}.png"), cv2.cvtColor(texture_image(), cv2.COLOR_RGB2BGR))
    (folder / f"{name}.mtl").write_text(f"newmtl skin\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {name}.png\n")
    lines = [f"mtllib {name}.mtl", "usemtl skin"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in box.vertices]
    lines += [f"vt {u:.6f} {w:.6f}" for u, w in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in box.faces]
    path = folder / f"{name}.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def _scene_glb(parts, path: Path, y_up: bool = True) -> Path:
    """Export (mesh, uv, transform) parts as one GLB with embedded textures; z-up parts are
    rotated to glTF's y-up when ``y_up``."""
    import PIL.Image
    import trimesh

    scene = trimesh.Scene()
    to_y_up = trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)) if y_up else np.eye(4)
    for i, (mesh, uv, T) in enumerate(parts):
        image = PIL.Image.fromarray(texture_image(seed=i))
        mesh.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
        scene.add_geometry(mesh, node_name=f"part{i}", transform=to_y_up @ T)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene.export(path)
    return path


def write_object_glb(path: Path) -> Path:
    """A small statue (three stacked textured boxes, 0.6 m tall), y-up, placed by node transforms."""
    parts = []
    for i, (half, z) in enumerate((((0.3, 0.3, 0.1), 0.1), ((0.15, 0.2, 0.15), 0.35), ((0.08, 0.08, 0.05), 0.55))):
        mesh, uv = _textured_box((0, 0, 0), half, tex_m=0.2)
        T = np.eye(4)
        T[:3, 3] = (2.0, -1.0, z)  # a node transform, not baked into the vertices
        T[:3, :3] = np.array([[np.cos(0.4 * i), -np.sin(0.4 * i), 0], [np.sin(0.4 * i), np.cos(0.4 * i), 0], [0, 0, 1]])
        parts.append((mesh, uv, T))
    return _scene_glb(parts, path)


def write_yard_glb(path: Path) -> Path:
    """An outdoor yard 30 m × 24 m: a textured ground and eight textured buildings and walls."""
    parts = [(*_textured_box((0, 0, -0.1), (15, 12, 0.1), tex_m=2.0), np.eye(4))]
    blocks = [((-9, 6, 3), (3, 2.5, 3)), ((0, 8, 2.5), (4, 1.5, 2.5)), ((9, 5, 4), (2.5, 3, 4)),
              ((-10, -6, 2), (2, 3, 2)), ((8, -7, 1.5), (3, 2, 1.5)), ((0, -9, 0.6), (6, 0.2, 0.6)),
              ((-3, 1, 0.5), (0.6, 0.6, 0.5)), ((4, 0, 0.8), (0.5, 1.2, 0.8))]
    for c, h in blocks:
        parts.append((*_textured_box(c, h, tex_m=1.0), np.eye(4)))
    return _scene_glb(parts, path)


def write_ply(path: Path) -> Path:
    """A 1 m box as a binary PLY (no texture)."""
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(1, 0.8, 0.6)).export(path)
    return path


def write_yard_obj_y_up(path: Path) -> Path:
    """The yard's geometry as an untextured OBJ authored y-up (as Blender and Maya export it)."""
    import trimesh

    parts = [_textured_box((0, 0, -0.1), (15, 12, 0.1))[0]]
    parts += [_textured_box(c, h)[0] for c, h in (((-9, 6, 3), (3, 2.5, 3)), ((9, 5, 4), (2.5, 3, 4)),
                                                   ((0, -9, 0.6), (6, 0.2, 0.6)), ((4, 0, 0.8), (0.5, 1.2, 0.8)))]
    mesh = trimesh.util.concatenate(parts)
    mesh.visual = trimesh.visual.ColorVisuals()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))  # z-up → y-up
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path)
    return path
