"""The training scene family: procedural rooms and yards of axis-aligned clutter.

Drawn for the synthetic training data (:mod:`vs_lightning.data.render`) and for servo runs away
from the benchmark (:mod:`vs_lightning.servo.onpolicy`); besides the rooms and yards, *blank
rooms* (:func:`build_blank_room`): the textureless kind of scene. Held apart from the evaluation scenes
(:mod:`vs_lightning.sim.vssd`, :mod:`vs_lightning.sim.cad_scene`): layouts of their own and
textures from the ``TRAIN_DOMAIN`` seed space only (:mod:`vs_lightning.sim.textures`).
"""
from __future__ import annotations

import numpy as np

from vs_lightning.sim.builders import (SceneInfo, TextureSource, add_random_lights, add_room, box_top_and_faces,
                                       obstacle_box, yaw_matrix)
from vs_lightning.sim.textures import FAMILIES, TRAIN_DOMAIN

__all__ = ["SCENE_PREFIX", "BLANK_PREFIX", "build_training_scene", "build_reachable_training_scene", "start_view_positions", "build_blank_room",
           "has_start_view"]

#: training scene ``index`` is named ``train_scene_<index:03d>`` (its folder in a rendered data set)
SCENE_PREFIX = "train_scene_"
#: blank room ``index`` (:func:`build_blank_room`) is named ``train_blank_<index:03d>``
BLANK_PREFIX = "train_blank_"


WEAK_TEXTURE_FRACTION = 0.25  # scenes whose surfaces are mostly "plain" (little for the flow to match)


#: layouts drawn for one training scene before :func:`build_reachable_training_scene` gives up
MAX_LAYOUT_ATTEMPTS = 8


def _scene_rng(index: int, seed: int, attempt: int = 0) -> np.random.Generator:
    # attempt 0 is the stream every data set so far was drawn from; later attempts get their own
    key = [TRAIN_DOMAIN, seed, index] + ([int(attempt)] if attempt else [])
    return np.random.default_rng(np.random.SeedSequence(key))


def is_weakly_textured(index: int, seed: int) -> bool:
    """Whether training scene ``index`` (of ``seed``) is one of the weakly textured ones, without
    building it (the scene generator's first draw; of the first layout, which is the scene's
    unless :func:`build_reachable_training_scene` had to draw another)."""
    return bool(_scene_rng(index, seed).random() < WEAK_TEXTURE_FRACTION)


def _box_sample(info: SceneInfo, samples: int) -> np.ndarray:
    """A fixed sample of ``samples`` camera positions of the box outside every obstacle (its own
    generator: none of the scene's random streams is drawn from)."""
    p = np.random.default_rng(0).uniform(info.camera_min, info.camera_max, (int(samples), 3))
    return p[~info.inside_obstacle(p)]


def has_start_view(info: SceneInfo, samples: int = 16384) -> bool:
    """Whether the camera box of ``info`` holds a camera position outside every obstacle that
    sees a target within ``info.distance_range`` — where every rendered trajectory and servo
    episode starts. Checked on :func:`_box_sample`, in chunks: an open scene answers on the
    first."""
    p = _box_sample(info, samples)
    return any(info.targets_in_range(p[i:i + 1024]).any() for i in range(0, len(p), 1024))


def start_view_positions(info: SceneInfo, samples: int = 16384) -> np.ndarray:
    """``(M, 3)`` world positions of :func:`_box_sample` that see a target within
    ``info.distance_range`` (empty where :func:`has_start_view` is false): where a start view
    is drawn from when random draws over the whole box keep missing a small open pocket."""
    p = _box_sample(info, samples)
    keep = np.concatenate([info.targets_in_range(p[i:i + 1024]).any(axis=1) for i in range(0, len(p), 1024)]
                          ) if len(p) else np.zeros(0, bool)
    return p[keep]


def build_reachable_training_scene(new_renderer, index: int, seed: int, outdoor: bool):
    """:func:`build_training_scene` into ``new_renderer()``, drawn again (the next layout, into a
    fresh renderer) while the layout leaves no start view (:func:`has_start_view`): a yard whose
    large boxes, inflated into obstacles, cover the whole camera box (seed 6, index 517 is one).
    A scene whose first layout has a start view is exactly :func:`build_training_scene`'s, so the
    data sets rendered before stay what they were. Returns ``(renderer, info)``; a redrawn scene's
    ``info.meta["layout_attempt"]`` says which draw it is."""
    from vs_lightning.errors import VSLightningError

    for attempt in range(MAX_LAYOUT_ATTEMPTS):
        renderer = new_renderer()
        info = build_training_scene(renderer, index, seed, outdoor, attempt=attempt)
        if has_start_view(info):
            return renderer, info
    raise VSLightningError(f"{SCENE_PREFIX}{index:03d} (seed {seed}): none of {MAX_LAYOUT_ATTEMPTS} layouts leaves "
                           f"a camera position that sees the scene within {info.distance_range} m")


def build_training_scene(renderer, index: int, seed: int, outdoor: bool, attempt: int = 0):
    """Populate ``renderer`` with training scene ``index`` (a room or a yard); returns SceneInfo.
    ``attempt``: which layout draw (0: the scene's own; see :func:`build_reachable_training_scene`)."""
    rng = _scene_rng(index, seed, attempt)
    tex = TextureSource(TRAIN_DOMAIN, seed * 100_000 + index)
    targets, obstacles = [], []
    weak = rng.random() < WEAK_TEXTURE_FRACTION  # some weakly textured scenes: mostly "plain" surfaces
    weights = [6 if f == "plain" else 1 for f in FAMILIES] if weak else None

    if not outdoor:
        size = np.array([rng.uniform(4.0, 8.0), rng.uniform(4.0, 8.0), rng.uniform(2.6, 3.6)])
        walls = [tex.material(rng, FAMILIES, weights) for _ in range(4)]
        add_room(renderer, size, walls, tex.material(rng, FAMILIES, weights), tex.material(rng, FAMILIES, weights))
        n = int(rng.integers(6, 16))
        for _ in range(n):
            half = rng.uniform([0.1, 0.1, 0.1], [0.6, 0.6, 0.6])
            if rng.random() < 0.2:  # tall shelf-like
                half[2] = rng.uniform(0.6, 1.1)
            c = np.array([rng.uniform(half.max() + 0.2, size[0] - half.max() - 0.2),
                          rng.uniform(half.max() + 0.2, size[1] - half.max() - 0.2), half[2]])
            if rng.random() < 0.2:  # stacked on the floor of a wall? float against a wall at height
                c[2] = rng.uniform(0.8, 2.0)
            yaw = float(rng.uniform(-np.pi, np.pi))
            renderer.add_box(c, half, yaw_matrix(yaw), tex.material(rng, FAMILIES, weights))
            targets.append(box_top_and_faces(c, half, yaw))
            obstacles.append(obstacle_box(c, half))
        # wall points
        for _ in range(12):
            wall = rng.integers(4)
            p = np.array([rng.uniform(0.3, size[0] - 0.3), rng.uniform(0.3, size[1] - 0.3), rng.uniform(0.3, 2.2)])
            p[wall // 2] = 0.0 if wall % 2 == 0 else size[wall // 2]
            targets.append(p[None])
        lo, hi = np.array([0.5, 0.5, 0.9]), size - np.array([0.5, 0.5, 0.4])
        lights = add_random_lights(renderer, rng, np.array([0.3, 0.3, 1.5]), size - 0.3, indoor=True,
                                   uneven=float(rng.uniform(0, 1)))
        scene_min, scene_max = np.zeros(3), size
    else:
        half_extent = rng.uniform(8.0, 14.0)
        ground = tex.material(rng, FAMILIES, weights, scale_range=(0.8, 3.0))
        renderer.add_box((0, 0, -0.05), (half_extent, half_extent, 0.05), material=ground)
        n = int(rng.integers(8, 20))
        for _ in range(n):
            half = rng.uniform([0.4, 0.4, 0.5], [2.5, 2.5, 3.0])
            ang, rad = rng.uniform(-np.pi, np.pi), rng.uniform(3.5, half_extent - 2.5)
            c = np.array([rad * np.cos(ang), rad * np.sin(ang), half[2]])
            yaw = float(rng.uniform(-np.pi, np.pi))
            renderer.add_box(c, half, yaw_matrix(yaw), tex.material(rng, FAMILIES, weights, (0.5, 2.5)))
            targets.append(box_top_and_faces(c, half, yaw))
            obstacles.append(obstacle_box(c, half))
        for _ in range(int(rng.integers(3, 8))):  # small ground clutter near the camera region
            half = rng.uniform(0.1, 0.4, 3)
            c = np.array([*rng.uniform(-3.0, 3.0, 2), half[2]])
            renderer.add_box(c, half, yaw_matrix(float(rng.uniform(-np.pi, np.pi))), tex.material(rng))
            targets.append(c[None] + [[0, 0, half[2]]])
            obstacles.append(obstacle_box(c, half))
        lo, hi = np.array([-3.0, -3.0, 0.9]), np.array([3.0, 3.0, 2.5])
        lights = add_random_lights(renderer, rng, np.array([-6, -6, 2.0]), np.array([6, 6, 6.0]), indoor=False,
                                   uneven=float(rng.uniform(0, 0.6)))
        scene_min, scene_max = np.array([-half_extent, -half_extent, 0]), np.array([half_extent, half_extent, 10])
    info = SceneInfo(name=f"{SCENE_PREFIX}{index:03d}", camera_min=lo, camera_max=hi,
                     targets=np.concatenate(targets, axis=0), scene_min=scene_min, scene_max=scene_max,
                     distance_range=(0.8, 4.0), obstacles=np.asarray(obstacles).reshape(-1, 2, 3),
                     meta={"kind": "yard" if outdoor else "room", "weak_texture": bool(weak), "lights": lights})
    if attempt:
        info.meta["layout_attempt"] = int(attempt)
    return info


def build_blank_room(renderer, index: int, seed: int):
    """A training-family room that is *textureless* the way the benchmark's kitchen is: walls,
    floor, ceiling and a few large pieces of furniture in flat near-white colours (no texture
    at all), one or two small textured patches from the family's ``TRAIN_DOMAIN`` textures, and
    the family's random lights. Its own random stream (``index`` and ``seed`` as the family's,
    another draw), so it never coincides with a training scene of the same index. Used by servo
    checks on training-family scenes (``benchmarks/stop_rule_study.py --blank-scenes``, indices
    from :data:`vs_lightning.servo.onpolicy.FIRST_INDEX`) and, with ``render
    blank_room_fraction>0``, as training data (indices below ``num_scenes``: never the checks').
    """
    from vs_lightning.sim.render import Material

    rng = np.random.default_rng(np.random.SeedSequence([TRAIN_DOMAIN, seed, index, 0xB1A]))
    tex = TextureSource(TRAIN_DOMAIN, seed * 100_000 + 50_000 + index)

    def flat(lo: float = 0.8, hi: float = 0.97) -> Material:
        return Material(color=tuple(float(v) for v in rng.uniform(lo, hi) * rng.uniform(0.96, 1.0, 3)),
                        roughness=float(rng.uniform(0.5, 0.9)), specular=float(rng.uniform(0.1, 0.4)))

    size = np.array([rng.uniform(4.0, 6.0), rng.uniform(3.5, 5.5), rng.uniform(2.5, 3.0)])
    add_room(renderer, size, [flat() for _ in range(4)], flat(0.6, 0.85), flat(0.9, 0.98))
    targets, obstacles = [], []
    for _ in range(int(rng.integers(2, 5))):  # cabinets, counters: large, flat, against a wall
        half = rng.uniform([0.3, 0.2, 0.3], [1.5, 0.4, 0.9])
        wall = int(rng.integers(4))
        yaw = 0.0 if wall >= 2 else np.pi / 2
        along = rng.uniform(half[0] + 0.1, (size[0] if wall >= 2 else size[1]) - half[0] - 0.1)
        off = half[1] + 0.01
        c = (np.array([along, off if wall == 2 else size[1] - off, half[2]]) if wall >= 2 else
             np.array([off if wall == 0 else size[0] - off, along, half[2]]))
        renderer.add_box(c, half, yaw_matrix(yaw), flat(0.3, 0.95))
        targets.append(box_top_and_faces(c, half, yaw))
        obstacles.append(obstacle_box(c, half))
    for _ in range(int(rng.integers(1, 3))):  # a splash-back or a picture: the only texture in view
        wall = int(rng.integers(4))
        p = np.array([rng.uniform(0.8, size[0] - 0.8), rng.uniform(0.8, size[1] - 0.8), rng.uniform(1.0, 1.8)])
        p[wall // 2] = 0.02 if wall % 2 == 0 else size[wall // 2] - 0.02
        half = np.array([0.01, rng.uniform(0.2, 0.6), rng.uniform(0.15, 0.35)])
        yaw = 0.0 if wall < 2 else np.pi / 2
        renderer.add_box(p, half, yaw_matrix(yaw), tex.material(rng, ("tiles", "bricks", "noise", "dots")))
        targets.append(p[None])
    for _ in range(6):  # plain wall points
        wall = int(rng.integers(4))
        p = np.array([rng.uniform(0.3, size[0] - 0.3), rng.uniform(0.3, size[1] - 0.3), rng.uniform(0.5, 2.0)])
        p[wall // 2] = 0.0 if wall % 2 == 0 else size[wall // 2]
        targets.append(p[None])
    lights = add_random_lights(renderer, rng, np.array([0.3, 0.3, 1.5]), size - 0.3, indoor=True,
                               uneven=float(rng.uniform(0, 1)))
    lo, hi = np.array([0.6, 0.6, 0.9]), size - np.array([0.6, 0.6, 0.5])
    return SceneInfo(name=f"{BLANK_PREFIX}{index:03d}", camera_min=lo, camera_max=hi,
                     targets=np.concatenate(targets, axis=0), scene_min=np.zeros(3), scene_max=size,
                     distance_range=(0.8, 3.0), obstacles=np.asarray(obstacles).reshape(-1, 2, 3),
                     meta={"kind": "blank_room", "weak_texture": True, "lights": lights})
