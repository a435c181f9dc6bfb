"""Servo runs on the *training* scene family: the states a controller visits, away from the benchmark.

The benchmark's scenes (VSSD, the CAD table-top) are for measuring; choosing a design on them
would tune on the test set. This module runs any controller through the same loop
(:func:`vs_lightning.servo.runner.run_episode`) in scenes drawn by the training-data renderer's
generators (:func:`vs_lightning.sim.training_scenes.build_training_scene`) at scene indices the rendered
datasets never use (:data:`FIRST_INDEX` on), and records, per iteration, what the controller
*measured* (its feature's sizes: for PBVS the estimated ``‖t‖`` and rotation angle) beside the
ground-truth error. Uses: choosing a stop rule (``benchmarks/stop_rule_study.py``) and
collecting on-policy states: :class:`CNNPolicyPaths`, the training-data renderer's on-policy
sequences (``python -m vs_lightning.servo.onpolicy`` renders with them; the renderer in ``data/``
takes them as an argument and imports nothing of the servo loop).

Frames and units: as :mod:`vs_lightning.servo.runner` (``T_w_c`` camera-to-world, OpenCV camera
frame; traces in mm and degrees).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from vs_lightning.sim.training_scenes import BLANK_PREFIX, build_blank_room  # noqa: F401 (public here too)

__all__ = ["FIRST_INDEX", "BLANK_PREFIX", "TrainingSceneRun", "build_blank_room", "rollouts", "scene_indices",
           "training_family_scene", "MeasuringController", "onpolicy_trajectory", "CNNPolicyPaths"]

#: training scenes rendered for datasets use indices 0 … num_scenes − 1; these start far above
FIRST_INDEX = 100_000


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


def training_family_scene(cam, index: int, seed: int = 0, blank: bool = False, outdoor_fraction: float = 0.3):
    """``(renderer, info)`` of training-family scene ``index`` as :func:`rollouts` builds it for
    ``seed`` (a room or a yard, drawn with ``outdoor_fraction``; ``blank``: the blank room of that
    index), rendered by a camera ``cam`` (:class:`~vs_lightning.camera.PinholeCamera`)."""
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.training_scenes import build_reachable_training_scene

    if blank:
        renderer = Renderer(cam)
        return renderer, build_blank_room(renderer, index, int(seed))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), index, 7]))
    outdoor = bool(rng.random() < outdoor_fraction)
    sky = tuple(rng.uniform([0.4, 0.5, 0.6], [0.7, 0.8, 1.0])) if outdoor else None
    return build_reachable_training_scene(lambda: Renderer(cam, background=sky), index, int(seed), outdoor)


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
    (:func:`~vs_lightning.sim.training_scenes.build_blank_room`: flat untextured walls and
    furniture, one or two small textured patches — the kitchen's kind of scene, drawn from the
    training family's textures and lights), at indices ``FIRST_INDEX + k``.

    ``lighting`` is the benchmark's ``episode.lighting`` (``same``, ``dim``, …, ``mixed``).
    Episodes are drawn by :func:`vs_lightning.servo.episodes.make_episodes`, so they are a pure
    function of (scene, tier, seed, index). Images are not kept (``record_images=False``)."""
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.servo.robots import make_robot
    from vs_lightning.servo.runner import run_episode

    measuring = MeasuringController(controller)
    bot = make_robot(robot)
    cam = PinholeCamera.from_fov(int(camera_width), int(camera_height), float(camera_fovy_deg), 0.02, 80.0)
    if int(blank_scenes) < 0:
        raise ValueError(f"blank_scenes={blank_scenes}: expected >= 0")
    scenes = [(i, False) for i in scene_indices(int(n_scenes), int(seed), int(weak_scenes))]
    scenes += [(FIRST_INDEX + k, True) for k in range(int(blank_scenes))]
    for index, blank in scenes:
        renderer, info = training_family_scene(cam, index, int(seed), blank, outdoor_fraction)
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


class _RecordingRobot:
    """A free-flying camera that keeps every pose it is moved to (the on-policy states)."""

    def __init__(self):
        from vs_lightning.servo.robots import FreeFlyer

        self._robot = FreeFlyer()
        self.poses: list[np.ndarray] = []

    def step(self, T_w_c: np.ndarray, twist: np.ndarray) -> np.ndarray:
        T = self._robot.step(T_w_c, twist)
        self.poses.append(T.copy())
        return T


_POLICY: dict = {}  # per process: the controller of each on-policy checkpoint (loaded once)


def _policy(ckpt: str):
    if ckpt not in _POLICY:
        from vs_lightning.servo.cnn import CNNController

        _POLICY[ckpt] = CNNController(ckpt=ckpt)  # the controller's defaults (vs_lightning.servo.cnn.settings)
    return _POLICY[ckpt]


def onpolicy_trajectory(info, renderer, rng: np.random.Generator, n_frames: int, controller,
                        t_range=(0.03, 0.45), r_range_deg=(1.0, 30.0), max_iterations: int = 150) -> np.ndarray:
    """Camera poses ``T_w_c (≤ n, 4, 4)`` of the path ``controller`` takes in this scene.

    The desired view and the start are drawn as in :func:`servo_trajectory` (log-uniform sizes
    in ``t_range`` m and ``r_range_deg``); the controller then servos from the start with the
    renderer's images (:func:`vs_lightning.servo.runner.run_episode`, its own stop rule, at most
    ``max_iterations``). Of the states it visits, ``n − 1`` are kept, spaced geometrically from
    the end (every one of the last iterations, ever sparser towards the start), then the desired
    view is the last frame. Visited states outside the scene or inside an obstacle are dropped."""
    from vs_lightning.data.render import start_view
    from vs_lightning.geometry import axis_angle_to_matrix, make_transform
    from vs_lightning.servo.episodes import Episode
    from vs_lightning.servo.runner import run_episode
    from vs_lightning.sim.camera import look_at

    loguni = lambda r: float(np.exp(rng.uniform(np.log(r[0]), np.log(r[1]))))  # noqa: E731

    def unit():
        v = rng.normal(size=3)
        return v / np.linalg.norm(v)

    p, target = start_view(info, rng)
    T_w_cs = look_at(p, target + rng.normal(size=3) * 0.05)
    T_w_c0 = T_w_cs @ make_transform(axis_angle_to_matrix(unit() * np.radians(loguni(r_range_deg))),
                                     unit() * loguni(t_range))
    robot = _RecordingRobot()
    episode = Episode(info.name, 0, "onpolicy", 0, T_w_cs, T_w_c0, float(np.linalg.norm(target - p)))
    run_episode(renderer, info, episode, controller, robot, max_iterations=int(max_iterations), record_images=False)
    visited = np.stack([T_w_c0, *robot.poses])
    pos = visited[:, :3, 3]
    keep = np.all(pos > info.scene_min, axis=1) & np.all(pos < info.scene_max, axis=1) & ~info.inside_obstacle(pos)
    visited = visited[keep] if keep.any() else visited[:1]
    N, want = len(visited), int(n_frames) - 1
    back = np.unique(np.round(np.geomspace(1, N, max(want, 1))).astype(int))  # distance from the end
    chosen = set((N - back).tolist())
    k = N - 1
    while len(chosen) < min(want, N) and k >= 0:  # rounding merged some: fill from the end
        chosen.add(k)
        k -= 1
    return np.concatenate([visited[sorted(chosen)], T_w_cs[None]])




class CNNPolicyPaths:
    """The renderer's on-policy sequences (:class:`vs_lightning.data.render.OnPolicyPaths`): the path
    the CNN controller (its defaults) takes with the network ``cfg.onpolicy_ckpt`` from a servo-sized
    start (``cfg.servo_translation_m``, ``cfg.servo_rotation_deg``), at most
    ``cfg.onpolicy_max_iterations`` iterations (:func:`onpolicy_trajectory`)."""

    def __call__(self, info, renderer, rng: np.random.Generator, n_frames: int, cfg) -> np.ndarray:
        return onpolicy_trajectory(info, renderer, rng, n_frames, _policy(cfg.onpolicy_ckpt),
                                   tuple(cfg.servo_translation_m), tuple(cfg.servo_rotation_deg),
                                   cfg.onpolicy_max_iterations)

    def checkpoint_digest(self, ckpt: str) -> str:
        from vs_lightning.errors import VSLightningError
        from vs_lightning.models.release import resolve_checkpoint
        from vs_lightning.provenance import file_digest

        try:
            path, _ = resolve_checkpoint(ckpt, announce=False)
        except VSLightningError as exc:
            raise VSLightningError(f"render: onpolicy_ckpt: {exc}") from None
        return file_digest(path)


def main() -> None:
    """``python -m vs_lightning.servo.onpolicy KEY=VALUE …``: the training-data renderer
    (``python -m vs_lightning.data.render``'s settings) with on-policy sequences
    (``onpolicy_fraction``, ``onpolicy_ckpt``, ``onpolicy_max_iterations``)."""
    from omegaconf import OmegaConf

    from vs_lightning.cli import structured_app
    from vs_lightning.data.render import RenderConfig, render_and_report

    structured_app("render", RenderConfig)(lambda cfg: render_and_report(OmegaConf.to_object(cfg),
                                                                         onpolicy=CNNPolicyPaths()))()


if __name__ == "__main__":
    main()
