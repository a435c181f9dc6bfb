"""Servo scenes built from a user's mesh file: ``python evaluate.py scene=mesh scene.path=FILE``.

Any format trimesh reads and SAPIEN renders: OBJ (with its MTL materials and textures),
glTF / GLB (node transforms applied), PLY, STL, OFF. The file is read once with trimesh for
its bounds and surface points (the same geometry SAPIEN draws, node transforms included) and
handed to SAPIEN for rendering with its own materials.

Frames: the world is z-up (metres). ``up="auto"`` takes glTF files as y-up (the glTF spec);
other formats have no convention (Blender and Maya export OBJ y-up, CAD and robotics tools
z-up), so the up axis is the one of y / z that most of the mesh's horizontal surface area
faces — floors, ground, table tops (:func:`guess_up_axis`). ``up="y"`` / ``"z"`` overrides
it. ``scale`` multiplies the file's units into metres.

Two framings (``framing="auto"`` picks from the bounds, see :func:`choose_framing`):

* **object** — a thing to look at from outside (a statue, a car, a table-top): desired cameras
  around it at the distance where its bounding sphere fills the view, on a neutral ground
  under even light; tier translations scale with that distance (``meta["tier_scale"]``).
* **environment** — a place to be inside (a building, a yard, a street tens of metres across):
  desired cameras at a human eye height (0.6–2.2 m above the lowest surface) anywhere inside
  the horizontal bounds, looking at surface points 1–5 m away; the tiers keep their metric
  sizes (``tier_scale`` 1), as in the VSSD rooms. No ground is added (the mesh has its own).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.sim.builders import SceneInfo
from vs_lightning.sim.render import Material, Renderer

#: file types accepted (trimesh reads them; SAPIEN's assimp loader renders them)
MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply", ".stl", ".off")
#: a mesh whose horizontal extent exceeds this (metres, after scaling) is framed as an environment
ENVIRONMENT_EXTENT_M = 8.0
EYE_HEIGHT_M = (0.6, 2.2)  # environment cameras: height above the lowest surface
ENVIRONMENT_DISTANCE_M = (1.0, 5.0)  # environment cameras: distance to the point they look at
_Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # Rx(+90°): y → z


def check_mesh_path(path: str | Path) -> Path:
    """``path`` as a Path if it names an existing file of a supported type; else one clear error."""
    path = Path(path)
    if not path.is_file():
        raise VSLightningError(f"scene.path={path}: mesh file not found (expected one of {', '.join(MESH_SUFFIXES)})")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise VSLightningError(f"scene.path={path}: unsupported mesh type {path.suffix!r}; "
                               f"expected one of {', '.join(MESH_SUFFIXES)}")
    return path


def load_mesh_geometry(path: str | Path) -> "trimesh.Trimesh":  # noqa: F821
    """All of a mesh file's geometry as one triangle mesh in the file's frame (node transforms applied).

    Raises :class:`VSLightningError` with one line naming the file for a missing, unreadable,
    unsupported or empty file.
    """
    path = check_mesh_path(path)
    import trimesh

    try:
        loaded = trimesh.load(path, force="scene", process=False)
        mesh = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
    except Exception as exc:  # trimesh raises many types for bad files
        raise VSLightningError(f"scene.path={path}: could not read the mesh ({type(exc).__name__}: {exc})") from None
    faces = getattr(mesh, "faces", None)
    if faces is None or len(faces) == 0 or len(mesh.vertices) == 0:
        raise VSLightningError(f"scene.path={path}: the mesh has no triangles (empty or points/lines only)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise VSLightningError(f"scene.path={path}: the mesh has non-finite vertex coordinates")
    return mesh


def guess_up_axis(mesh) -> str:
    """``"y"`` or ``"z"``: the axis that most of the surface area lying flat (normal within 25°
    of the axis) faces. Ties go to z."""
    tris = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    n = cross / np.maximum(2 * area, 1e-30)[:, None]
    flat = {ax: float(area[np.abs(n[:, i]) > np.cos(np.radians(25))].sum()) for ax, i in (("y", 1), ("z", 2))}
    return "y" if flat["y"] > flat["z"] else "z"


def choose_framing(lo: np.ndarray, hi: np.ndarray, framing: str = "auto") -> str:
    """``"object"`` or ``"environment"``: ``auto`` picks environment when the horizontal extent of
    the (z-up, metric) bounds exceeds :data:`ENVIRONMENT_EXTENT_M` — too large to frame from
    outside at a human scale."""
    if framing not in ("auto", "object", "environment"):
        raise VSLightningError(f"scene.framing={framing!r}: expected auto, object or environment")
    if framing != "auto":
        return framing
    return "environment" if float(np.max(hi[:2] - lo[:2])) > ENVIRONMENT_EXTENT_M else "object"


def build_mesh_scene(path: str | Path, renderer: Renderer, scale: float = 1.0, fovy_deg: float = 60.0,
                     framing: str = "auto", up: str = "auto", seed: int = 0, mesh=None) -> SceneInfo:
    """Populate ``renderer`` with a mesh file and return where cameras may go (see module docstring).

    Args:
        path: mesh file.
        renderer: an empty :class:`Renderer`.
        scale: file units → metres.
        fovy_deg: the camera's vertical field of view (object framing distance).
        framing: ``auto`` | ``object`` | ``environment``.
        up: ``auto`` | ``y`` | ``z``: the file's up axis.
        seed: surface points that desired views look at are drawn with it.
        mesh: the file's geometry if already read with :func:`load_mesh_geometry`.
    """
    path = Path(path)
    if not scale > 0:
        raise VSLightningError(f"scene.scale={scale}: expected a positive number (file units → metres)")
    if up not in ("auto", "y", "z"):
        raise VSLightningError(f"scene.up={up!r}: expected auto, y or z")
    mesh = load_mesh_geometry(path) if mesh is None else mesh
    if up == "auto":
        up = "y" if path.suffix.lower() in (".glb", ".gltf") else guess_up_axis(mesh)
    T_w_o = _Y_UP_TO_Z_UP.copy() if up == "y" else np.eye(4)
    T_w_o[:3, :3] *= scale
    verts = mesh.vertices @ T_w_o[:3, :3].T
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    if float(np.max(hi - lo)) <= 0:
        raise VSLightningError(f"scene.path={path}: the mesh is degenerate (all vertices at one point)")
    kind = choose_framing(lo, hi, framing)
    # the pose handed to SAPIEN has no scale: scale goes to its loader, rotation to the pose
    pose = np.eye(4)
    pose[:3, :3] = T_w_o[:3, :3] / scale
    renderer.add_mesh(path, pose, scale=scale)

    rng = np.random.default_rng(np.random.SeedSequence([0x4D455348, int(seed)]))
    surface = _surface_points(mesh, T_w_o[:3, :3], rng, 400)
    name = f"mesh:{path.name}"
    meta = {"kind": f"mesh_{kind}", "framing": kind, "up": up, "bounds_m": [lo.tolist(), hi.tolist()]}
    if kind == "object":
        return _object_framing(renderer, name, lo, hi, surface, fovy_deg, meta)
    return _environment_framing(renderer, name, lo, hi, surface, meta)


def _surface_points(mesh, R: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` points on the surface, area-weighted (world frame)."""
    tris = mesh.vertices[mesh.faces] @ R.T  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    if not area.sum() > 0:
        raise VSLightningError("the mesh's triangles all have zero area")
    f = rng.choice(len(tris), size=n, p=area / area.sum())
    a, b = rng.uniform(size=(2, n, 1))
    flip = (a + b) > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    t = tris[f]
    return t[:, 0] + a * (t[:, 1] - t[:, 0]) + b * (t[:, 2] - t[:, 0])


def _object_framing(r: Renderer, name, lo, hi, surface, fovy_deg, meta) -> SceneInfo:
    centre, radius = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    dist = 1.1 * radius / np.tan(np.radians(fovy_deg) / 2)
    g = 4 * dist
    r.add_box((centre[0], centre[1], lo[2] - 0.01 * radius), (g, g, 0.005 * radius),
              material=Material(color=(0.55, 0.55, 0.5)))
    r.add_ambient_light((0.45, 0.45, 0.45))
    r.add_directional_light((0.4, 0.6, -1.0), (0.8, 0.8, 0.75))
    r.add_point_light(tuple(centre + [dist, -dist, dist]), tuple([0.6 * dist**2] * 3))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    targets = np.concatenate([centre[None], 0.5 * (corners + centre), surface[:50]])
    cam_lo = np.array([centre[0] - dist, centre[1] - dist, centre[2]])
    cam_hi = np.array([centre[0] + dist, centre[1] + dist, centre[2] + dist])
    obstacles = np.stack([lo - 0.1 * radius, hi + 0.1 * radius])[None]
    return SceneInfo(name, cam_lo, cam_hi, targets, centre - 5 * dist, centre + 5 * dist,
                     (0.85 * dist, 1.25 * dist), {**meta, "tier_scale": float(dist / 1.5)}, obstacles)


def _environment_framing(r: Renderer, name, lo, hi, surface, meta) -> SceneInfo:
    extent = hi - lo
    margin = np.minimum(0.1 * extent[:2], 2.0)
    floor = lo[2]
    top = max(floor + EYE_HEIGHT_M[0] + 0.1, min(floor + EYE_HEIGHT_M[1], hi[2] - 0.2))
    cam_lo = np.array([lo[0] + margin[0], lo[1] + margin[1], floor + EYE_HEIGHT_M[0]])
    cam_hi = np.array([hi[0] - margin[0], hi[1] - margin[1], top])
    # light: an overcast sky (ambient) plus a low sun, and no shadows, so every side reads
    r.add_ambient_light((0.5, 0.5, 0.52))
    r.add_directional_light((0.5, 0.7, -0.5), (0.9, 0.85, 0.8))
    pad = np.array([2.0, 2.0, 2.0])
    return SceneInfo(name, cam_lo, cam_hi, surface, lo - pad, hi + pad, ENVIRONMENT_DISTANCE_M,
                     {**meta, "tier_scale": 1.0})
