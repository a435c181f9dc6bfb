"""Servo runs on the *training* scene family: the states a controller visits, away from the benchmark.

The benchmark's scenes (VSSD, the CAD table-top) are for measuring; choosing a design on them
would tune on the test set. This module runs any controller through the same loop
(:func:`vs_lightning.servo.runner.run_episode`) in scenes drawn by the training-data renderer's
generators (:func:`vs_lightning.sim.training_scenes.build_training_scene`) at scene indices the rendered
datasets never use (:data:`FIRST_INDEX` on), and records, per iteration, what the controller
*measured* (its feature's sizes: for PBVS the estimated ``‖t‖`` and rotation angle) beside the
ground-truth error. Uses: choosing a stop rule (``benchmarks/stop_rule_study.py``) and
collecting on-policy states.

Frames and units: as :mod:`vs_lightning.servo.runner` (``T_w_c`` camera-to-world, OpenCV camera
frame; traces in mm and degrees).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

__all__ = ["FIRST_INDEX", "BLANK_PREFIX", "TrainingSceneRun", "build_blank_room", "rollouts", "scene_indices",
           "MeasuringController"]

#: training scenes rendered for datasets use indices 0 … num_scenes − 1; these start far above
FIRST_INDEX = 100_000
#: blank room ``index`` (:func:`build_blank_room`) is named ``train_blank_<index:03d>``
BLANK_PREFIX = "train_blank_"


class MeasuringController:
    """Wraps a controller and keeps each iteration's measured sizes (``Measurement.sizes``).

    ``measured[k]`` is the dict of sizes of iteration ``k`` (e.g. ``translation_m``,
    ``rotation_deg`` for PBVS features); everything else is delegated unchanged."""

    def __init__(self, controller):
        self._inner = controller
        self.measured: list[dict] = []

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def reset(self, desired) -> None:
        self.measured = []
        self._inner.reset(desired)

    def estimate(self, current):
        est = self._inner.estimate(current)
        self.measured.append(dict(getattr(est, "sizes", {}) or {}))
        return est

    def control(self, estimate):
        return self._inner.control(estimate)


@dataclass
class TrainingSceneRun:
    """One episode in a training-family scene: the runner's result plus the measured sizes."""

    scene_index: int
    result: object  # vs_lightning.servo.runner.EpisodeResult
    measured_translation_mm: np.ndarray  # (iterations,)
    measured_rotation_deg: np.ndarray  # (iterations,)
    scene_name: str = ""  # the SceneInfo's name (train_scene_… or train_blank_…)
    scene_kind: str = ""  # "room", "yard" or "blank_room"


def scene_indices(n_scenes: int, seed: int = 0, weak_scenes: int = 0) -> list[int]:
    """The training-family scene indices :func:`rollouts` uses: ``FIRST_INDEX + k`` for the first
    ``n_scenes − weak_scenes``, then the first weakly textured indices above them."""
    from vs_lightning.sim.training_scenes import is_weakly_textured

    if not 0 <= weak_scenes <= n_scenes:
        raise ValueError(f"weak_scenes={weak_scenes}: expected 0 … n_scenes ({n_scenes})")
    out = [FIRST_INDEX + k for k in range(n_scenes - weak_scenes)]
    index = FIRST_INDEX + n_scenes - weak_scenes
    while len(out) < n_scenes:
        if is_weakly_textured(index, seed):
            out.append(index)
        index += 1
    return out


def rollouts(controller, n_scenes: int = 8, episodes_per_scene: int = 4, tier: str = "medium", seed: int = 0,
             max_iterations: int = 200, camera_width: int = 160, camera_height: int = 120,
             camera_fovy_deg: float = 60.0, lighting: str = "same", outdoor_fraction: float = 0.3,
             robot: str = "free_flyer", weak_scenes: int = 0, blank_scenes: int = 0) -> Iterator[TrainingSceneRun]:
    """Run ``controller`` on ``episodes_per_scene`` episodes of ``tier`` in each of ``n_scenes``
    training-family scenes (indices ``FIRST_INDEX + k``; rooms and yards as the renderer draws
    them), yielding one :class:`TrainingSceneRun` per episode.

    ``weak_scenes``: that many of the ``n_scenes`` are weakly textured ones (the first such
    indices above the others; :func:`~vs_lightning.sim.training_scenes.is_weakly_textured`), so a
    small sample cannot miss the textureless case by chance (0: the indices as they come).
    ``blank_scenes``: that many *blank rooms* on top
    (:func:`build_blank_room`: flat untextured walls and
    furniture, one or two small textured patches — the kitchen's kind of scene, drawn from the
    training family's textures and lights), at indices ``FIRST_INDEX + k``.

    ``lighting`` is the benchmark's ``episode.lighting`` (``same``, ``dim``, …, ``mixed``).
    Episodes are drawn by :func:`vs_lightning.servo.episodes.make_episodes`, so they are a pure
    function of (scene, tier, seed, index). Images are not kept (``record_images=False``)."""
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.training_scenes import build_training_scene
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.servo.robots import make_robot
    from vs_lightning.servo.runner import run_episode
    from vs_lightning.sim.render import Renderer

    measuring = MeasuringController(controller)
    bot = make_robot(robot)
    cam = PinholeCamera.from_fov(int(camera_width), int(camera_height), float(camera_fovy_deg), 0.02, 80.0)
    if int(blank_scenes) < 0:
        raise ValueError(f"blank_scenes={blank_scenes}: expected >= 0")
    scenes = [(i, False) for i in scene_indices(int(n_scenes), int(seed), int(weak_scenes))]
    scenes += [(FIRST_INDEX + k, True) for k in range(int(blank_scenes))]
    for index, blank in scenes:
        if blank:
            renderer = Renderer(cam)
            info = build_blank_room(renderer, index, int(seed))
        else:
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), index, 7]))
            outdoor = bool(rng.random() < outdoor_fraction)
            sky = tuple(rng.uniform([0.4, 0.5, 0.6], [0.7, 0.8, 1.0])) if outdoor else None
            renderer = Renderer(cam, background=sky)
            info = build_training_scene(renderer, index, int(seed), outdoor)
        for ep in make_episodes(info, renderer, tier, int(episodes_per_scene), int(seed), bot, lighting):
            res = run_episode(renderer, info, ep, measuring, bot, max_iterations=int(max_iterations),
                              record_images=False)
            m = measuring.measured
            yield TrainingSceneRun(
                scene_index=index, result=res,
                measured_translation_mm=np.array([1000.0 * d.get("translation_m", np.nan) for d in m]),
                measured_rotation_deg=np.array([d.get("rotation_deg", np.nan) for d in m]),
                scene_name=info.name, scene_kind=str(info.meta.get("kind", "")))
        del renderer, info


def build_blank_room(renderer, index: int, seed: int):
    """A training-family room that is *textureless* the way the benchmark's kitchen is: walls,
    floor, ceiling and a few large pieces of furniture in flat near-white colours (no texture
    at all), one or two small textured patches from the family's ``TRAIN_DOMAIN`` textures, and
    the family's random lights. Its own random stream (``index`` and ``seed`` as the family's,
    another draw), so it never coincides with a rendered training scene; for servo checks on
    training-family scenes (``benchmarks/stop_rule_study.py --blank-scenes``), not for datasets.
    """
    from vs_lightning.sim.builders import (SceneInfo, TextureSource, add_random_lights, add_room,
                                           box_top_and_faces, obstacle_box, yaw_matrix)
    from vs_lightning.sim.render import Material
    from vs_lightning.sim.textures import TRAIN_DOMAIN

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
