"""Servo episodes: a desired pose looking at content and an initial pose displaced from it.

Tiers (docs/benchmark.md): the initial pose is the desired pose moved by a random translation (uniform
direction) and rotation (uniform axis) whose sizes are uniform in

    easy   2–10 cm,  1–5°      medium 10–20 cm, 5–15°      hard 20–40 cm, 15–30°

Episodes are a pure function of (scene, tier, seed, index) so every controller sees the same.

``paper_house``: the paper's House case. Δr = [91.4 mm, 92.3 mm, 36.7 mm, 8°, 10°, −5°] is the
initial camera expressed in the desired camera frame, ``T_cs_c0 = (R, t)`` with
``t = Δr[:3]`` and ``R = Rz(γ)·Ry(β)·Rx(α)`` for ``(α, β, γ) = Δr[3:]`` — extrinsic x-y-z
(roll, pitch, yaw about the desired camera's fixed axes; scipy ``"xyz"``): 135 mm, 13.7°.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import axis_angle_to_matrix, euler_to_matrix, make_transform

TIERS = {
    "easy": ((0.02, 0.10), (1.0, 5.0)),
    "medium": ((0.10, 0.20), (5.0, 15.0)),
    "hard": ((0.20, 0.40), (15.0, 30.0)),
}
#: lighting of the current views relative to the desired view's (which is rendered under the
#: scene's own lights): keyword arguments of :meth:`vs_lightning.sim.render.Renderer.set_lighting`
LIGHTING = {
    "same": {},
    "dim": {"scale": 0.6},  # every light, ambient included, at 60 %
    "bright": {"scale": 1.5},  # at 150 % (bright areas clip)
    "moved": {"offset": (1.5, -1.5, 0.0), "yaw_deg": 60.0},  # lamps moved 2.1 m, sun and cones turned 60°
    "tinted": {"tint": (1.0, 0.8, 0.6)},  # warm recolouring: green ×0.8, blue ×0.6
}
#: episode.lighting=mixed: episode i gets MIXED[i % 4]
MIXED = ("dim", "bright", "moved", "tinted")
PAPER_HOUSE_DELTA = (0.0914, 0.0923, 0.0367, 8.0, 10.0, -5.0)  # metres, degrees
PAPER_HOUSE_FINAL = (-0.0051, 0.0028, 0.0005, -0.28, -0.42, -0.42)  # the paper's reported end state


@dataclass
class Episode:
    """One servo task.

    Attributes:
        scene: scene name.
        index: episode number within (scene, tier, seed).
        tier: tier name, or "paper_house".
        seed: the seed the episode was drawn with.
        T_w_cs: (4, 4) desired camera pose (OpenCV camera frame).
        T_w_c0: (4, 4) initial camera pose.
        desired_distance: depth (m) of the scene point at the desired image's centre: the success
            threshold is 10 % of it.
        lighting: the current views' lighting (a :data:`LIGHTING` name); the desired view is
            always rendered under the scene's own lights.
    """

    scene: str
    index: int
    tier: str
    seed: int
    T_w_cs: np.ndarray
    T_w_c0: np.ndarray
    desired_distance: float
    lighting: str = "same"

    @property
    def key(self) -> str:
        base = f"{self.scene}|{self.tier}|{self.seed}|{self.index}"
        return base if self.lighting == "same" else f"{base}|{self.lighting}"


def random_displacement(rng: np.random.Generator, t_range, r_range_deg, t_scale: float = 1.0) -> np.ndarray:
    """``T_cs_c0``: translation of uniform direction and size in ``t_range`` (× ``t_scale``),
    rotation of uniform axis and angle in ``r_range_deg``."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    t = d * rng.uniform(*t_range) * t_scale
    ang = np.radians(rng.uniform(*r_range_deg))
    return make_transform(axis_angle_to_matrix(a * ang), t)


def paper_house_displacement() -> np.ndarray:
    """``T_cs_c0`` of the paper's House case (see module docstring for the Euler convention)."""
    d = np.asarray(PAPER_HOUSE_DELTA, dtype=np.float64)
    return make_transform(euler_to_matrix(np.radians(d[3:]), "xyz"), d[:3])


#: a well-posed desired view: at least this fraction of its pixels have a grey-level gradient
#: above MIN_GRADIENT (grey levels per pixel, Sobel / 8). A blank wall (kitchen: 0.4 % of pixels)
#: cannot be servoed to from images by any method; the kitchen's textureless surfaces stay, but a
#: desired view must keep some geometry edges (cabinet, counter, wall corners) in sight.
MIN_GRADIENT = 5.0
MIN_STRUCTURED_FRACTION = 0.03


def structure_fraction(rgb: np.ndarray) -> float:
    """Fraction of pixels whose grey-level gradient magnitude exceeds :data:`MIN_GRADIENT`."""
    import cv2

    from vs_lightning.servo.features import gray

    g = gray(rgb, np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
    return float((np.hypot(gx, gy) > MIN_GRADIENT).mean())


def sample_desired(info, renderer, rng: np.random.Generator, robot=None, tries: int = 200):
    """A desired pose in the camera box that looks at scene content.

    Accepts a pose when the rendered view has a surface at the image centre at a reasonable
    distance, at least 95 % of pixels hit a surface, and the view is well posed (at least
    :data:`MIN_STRUCTURED_FRACTION` of its pixels on an edge or texture, :func:`structure_fraction`).
    Returns ``(T_w_cs, centre_depth)``.
    """
    from vs_lightning.sim.camera import look_at

    dmin, dmax = info.distance_range
    for _ in range(tries):
        p = rng.uniform(info.camera_min, info.camera_max)
        if info.inside_obstacle(p[None])[0]:
            continue
        d = np.linalg.norm(info.targets - p, axis=1)
        ok = np.nonzero((d > dmin) & (d < dmax))[0]
        if not len(ok):
            continue
        target = info.targets[rng.choice(ok)] + rng.normal(size=3) * 0.05
        T = look_at(p, target)
        if robot is not None:
            T = robot.level(T)
        rgb, depth = renderer.render(T)
        h, w = depth.shape
        c = float(np.median(depth[h // 2 - 1:h // 2 + 2, w // 2 - 1:w // 2 + 2]))
        hit = depth > 0
        if not (0.5 * dmin < c < 1.5 * dmax) or hit.mean() < 0.95 or structure_fraction(rgb) < MIN_STRUCTURED_FRACTION:
            continue
        # the initial camera must not start inside an obstacle either: keep margin from surfaces
        if float(np.percentile(depth[hit], 5)) < 0.35 * dmin:
            continue
        return T, c
    raise VSLightningError(f"scene {info.name}: could not find a desired view looking at content in {tries} tries")


def episode_lighting(lighting: str, index: int) -> str:
    """The lighting of episode ``index`` for ``episode.lighting`` (``mixed`` cycles :data:`MIXED`)."""
    if lighting == "mixed":
        return MIXED[index % len(MIXED)]
    if lighting not in LIGHTING:
        raise VSLightningError(f"episode.lighting={lighting!r}: expected one of {[*LIGHTING, 'mixed']}")
    return lighting


def check_tier(tier: str) -> None:
    """Our error unless ``tier`` is one of :data:`TIERS`."""
    if tier not in TIERS:
        raise VSLightningError(f"tier={tier!r}: expected one of {sorted(TIERS)} or episode=paper_house")


def make_episodes(info, renderer, tier: str, n: int, seed: int, robot=None, lighting: str = "same") -> list[Episode]:
    """``n`` episodes of ``tier`` in a scene (deterministic in (scene, tier, seed, index)); the
    poses do not depend on ``lighting``, only what the current views are lit by."""
    episode_lighting(lighting, 0)  # validate before rendering anything
    if tier == "paper_house":
        ep = paper_house_episode(info, renderer, seed)
        ep.lighting = episode_lighting(lighting, 0)
        return [ep]
    check_tier(tier)
    t_range, r_range = TIERS[tier]
    t_scale = float(info.meta.get("tier_scale", 1.0))
    episodes = []
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i, _stable_hash(info.name), _stable_hash(tier)]))
        T_w_cs, dist = sample_desired(info, renderer, rng, robot)
        for _ in range(100):
            D = random_displacement(rng, t_range, r_range, t_scale)
            if robot is not None and robot.dof == 4:
                D = _yaw_only(D, T_w_cs, robot)
            T_w_c0 = T_w_cs @ D
            p = T_w_c0[:3, 3]
            if np.all(p > info.scene_min) and np.all(p < info.scene_max) and not info.inside_obstacle(p[None])[0]:
                break
        episodes.append(Episode(info.name, i, tier, seed, T_w_cs, T_w_c0, dist, episode_lighting(lighting, i)))
    return episodes


def paper_house_episode(info, renderer, seed: int = 0) -> Episode:
    """The paper's House case in ``vssd/house`` (a fixed desired view of the living room)."""
    from vs_lightning.sim.camera import look_at

    if not info.name.startswith("house"):
        raise VSLightningError(f"episode=paper_house runs in scene=vssd/house, not {info.name}")
    T_w_cs = look_at((3.6, 1.6, 1.5), (1.4, 4.6, 0.7))
    _, depth = renderer.render(T_w_cs)
    h, w = depth.shape
    return Episode(info.name, 0, "paper_house", seed, T_w_cs, T_w_cs @ paper_house_displacement(),
                   float(depth[h // 2, w // 2]))


def _yaw_only(D: np.ndarray, T_w_cs: np.ndarray, robot) -> np.ndarray:
    """Replace the rotation of a displacement by a yaw of the same angle (quadrotor episodes)."""
    from vs_lightning.geometry import rotation_angle

    ang = float(rotation_angle(D[:3, :3])) * (1 if np.random.default_rng(int(1e6 * D[0, 3]) % 2**32).random() < .5 else -1)
    R_w_cs = T_w_cs[:3, :3]
    up_cs = R_w_cs.T @ np.array([0.0, 0.0, 1.0])
    return make_transform(axis_angle_to_matrix(up_cs * ang), D[:3, 3])


def _stable_hash(s: str) -> int:
    import zlib

    return zlib.crc32(s.encode())
