"""Building blocks shared by the scene generators (training scenes and VSSD evaluation scenes).

A generator populates a :class:`~vs_lightning.sim.render.Renderer` and returns a
:class:`SceneInfo`: where cameras may fly (``camera_min``/``camera_max``, an axis-aligned
box in the world frame, metres) and points of scene content that cameras should look at.

Textures are drawn from a seed space (``domain``, see :mod:`vs_lightning.sim.textures`) and a
per-scene counter, so two scenes only share a texture if they share domain *and* index.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vs_lightning.geometry import euler_to_matrix
from vs_lightning.sim.render import Material, Renderer
from vs_lightning.sim.textures import FAMILIES, random_texture, texture_rng


@dataclass
class SceneInfo:
    """What a scene generator built.

    Attributes:
        name: scene name.
        camera_min, camera_max: (3,) world-frame box inside which cameras may be placed (metres).
        targets: (N, 3) points on scene content that desired views look at.
        scene_min, scene_max: (3,) box beyond which a camera has "left the scene".
        distance_range: (near, far) camera-to-target distances that frame content well (metres).
        meta: free-form description (kind, lighting, …) for logs.
    """

    name: str
    camera_min: np.ndarray
    camera_max: np.ndarray
    targets: np.ndarray
    scene_min: np.ndarray
    scene_max: np.ndarray
    distance_range: tuple[float, float] = (1.0, 3.0)
    meta: dict = field(default_factory=dict)
    #: (M, 2, 3) axis-aligned boxes (min, max) that cameras must stay out of (inflated obstacles)
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))

    def inside_obstacle(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 3) points lie inside an obstacle box."""
        p = np.asarray(points, float)[:, None, :]
        if len(self.obstacles) == 0:
            return np.zeros(len(p), bool)
        return np.any(np.all((p >= self.obstacles[None, :, 0]) & (p <= self.obstacles[None, :, 1]), axis=2), axis=1)

    def targets_in_range(self, points: np.ndarray) -> np.ndarray:
        """(N, T) bool: which targets each of the (N, 3) points sees within ``distance_range``
        (strictly between near and far)."""
        d = np.linalg.norm(self.targets[None, :, :] - np.asarray(points, float)[:, None, :], axis=2)
        return (d > self.distance_range[0]) & (d < self.distance_range[1])


def obstacle_box(center, half, margin: float = 0.25) -> np.ndarray:
    """Inflated world AABB (2, 3) of a box rotated about z (uses the bounding circle in xy)."""
    c, h = np.asarray(center, float), np.asarray(half, float)
    r = float(np.hypot(h[0], h[1]))
    ext = np.array([r, r, h[2]]) + margin
    return np.stack([c - ext, c + ext])


class TextureSource:
    """Hands out fresh textures of a seed space: ``next()`` never repeats within a scene."""

    def __init__(self, domain: int, scene_index: int, size: int = 256):
        self.domain, self.base, self.size, self.k = domain, int(scene_index) * 10_000, size, 0

    def next(self, families=FAMILIES, weights=None) -> tuple[str, np.ndarray]:
        rng = texture_rng(self.domain, self.base + self.k)
        self.k += 1
        return random_texture(rng, self.size, families, weights)

    def material(self, rng: np.random.Generator, families=FAMILIES, weights=None,
                 scale_range=(0.3, 1.5), tint: bool = True) -> Material:
        fam, tex = self.next(families, weights)
        color = tuple(rng.uniform(0.75, 1.0, 3)) if tint else (1.0, 1.0, 1.0)
        return Material(color=color, texture=tex, texture_scale=float(rng.uniform(*scale_range)),
                        roughness=float(rng.uniform(0.4, 1.0)), specular=float(rng.uniform(0.0, 0.5)))


def add_room(r: Renderer, size: np.ndarray, walls: list[Material], floor: Material, ceiling: Material,
             thickness: float = 0.05) -> None:
    """An axis-aligned room [0, sx] × [0, sy] × [0, sz] made of six boxes (floor at z = 0)."""
    sx, sy, sz = map(float, size)
    t = thickness
    r.add_box((sx / 2, sy / 2, -t / 2), (sx / 2 + t, sy / 2 + t, t / 2), material=floor)
    r.add_box((sx / 2, sy / 2, sz + t / 2), (sx / 2 + t, sy / 2 + t, t / 2), material=ceiling)
    r.add_box((-t / 2, sy / 2, sz / 2), (t / 2, sy / 2, sz / 2), material=walls[0 % len(walls)])
    r.add_box((sx + t / 2, sy / 2, sz / 2), (t / 2, sy / 2, sz / 2), material=walls[1 % len(walls)])
    r.add_box((sx / 2, -t / 2, sz / 2), (sx / 2, t / 2, sz / 2), material=walls[2 % len(walls)])
    r.add_box((sx / 2, sy + t / 2, sz / 2), (sx / 2, t / 2, sz / 2), material=walls[3 % len(walls)])


def yaw_matrix(yaw: float) -> np.ndarray:
    return euler_to_matrix(np.array([0.0, 0.0, yaw]), "xyz")


def box_top_and_faces(center, half, yaw: float) -> np.ndarray:
    """Points on a box's top and side-face centres (content targets)."""
    c, h = np.asarray(center, float), np.asarray(half, float)
    R = yaw_matrix(yaw)
    local = np.array([[0, 0, h[2]], [h[0], 0, 0], [-h[0], 0, 0], [0, h[1], 0], [0, -h[1], 0]])
    return c + local @ R.T


def add_random_lights(r: Renderer, rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray,
                      indoor: bool = True, uneven: float = 0.5) -> dict:
    """Random, often uneven lighting: ambient + point (+ spot) (+ directional outdoors).

    Args:
        lo, hi: (3,) box in which point/spot lights are placed.
        uneven: 0 = bright, even ambient light; 1 = dim ambient, strong coloured local lights.

    Returns:
        a description dict.
    """
    amb = float(rng.uniform(0.25, 0.55) * (1 - 0.6 * uneven))
    tint = rng.uniform(0.85, 1.0, 3)
    r.add_ambient_light(tuple(amb * tint))
    desc = {"ambient": amb, "point": 0, "spot": 0, "directional": 0}
    n_point = int(rng.integers(1, 4))
    span = float(np.linalg.norm(hi - lo))
    for _ in range(n_point):
        pos = rng.uniform(lo, hi)
        col = rng.uniform(0.6, 1.0, 3) * rng.uniform(0.5, 1.5) * (0.15 * span) ** 2 * (0.6 + uneven)
        r.add_point_light(tuple(pos), tuple(col))
        desc["point"] += 1
    if rng.random() < 0.5:
        pos = rng.uniform(lo, hi)
        d = rng.normal(size=3)
        d[2] = -abs(d[2]) - 0.5
        col = rng.uniform(0.7, 1.0, 3) * (0.2 * span) ** 2 * rng.uniform(0.5, 1.5)
        r.add_spot_light(tuple(pos), tuple(d), tuple(col), inner_fov_deg=float(rng.uniform(20, 50)),
                         outer_fov_deg=float(rng.uniform(60, 100)))
        desc["spot"] += 1
    if not indoor or rng.random() < 0.3:
        d = rng.normal(size=3)
        d[2] = -abs(d[2]) - 0.3
        r.add_directional_light(tuple(d), tuple(rng.uniform(0.6, 1.1, 3) * (1.0 if not indoor else 0.4)))
        desc["directional"] += 1
    return desc
